"""Section II of the paper: the hybrid model of the planar biped.

- :mod:`.model`: kinematics, floating-base and pinned dynamics (D1), contact wrench, (D3)-(D5), (7)-(8)
- :mod:`.impact`: the plastic flat-foot impact (3)-(6) and the relabelling R
- :mod:`.biped`: both as numpy calls (:class:`~gaitlib.dynamics.biped.Biped`)
"""
