"""The ranges the package accepts and the fixed speeds of the paper, in one place."""

from __future__ import annotations

__all__ = ["V_F"]

V_F = 0.30  # [m/s] the seed's fixed speed v_f: the surface of Fig. 2, the ramp u1 and the profiles u2
