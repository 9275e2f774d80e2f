"""A stored gait as a start of (26) (gaitlib.optimization.sweep.decision_vector): the decision vector rebuilt from a
library's gait record holds the gait's surface, period and z2+, and a pre-impact configuration q- with the stored
outputs (14) and hip position z1- (10), for every gait of the shipped library."""

from __future__ import annotations

import numpy as np

import gaitlib
from gaitlib.dynamics.impact import relabel_matrix
from gaitlib.dynamics.model import symbolic_model
from gaitlib.hzd.outputs import actual_outputs_matrix
from gaitlib.optimization.gait import GaitLayout
from gaitlib.optimization.sweep import decision_vector

EXACT = 1e-10  # decision_vector's own tolerance on the outputs and z1-


def test_every_gait_of_the_shipped_library_gives_its_decision_vector() -> None:
    lib = gaitlib.open_default_library()
    p = lib.params
    model = symbolic_model(p)
    L = GaitLayout(p.nq)
    for v in lib.speeds:
        g = lib.gait(v)
        x = decision_vector(p, v, g.alpha, g.z1_minus, g.period, g.z2_plus)
        assert x is not None and x.shape == (L.size,), v
        q = x[L.q_minus]
        np.testing.assert_allclose(actual_outputs_matrix(p.nq) @ q, g.alpha[:, -1], rtol=0, atol=EXACT)
        assert abs(float(model.z1(q)) - g.z1_minus) <= EXACT
        np.testing.assert_array_equal(x[L.alpha_mid], g.alpha[:, 2:6].ravel(order="F"))
        assert x[L.T] == g.period and x[L.z2_plus] == g.z2_plus
        # and z1+ follows: the relabelled configuration is where the next step starts
        assert abs(float(model.z1(relabel_matrix(p.nq) @ q)) - g.z1_plus) <= 1e-9


def test_a_configuration_that_meets_no_stored_z1_minus_is_refused() -> None:
    lib = gaitlib.open_default_library()
    g = lib.gait(0.25)
    assert decision_vector(lib.params, 0.25, g.alpha, 10.0, g.period, g.z2_plus) is None  # a hip 10 m ahead
