# A second environment with another topology (issue "Beyond the paper" §4): an office floor with
# one corridor of four places (p1-p4, west to east) and six rooms off it, four above (p5-p8) and
# two below (p9, p10), with three inner doors (p5-p6, p6-p7, p9-p10). The same ten labels as the
# mall, so the seven cases' missions apply, on a graph that is a corridor with dead-end rooms
# instead of the mall's ring. Durations are the goal-to-goal distance at 0.1 m/s, rounded.
name: office_floor
places: {p1: [y4], p2: [y3], p3: [y6], p4: [y9], p5: [y1], p6: [y2], p7: [y5], p8: [y10],
         p9: [y7], p10: [y8]}
moves:                       # [a, b, seconds]: both directions
  - [p1, p2, 6]
  - [p2, p3, 6]
  - [p3, p4, 6]
  - [p1, p5, 5]
  - [p2, p6, 5]
  - [p3, p7, 5]
  - [p4, p8, 5]
  - [p2, p9, 5]
  - [p3, p10, 5]
  - [p5, p6, 6]
  - [p6, p7, 6]
  - [p9, p10, 6]
capacity: {default: 5}
team: {robots: 4, start: p1}
geometry:
  bounds: [-1.1, -0.8, 1.1, 0.8]
  walls:
    - [-1.10, -0.80, -1.05, 0.80]      # outer walls
    - [1.05, -0.80, 1.10, 0.80]
    - [-1.10, 0.75, 1.10, 0.80]
    - [-1.10, -0.80, 1.10, -0.75]
    - [-1.05, 0.15, -0.95, 0.20]       # corridor, north side (doors at x = -0.85, -0.3, 0.3, 0.85)
    - [-0.75, 0.15, -0.40, 0.20]
    - [-0.20, 0.15, 0.20, 0.20]
    - [0.40, 0.15, 0.75, 0.20]
    - [0.95, 0.15, 1.05, 0.20]
    - [-1.05, -0.20, -0.40, -0.15]     # corridor, south side (doors at x = -0.3, 0.3)
    - [-0.20, -0.20, 0.20, -0.15]
    - [0.40, -0.20, 1.05, -0.15]
    - [-0.625, 0.20, -0.575, 0.40]     # north rooms: p5 | p6 (door), p6 | p7 (door), p7 | p8
    - [-0.625, 0.60, -0.575, 0.75]
    - [-0.025, 0.20, 0.025, 0.40]
    - [-0.025, 0.60, 0.025, 0.75]
    - [0.575, 0.20, 0.625, 0.75]
    - [-0.625, -0.75, -0.575, -0.20]   # south rooms: p9 | p10 (door)
    - [-0.025, -0.75, 0.025, -0.60]
    - [-0.025, -0.40, 0.025, -0.20]
    - [0.575, -0.75, 0.625, -0.20]
  goals:
    y4: [-0.85, 0.0]
    y3: [-0.3, 0.0]
    y6: [0.3, 0.0]
    y9: [0.85, 0.0]
    y1: [-0.85, 0.5]
    y2: [-0.3, 0.5]
    y5: [0.3, 0.5]
    y10: [0.85, 0.5]
    y7: [-0.3, -0.5]
    y8: [0.3, -0.5]
