# The ShoppingMall of the paper (Salanova et al., arXiv 2510.17261, Table I), read off the authors'
# Renew nets and published data: 10 places with one label each, 15 undirected moves with the nets'
# nominal durations (seconds), capacity 5 everywhere, 4 identical robots starting in p9 (label y4).
# Geometry (metres, VMAS world frame): walls are axis-aligned boxes given by two corners, copied
# from the project's mall_walls.csv (24 boxes, 0.05 thick); goals are the target point of each label.
name: shopping_mall
places: {p1: [y5], p2: [y6], p3: [y1], p4: [y2], p5: [y7], p6: [y3], p7: [y9], p8: [y8], p9: [y4], p10: [y10]}
moves:                       # [a, b, seconds]: both directions
  - [p1, p2, 5]
  - [p1, p3, 7]
  - [p2, p4, 7]
  - [p3, p4, 8]
  - [p3, p5, 4]
  - [p3, p6, 9]
  - [p4, p6, 9]
  - [p4, p7, 4]
  - [p5, p6, 6]
  - [p5, p8, 7]
  - [p6, p7, 6]
  - [p6, p9, 5]
  - [p7, p10, 7]
  - [p8, p9, 6]
  - [p9, p10, 6]
capacity: {default: 5}
team: {robots: 4, start: p9}
geometry:
  bounds: [-0.85, -0.9, 0.85, 1.0]
  walls:
    - [-0.85, -0.90, -0.80, 1.00]
    - [-0.80, 1.00, 0.85, 0.95]
    - [0.85, -0.90, 0.80, 1.00]
    - [-0.85, -0.90, -0.20, -0.85]
    - [0.85, -0.90, 0.20, -0.85]
    - [-0.25, -0.85, -0.20, -0.65]
    - [0.25, -0.85, 0.20, -0.65]
    - [-0.25, -0.35, -0.20, -0.10]
    - [0.25, -0.35, 0.20, -0.10]
    - [-0.80, -0.35, -0.65, -0.30]
    - [0.80, -0.35, 0.65, -0.30]
    - [-0.40, -0.35, -0.20, -0.30]
    - [0.40, -0.35, 0.20, -0.30]
    - [-0.85, 0.25, -0.55, 0.30]
    - [0.85, 0.25, 0.55, 0.30]
    - [-0.35, 0.25, -0.20, 0.30]
    - [0.35, 0.25, 0.20, 0.30]
    - [-0.20, 0.30, -0.25, 0.10]
    - [0.20, 0.30, 0.25, 0.10]
    - [-0.85, 0.55, -0.60, 0.60]
    - [0.85, 0.55, 0.60, 0.60]
    - [-0.35, 0.55, 0.35, 0.60]
    - [-0.03, 1.00, 0.03, 0.82]
    - [-0.03, 0.55, 0.03, 0.68]
  goals:
    y1: [-0.35, 0.45]
    y2: [0.35, 0.45]
    y3: [0.0, 0.0]
    y4: [0.0, -0.65]
    y5: [-0.45, 0.75]
    y6: [0.45, 0.75]
    y7: [-0.5, -0.15]
    y8: [-0.5, -0.55]
    y9: [0.5, -0.15]
    y10: [0.5, -0.55]
