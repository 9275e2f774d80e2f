"""The pinned and floating-base model: structure, an independent Pinocchio reference, derivatives, input checks."""

from __future__ import annotations

import numpy as np
import pytest
from _pinocchio_model import (
    OTHER_PARAMS,
    Q_RANGE,
    build_pinocchio_biped,
    random_state,
)

from gaitlib import Biped, BipedParams, controller_functions, symbolic_model
from gaitlib.dynamics.model import POINT_NAMES

SEED = 20240611
N_STATES = 12  # random states per check

PIN_TOL = 1e-9  # gaitlib vs Pinocchio (dynamics and kinematics), absolute
SYM_TOL = 1e-13  # symmetry of M, absolute
MIN_EIGENVALUE = 1e-6  # [kg m^2] smallest eigenvalue of M must clear this
ENERGY_TOL = 1e-12  # [J] kinetic energy identity
INVERSE_TOL = 1e-9  # forward dynamics undoes inverse dynamics [rad/s^2]

FD_STEP = 1e-6  # central finite differences in q
FD_STEP_GRAD = 1e-5  # V ~ 80 J: a larger step keeps the round-off of its gradient small
FD_STEP_TIME = 3e-7  # [s] along the closed-loop trajectory (accelerations reach ~1e3 rad/s^2 here)
FD_TOL = 1e-7  # analytic vs central FD derivative, relative to 1 + |value| (observed <= 2e-9)
Y1_TOL = 1e-12  # [m/s]

BASE_RANGE = 1.0  # [m] random floating-base position

EPSILON = 8.0  # [1/s] controller gain of (17), docs/design.md section 4
Z1_PLUS, Z1_MINUS = -0.12, 0.08  # [m]
ALPHA_RANGE = 0.2  # [rad] random Bezier coefficients

PARAM_SETS = [BipedParams(), OTHER_PARAMS]
PARAM_IDS = ["default", "other"]


@pytest.fixture(params=PARAM_SETS, ids=PARAM_IDS)
def params(request) -> BipedParams:
    return request.param


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(SEED)


def _pinned(v: np.ndarray) -> np.ndarray:
    """Floating-base vector with the base at (0, 0, 0)."""
    return np.concatenate([np.zeros(3), v])


def _assert_fd_close(actual, fd) -> None:
    """max |actual - fd| <= FD_TOL (1 + max |actual|)."""
    actual, fd = np.atleast_1d(actual), np.atleast_1d(fd)
    assert np.max(np.abs(actual - fd)) <= FD_TOL * (1.0 + np.max(np.abs(actual))), (actual, fd)


def _central_difference(f, x: np.ndarray, h: float) -> np.ndarray:
    """Jacobian of f at x by central differences, one column per component of x."""
    cols = []
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = h
        cols.append((np.atleast_1d(f(x + e)) - np.atleast_1d(f(x - e))) / (2.0 * h))
    return np.stack(cols, axis=-1)


# --- structure ---------------------------------------------------------------------------------------------


def test_mass_matrix_is_symmetric_positive_definite(params, rng):
    biped = Biped(params)
    for _ in range(N_STATES):
        q, _, _ = random_state(rng)
        M = biped.mass_matrix(q)
        assert M.shape == (5, 5)
        np.testing.assert_allclose(M, M.T, rtol=0.0, atol=SYM_TOL)
        assert np.linalg.eigvalsh(M).min() > MIN_EIGENVALUE


def test_floating_base_mass_matrix_is_symmetric_positive_definite(params, rng):
    model = symbolic_model(params)
    for _ in range(N_STATES):
        qf = np.concatenate([rng.uniform(-BASE_RANGE, BASE_RANGE, 2), rng.uniform(-Q_RANGE, Q_RANGE, 6)])
        M = np.array(model.M_fb(qf))
        np.testing.assert_allclose(M, M.T, rtol=0.0, atol=SYM_TOL)
        assert np.linalg.eigvalsh(M).min() > MIN_EIGENVALUE


def test_forward_dynamics_inverts_inverse_dynamics(params, rng):
    biped = Biped(params)
    for _ in range(N_STATES):
        q, dq, ddq = random_state(rng)
        u = biped.inverse_dynamics(q, dq, ddq)
        np.testing.assert_allclose(biped.forward_dynamics(q, dq, u), ddq, rtol=0.0, atol=INVERSE_TOL)


def test_kinetic_energy_is_half_dq_m_dq(params, rng):
    biped = Biped(params)
    for _ in range(N_STATES):
        q, dq, _ = random_state(rng)
        T, _ = biped.energy(q, dq)
        assert T == pytest.approx(0.5 * dq @ biped.mass_matrix(q) @ dq, abs=ENERGY_TOL)


def test_gravity_is_gradient_of_potential_energy(params, rng):
    biped = Biped(params)
    zero = np.zeros(5)
    for _ in range(N_STATES):
        q, _, _ = random_state(rng)
        grad_V = _central_difference(lambda x: biped.energy(x, zero)[1], q, FD_STEP_GRAD).ravel()
        _assert_fd_close(biped.gravity(q), grad_V)


def test_bias_at_rest_is_gravity(params, rng):
    biped = Biped(params)
    for _ in range(N_STATES):
        q, _, _ = random_state(rng)
        np.testing.assert_allclose(biped.bias(q, np.zeros(5)), biped.gravity(q), rtol=0.0, atol=PIN_TOL)


# --- independent reference: Pinocchio --------------------------------------------------------------------


def test_pinned_mass_matrix_matches_pinocchio_crba(params, rng):
    biped, ref = Biped(params), build_pinocchio_biped(params)
    for _ in range(N_STATES):
        q, _, _ = random_state(rng)
        M_ref = ref.mass_matrix(_pinned(q))[3:, 3:]
        np.testing.assert_allclose(biped.mass_matrix(q), M_ref, rtol=0.0, atol=PIN_TOL)


def test_floating_base_mass_matrix_matches_pinocchio_crba(params, rng):
    model, ref = symbolic_model(params), build_pinocchio_biped(params)
    for _ in range(N_STATES):
        qf = np.concatenate([rng.uniform(-BASE_RANGE, BASE_RANGE, 2), rng.uniform(-Q_RANGE, Q_RANGE, 6)])
        np.testing.assert_allclose(np.array(model.M_fb(qf)), ref.mass_matrix(qf), rtol=0.0, atol=PIN_TOL)


def test_inverse_dynamics_matches_pinocchio_rnea_joint_rows(params, rng):
    biped, ref = Biped(params), build_pinocchio_biped(params)
    for _ in range(N_STATES):
        q, dq, ddq = random_state(rng)
        tau_ref = ref.rnea(_pinned(q), _pinned(dq), _pinned(ddq))[3:]
        np.testing.assert_allclose(biped.inverse_dynamics(q, dq, ddq), tau_ref, rtol=0.0, atol=PIN_TOL)


def test_contact_wrench_matches_pinocchio_rnea_base_rows(params, rng):
    """Base rows of RNEA: (Fx, Fy) on the stance sole and the moment about its mid-point (the RZ axis)."""
    biped, ref = Biped(params), build_pinocchio_biped(params)
    for _ in range(N_STATES):
        q, dq, ddq = random_state(rng)
        lam_ref = ref.rnea(_pinned(q), _pinned(dq), _pinned(ddq))[:3]
        np.testing.assert_allclose(biped.contact_wrench(q, dq, ddq), lam_ref, rtol=0.0, atol=PIN_TOL)


def test_static_contact_force_carries_total_weight(params, rng):
    biped = Biped(params)
    q, _, _ = random_state(rng)
    Fx, Fy, _ = biped.contact_wrench(q, np.zeros(5), np.zeros(5))
    assert Fx == pytest.approx(0.0, abs=PIN_TOL)
    assert Fy == pytest.approx(params.total_mass * params.g, abs=PIN_TOL)


def test_energy_matches_pinocchio(params, rng):
    biped, ref = Biped(params), build_pinocchio_biped(params)
    for _ in range(N_STATES):
        q, dq, _ = random_state(rng)
        T_ref, V_ref = ref.energy(_pinned(q), _pinned(dq))
        T, V = biped.energy(q, dq)
        assert T == pytest.approx(T_ref, abs=PIN_TOL)
        assert V == pytest.approx(V_ref, abs=PIN_TOL)


def test_named_points_match_pinocchio_frames(params, rng):
    biped, ref = Biped(params), build_pinocchio_biped(params)
    for _ in range(N_STATES):
        q, _, _ = random_state(rng)
        points = biped.points(q)
        assert set(points) == set(POINT_NAMES)
        for name in POINT_NAMES:
            np.testing.assert_allclose(
                points[name], ref.position(name, _pinned(q)), rtol=0.0, atol=PIN_TOL, err_msg=name
            )


def test_point_velocities_match_pinocchio_frame_jacobians(params, rng):
    biped, ref = Biped(params), build_pinocchio_biped(params)
    for _ in range(N_STATES):
        q, dq, _ = random_state(rng)
        velocities = biped.point_velocities(q, dq)
        for name in ("hip", "swing_ankle", "swing_toe", "swing_heel"):
            v_ref = ref.planar_jacobian(name, _pinned(q))[:2] @ _pinned(dq)
            np.testing.assert_allclose(velocities[name], v_ref, rtol=0.0, atol=PIN_TOL, err_msg=name)


def test_straight_vertical_leg_puts_hip_at_leg_length(params):
    hip = Biped(params).points(np.zeros(5))["hip"]
    np.testing.assert_allclose(hip, [0.0, params.leg_length], rtol=0.0, atol=PIN_TOL)


# --- derivatives the controller uses ---------------------------------------------------------------------


def test_jz1_matches_finite_differences_of_z1(params, rng):
    model = symbolic_model(params)
    for _ in range(N_STATES):
        q, _, _ = random_state(rng)
        fd = _central_difference(lambda x: float(model.z1(x)), q, FD_STEP).ravel()
        _assert_fd_close(np.array(model.Jz1(q)).ravel(), fd)


def test_z2_is_time_derivative_of_z1(params, rng):
    biped = Biped(params)
    for _ in range(N_STATES):
        q, dq, _ = random_state(rng)
        h = FD_STEP
        fd = (biped.z1(q + h * dq) - biped.z1(q - h * dq)) / (2.0 * h)
        _assert_fd_close(biped.z2(q, dq), fd)


class _ClosedLoop:
    """The controller's u applied in Biped.forward_dynamics, and the outputs along the resulting motion."""

    def __init__(self, params: BipedParams, rng: np.random.Generator) -> None:
        self.biped = Biped(params)
        self.ctrl = controller_functions(self.biped.model)
        self.alpha = rng.uniform(-ALPHA_RANGE, ALPHA_RANGE, (4, 7))
        self.v_d = rng.uniform(0.1, 0.4)  # [m/s]

    def z2(self, q: np.ndarray, dq: np.ndarray) -> float:
        """z2 = Jz1(q) dq, eq. (12)."""
        return (np.array(self.biped.model.Jz1(q)) @ dq).item()

    def outputs(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        y2, dy2, _ = self.ctrl.outputs(q, dq, self.alpha, Z1_PLUS, Z1_MINUS)
        return np.array(y2).ravel(), np.array(dy2).ravel()

    def acceleration(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        u = self.ctrl.control(q, dq, self.alpha, Z1_PLUS, Z1_MINUS, self.v_d, EPSILON)[0]
        return self.biped.forward_dynamics(q, dq, np.array(u).ravel())

    def random_state(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """A random (q, dq) inside the step, z1+ <= z1(q) <= z1- (so 0 <= tau <= 1 and the Bezier
        polynomials stay near their coefficients; far outside, y2 grows like tau^6)."""
        while True:
            q, dq, _ = random_state(rng)
            if Z1_PLUS <= self.biped.z1(q) <= Z1_MINUS:
                return q, dq

    @staticmethod
    def along(q, dq, ddq, t):
        """State at time t on the trajectory through (q, dq) with acceleration ddq (exact to second order)."""
        return q + dq * t + 0.5 * ddq * t**2, dq + ddq * t


def test_controller_gives_first_order_decay_of_z2(params, rng):
    """(O1): d/dt z2 = -eps (z2 - v_d) under the u of (17)."""
    loop = _ClosedLoop(params, rng)
    h = FD_STEP_TIME
    for _ in range(N_STATES):
        q, dq = loop.random_state(rng)
        ddq = loop.acceleration(q, dq)
        z2_p = loop.z2(*loop.along(q, dq, ddq, h))
        z2_m = loop.z2(*loop.along(q, dq, ddq, -h))
        dz2 = (z2_p - z2_m) / (2.0 * h)
        _assert_fd_close(-EPSILON * (loop.z2(q, dq) - loop.v_d), dz2)


def test_controller_outputs_dy2_is_time_derivative_of_y2(params, rng):
    loop = _ClosedLoop(params, rng)
    h = FD_STEP
    for _ in range(N_STATES):
        q, dq = loop.random_state(rng)
        y2_p, _ = loop.outputs(q + h * dq, dq)
        y2_m, _ = loop.outputs(q - h * dq, dq)
        _assert_fd_close(loop.outputs(q, dq)[1], (y2_p - y2_m) / (2.0 * h))


def test_controller_gives_critically_damped_y2(params, rng):
    """(O2): d^2/dt^2 y2 = -2 eps dy2 - eps^2 y2 under the u of (17)."""
    loop = _ClosedLoop(params, rng)
    h = FD_STEP_TIME
    for _ in range(N_STATES):
        q, dq = loop.random_state(rng)
        ddq = loop.acceleration(q, dq)
        _, dy2_p = loop.outputs(*loop.along(q, dq, ddq, h))
        _, dy2_m = loop.outputs(*loop.along(q, dq, ddq, -h))
        ddy2 = (dy2_p - dy2_m) / (2.0 * h)
        y2, dy2 = loop.outputs(q, dq)
        _assert_fd_close(-2.0 * EPSILON * dy2 - EPSILON**2 * y2, ddy2)


def test_controller_y1_is_z2_minus_v_d(params, rng):
    loop = _ClosedLoop(params, rng)
    q, dq = loop.random_state(rng)
    y1 = float(loop.ctrl.control(q, dq, loop.alpha, Z1_PLUS, Z1_MINUS, loop.v_d, EPSILON)[1])
    assert y1 == pytest.approx(loop.z2(q, dq) - loop.v_d, abs=Y1_TOL)


# --- bad input -----------------------------------------------------------------------------------------------

_GOOD = np.full(5, 0.1)
_BAD_VALUES = {
    "too_short": np.zeros(4),
    "column": np.zeros((5, 1)),
    "scalar": 0.0,
    "nan": np.array([0.1, np.nan, 0.0, 0.0, 0.0]),
    "inf": np.array([0.1, 0.0, np.inf, 0.0, 0.0]),
    "text": "q",
}
_CALLS = {
    # method: argument names, in order
    "mass_matrix": ("q",),
    "gravity": ("q",),
    "points": ("q",),
    "z1": ("q",),
    "bias": ("q", "dq"),
    "energy": ("q", "dq"),
    "z2": ("q", "dq"),
    "inverse_dynamics": ("q", "dq", "ddq"),
    "contact_wrench": ("q", "dq", "ddq"),
    "forward_dynamics": ("q", "dq", "u"),
    "impact": ("q_minus", "dq_minus"),
}
_CASES = [
    pytest.param(method, i, bad, id=f"{method}-{arg}-{bad}")
    for method, args in _CALLS.items()
    for i, arg in enumerate(args)
    for bad in _BAD_VALUES
]


@pytest.mark.parametrize(("method", "position", "bad"), _CASES)
def test_bad_input_raises_value_error_naming_argument(method, position, bad):
    args = [_GOOD] * len(_CALLS[method])
    args[position] = _BAD_VALUES[bad]
    name = _CALLS[method][position]
    with pytest.raises(ValueError, match=rf"(?<![A-Za-z_]){name}(?![A-Za-z_])"):
        getattr(Biped(), method)(*args)
