"""Impact map (3)-(6): relabelling, plastic flat-foot touch-down, impulse-momentum balance."""

from __future__ import annotations

import numpy as np
import pytest
from _pinocchio_model import (
    DQ_RANGE,
    OTHER_PARAMS,
    Q_RANGE,
    build_pinocchio_biped,
    flat_foot_configuration,
)
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from gaitlib import Biped, BipedParams, R, impact_map, symbolic_model

SEED = 7
N_STATES = 12  # random pre-impact states per check

ALGEBRA_TOL = 1e-10  # residuals of the linear impact equations (4) [m/s, rad/s, N s]
ENERGY_TOL = 1e-10  # [J] kinetic energy may only decrease, up to round-off
PIN_TOL = 1e-9  # gaitlib vs Pinocchio

PARAM_SETS = [BipedParams(), OTHER_PARAMS]
PARAM_IDS = ["default", "other"]


@pytest.fixture(params=PARAM_SETS, ids=PARAM_IDS)
def params(request) -> BipedParams:
    return request.param


def _pre_impact_states(n: int, seed: int = SEED):
    """n pre-impact states (q-, dq-) with the swing foot flat (th5 = 0)."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield flat_foot_configuration(rng.uniform(-Q_RANGE, Q_RANGE, 4)), rng.uniform(-DQ_RANGE, DQ_RANGE, 5)


def _floating(q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Floating-base state with the stance foot flat at the origin and at rest: qf, v- = (0, 0, 0, dq)."""
    return np.concatenate([np.zeros(3), q]), np.concatenate([np.zeros(3), dq])


def _kinetic_energy(M: np.ndarray, v: np.ndarray) -> float:
    return 0.5 * float(v @ M @ v)


def _momentum_about(model, qf: np.ndarray, v: np.ndarray, point: np.ndarray) -> np.ndarray:
    """(px, py, angular momentum about ``point``) from gaitlib's own floating-base model.

    The generalised momentum M_fb v conjugate to th0 is the angular momentum about the base point (x, y),
    here the origin, because th0 turns the whole robot rigidly about it; shift it to ``point``.
    """
    p = np.array(model.momentum_fb(qf, v)).ravel()
    L_origin = (np.array(model.M_fb(qf)) @ v)[2]
    return np.array([p[0], p[1], L_origin - (point[0] * p[1] - point[1] * p[0])])


# --- relabelling -------------------------------------------------------------------------------------------


def test_relabelling_matrix_is_an_involution():
    np.testing.assert_array_equal(R @ R, np.eye(5))


def test_relabelling_matrix_is_minus_anti_diagonal_identity():
    np.testing.assert_array_equal(R, -np.fliplr(np.eye(5)))


def test_relabelling_maps_absolute_angle_th_i_to_th_5_minus_i():
    """With th0 = 0 before and the new stance foot's angle th0+ = th5- after, th_i+ = th_{5-i}-."""
    rng = np.random.default_rng(SEED)
    for _ in range(N_STATES):
        q = rng.uniform(-Q_RANGE, Q_RANGE, 5)
        th_minus = np.cumsum(np.concatenate([[0.0], q]))
        th_plus = np.cumsum(np.concatenate([[th_minus[5]], R @ q]))
        np.testing.assert_allclose(th_plus, th_minus[::-1], rtol=0.0, atol=ALGEBRA_TOL)


def test_impact_relabels_configuration_with_r(params):
    biped = Biped(params)
    for q, dq in _pre_impact_states(N_STATES):
        q_plus, _ = biped.impact(q, dq)
        np.testing.assert_array_equal(q_plus, R @ q)


# --- the impact equations (4)-(5) ----------------------------------------------------------------------------


def test_impact_never_increases_kinetic_energy(params):
    model = symbolic_model(params)
    for q, dq in _pre_impact_states(N_STATES):
        res = impact_map(model, q, dq)
        qf, v_minus = _floating(q, dq)
        M = np.array(model.M_fb(qf))
        assert _kinetic_energy(M, res.v_plus) <= _kinetic_energy(M, v_minus) + ENERGY_TOL


def test_landing_sole_is_at_rest_after_impact(params):
    model = symbolic_model(params)
    for q, dq in _pre_impact_states(N_STATES):
        res = impact_map(model, q, dq)
        qf, _ = _floating(q, dq)
        J = np.array(model.J_swing_foot(qf))
        np.testing.assert_allclose(J @ res.v_plus, np.zeros(3), rtol=0.0, atol=ALGEBRA_TOL)


def test_impulse_equals_change_of_linear_momentum(params):
    model = symbolic_model(params)
    for q, dq in _pre_impact_states(N_STATES):
        res = impact_map(model, q, dq)
        qf, v_minus = _floating(q, dq)
        dp = np.array(model.momentum_fb(qf, res.v_plus)).ravel() - np.array(model.momentum_fb(qf, v_minus)).ravel()
        np.testing.assert_allclose(res.impulse[:2], dp, rtol=0.0, atol=ALGEBRA_TOL)


def test_angular_impulse_equals_change_of_angular_momentum_about_landing_sole(params):
    model, biped = symbolic_model(params), Biped(params)
    for q, dq in _pre_impact_states(N_STATES):
        res = impact_map(model, q, dq)
        qf, v_minus = _floating(q, dq)
        sole = biped.points(q)["swing_sole"]
        dH = _momentum_about(model, qf, res.v_plus, sole) - _momentum_about(model, qf, v_minus, sole)
        np.testing.assert_allclose(res.impulse, dH, rtol=0.0, atol=ALGEBRA_TOL)


def test_post_impact_pinned_velocity_is_relabelled_joint_velocity(params):
    model, biped = symbolic_model(params), Biped(params)
    for q, dq in _pre_impact_states(N_STATES):
        res = impact_map(model, q, dq)
        np.testing.assert_allclose(res.dq_plus, R @ res.v_plus[3:], rtol=0.0, atol=ALGEBRA_TOL)
        q_plus, dq_plus = biped.impact(q, dq)
        np.testing.assert_array_equal(q_plus, res.q_plus)
        np.testing.assert_array_equal(dq_plus, res.dq_plus)


def test_trailing_toe_and_heel_velocities_match_pinocchio_frames(params):
    model, ref = symbolic_model(params), build_pinocchio_biped(params)
    for q, dq in _pre_impact_states(N_STATES):
        res = impact_map(model, q, dq)
        qf, _ = _floating(q, dq)
        vy = [(ref.planar_jacobian(name, qf) @ res.v_plus)[1] for name in ("stance_toe", "stance_heel")]
        np.testing.assert_allclose(res.trailing_toe_heel_vy, vy, rtol=0.0, atol=PIN_TOL)


def test_landing_velocity_is_pre_impact_swing_sole_velocity(params):
    model, ref = symbolic_model(params), build_pinocchio_biped(params)
    for q, dq in _pre_impact_states(N_STATES):
        res = impact_map(model, q, dq)
        qf, v_minus = _floating(q, dq)
        expected = (ref.planar_jacobian("swing_sole", qf) @ v_minus)[:2]
        np.testing.assert_allclose(res.landing_velocity, expected, rtol=0.0, atol=PIN_TOL)


def test_swing_foot_jacobian_matches_pinocchio_frame_jacobian(params):
    model, ref = symbolic_model(params), build_pinocchio_biped(params)
    for q, _ in _pre_impact_states(N_STATES):
        qf, _ = _floating(q, np.zeros(5))
        np.testing.assert_allclose(
            np.array(model.J_swing_foot(qf)), ref.planar_jacobian("swing_sole", qf), rtol=0.0, atol=PIN_TOL
        )


def test_impulse_equals_momentum_change_of_pinocchio_reference(params):
    """The impulse balances the momentum change of the independent Pinocchio robot, about the landing sole."""
    model, ref = symbolic_model(params), build_pinocchio_biped(params)
    for q, dq in _pre_impact_states(N_STATES):
        res = impact_map(model, q, dq)
        qf, v_minus = _floating(q, dq)
        sole = ref.position("swing_sole", qf)
        dH = ref.momentum_about(sole, qf, res.v_plus) - ref.momentum_about(sole, qf, v_minus)
        np.testing.assert_allclose(res.impulse, dH, rtol=0.0, atol=PIN_TOL)


# --- property test -----------------------------------------------------------------------------------------

_angles = hnp.arrays(np.float64, 4, elements=st.floats(-Q_RANGE, Q_RANGE))
_rates = hnp.arrays(np.float64, 5, elements=st.floats(-DQ_RANGE, DQ_RANGE))


@settings(max_examples=150, deadline=None)
@given(q1_to_q4=_angles, dq=_rates, other_robot=st.booleans())
def test_kinetic_energy_never_increases_for_any_flat_foot_state(q1_to_q4, dq, other_robot):
    model = symbolic_model(OTHER_PARAMS if other_robot else BipedParams())
    q = flat_foot_configuration(q1_to_q4)
    res = impact_map(model, q, dq)
    qf, v_minus = _floating(q, dq)
    M = np.array(model.M_fb(qf))
    assert _kinetic_energy(M, res.v_plus) <= _kinetic_energy(M, v_minus) + ENERGY_TOL
