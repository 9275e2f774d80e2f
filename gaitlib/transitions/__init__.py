"""Transitions between walking speeds, each evaluated by J2 (31) as it runs.

- :mod:`.plans`: transition plans as data, J2 (31)
- :mod:`.ramp`: u1, the ramp of Remark 1
- :mod:`.same_surface`: u2, problem (29), with its torque series :mod:`.surrogate`
- :mod:`.connecting`: u3, problem (30) and chains of connecting surfaces
"""
