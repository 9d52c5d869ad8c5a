"""The floor: small helpers every layer shares, below all of them.

``order`` (the natural order of names: ``y2`` before ``y10``), ``errors`` (the located error:
file, key or line, what was expected), ``files`` (writing a file atomically: a temporary file
beside it and one rename, nothing left behind on failure).

Layer rule: imports nothing of the project; every other layer may import it (docs/design.md §10).
"""
