"""Partial hybrid zero dynamics (section III): outputs, controller, surfaces, reduced dynamics, orbits.

- :mod:`.bezier`: Bezier polynomials of (15)
- :mod:`.outputs`: actual outputs (14) and the phase (16)
- :mod:`.controller`: the input-output linearising controller (17)-(18)
- :mod:`.surface`: surfaces PZ_alpha (20), reconstruction (23), the reset on PZ (24)
- :mod:`.reduced`: the reduced dynamics (22)/(T1)
- :mod:`.profiles`: speed profiles v_d(t) and the closed form of (T1)
- :mod:`.orbits`: periodic orbits O(v, alpha), J1 (25), stability, the fine-grid re-check
"""
