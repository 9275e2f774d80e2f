"""Full-order simulation of the hybrid system: the closed loop through impacts, the Poincare map.

- :mod:`.closed_loop`: (9) with (17) through impacts (8), (6)
- :mod:`.poincare`: the linearised full-order Poincare map and its eigenvalues
"""
