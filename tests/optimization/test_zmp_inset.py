"""The ZMP inset of the optimisers' contact rows (Constraints.add_path / add_impact with ``zmp_inset``): the ZMP
rows are L/2 Fy -+ Mz - inset Fy, the impulse centre-of-pressure rows L/2 Py -+ Pm - inset Py, every other row
unchanged, and an inset of 0 adds nothing to the graph."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from gaitlib import BipedParams, GaitSettings
from gaitlib.constraints import IMPACT_MARGIN_NAMES, PATH_MARGIN_NAMES
from gaitlib.optimization.nlp import Constraints, impact_scale, path_scale

RNG = np.random.default_rng(7)
INSET = 0.012  # [m]


def rows(cons: Constraints) -> dict[str, np.ndarray]:
    return {name: np.array(ca.evalf(ca.vertcat(g))).ravel() for (name, _, _), g in zip(cons.blocks, cons.g,
                                                                                      strict=True)}


@pytest.mark.parametrize("inset", [0.0, INSET])
def test_path_rows_move_the_zmp_bound_inside_the_sole(inset: float) -> None:
    p, st = BipedParams(), GaitSettings()
    path = ca.DM(RNG.uniform(0.1, 2.0, (len(PATH_MARGIN_NAMES), 6)))
    plain, inset_rows = Constraints(), Constraints()
    plain.add_path(path, path_scale(p, st))
    inset_rows.add_path(path, path_scale(p, st), zmp_inset=inset)
    a, b = rows(plain), rows(inset_rows)
    assert a.keys() == b.keys()
    Fy = np.array(path[PATH_MARGIN_NAMES.index("normal_force"), :]).ravel()
    for name in a:
        if name in ("zmp_front", "zmp_back"):
            np.testing.assert_allclose(b[name], a[name] - inset * Fy / path_scale(p, st)["moment"], rtol=1e-14)
        else:
            np.testing.assert_array_equal(b[name], a[name])


def test_impact_rows_move_the_impulse_centre_of_pressure_inside_the_sole() -> None:
    p = BipedParams()
    margins = ca.DM(RNG.uniform(0.1, 2.0, len(IMPACT_MARGIN_NAMES)))
    plain, inset_rows = Constraints(), Constraints()
    plain.add_impact(margins, p)
    inset_rows.add_impact(margins, p, zmp_inset=INSET)
    a, b = rows(plain), rows(inset_rows)
    scale = np.array(impact_scale(p)).ravel()
    Py = float(margins[IMPACT_MARGIN_NAMES.index("impulse_normal")])
    for i, name in enumerate(IMPACT_MARGIN_NAMES):
        want = a[name] - INSET * Py / scale[i] if name in ("impulse_cop_front", "impulse_cop_back") else a[name]
        np.testing.assert_allclose(b[name], want, rtol=1e-14)


def test_no_inset_adds_nothing_to_the_graph() -> None:
    x = ca.SX.sym("x", len(PATH_MARGIN_NAMES), 3)
    a, b = Constraints(), Constraints()
    a.add_path(x, path_scale(BipedParams(), GaitSettings()))
    b.add_path(x, path_scale(BipedParams(), GaitSettings()), zmp_inset=0.0)
    assert str(a.expr) == str(b.expr)
