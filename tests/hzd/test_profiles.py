"""Speed profiles v_d(t) and the closed-form solution of (T1) they give."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from gaitlib.errors import InvalidInputError
from gaitlib.hzd.bezier import bezier
from gaitlib.hzd.profiles import SpeedProfile, profile_state

EPS = 8.0  # [1/s]
ODE_TOL = 1e-10  # [m], [m/s]: closed form vs a tight numerical integration of (T1)
PATHS_TOL = 1e-14  # numeric (power basis) vs symbolic (Bezier) evaluation of the same closed form


def _random_profiles(n: int = 5) -> list[tuple[np.ndarray, float]]:
    rng = np.random.default_rng(7)
    return [(rng.uniform(0.1, 0.4, 4), rng.uniform(0.5, 1.4)) for _ in range(n)]


@pytest.mark.parametrize("coeffs, T", _random_profiles())
def test_closed_form_solves_t1(coeffs: np.ndarray, T: float) -> None:
    prof = SpeedProfile(coeffs, T)
    t = np.linspace(0.0, T, 9)
    z1, z2, vd = profile_state(t, T, coeffs, -0.12, 0.21, EPS)
    sol = solve_ivp(lambda s, x: [x[1], -EPS * (x[1] - prof(s))], (0.0, T), [-0.12, 0.21], t_eval=t,
                    rtol=1e-12, atol=1e-13, method="DOP853")
    assert np.max(np.abs(sol.y[0] - z1)) < ODE_TOL
    assert np.max(np.abs(sol.y[1] - z2)) < ODE_TOL
    assert np.allclose(vd, [prof(s) for s in t], atol=1e-15)


@pytest.mark.parametrize("coeffs, T", _random_profiles())
def test_numeric_and_symbolic_closed_forms_agree(coeffs: np.ndarray, T: float) -> None:
    t = ca.SX.sym("t")
    f = ca.Function("f", [t], list(profile_state(t, T, ca.DM(coeffs), -0.12, 0.21, EPS)))
    for s in np.linspace(0.0, T, 7):
        numeric = profile_state(np.array(s), T, coeffs, -0.12, 0.21, EPS)
        symbolic = [float(v) for v in f(s)]
        assert np.max(np.abs(np.array([float(v) for v in numeric]) - symbolic)) < PATHS_TOL


def test_profile_holds_its_last_value_after_its_duration() -> None:
    prof = SpeedProfile([0.2, 0.3, 0.1, 0.25], 0.8)
    assert prof(0.8) == pytest.approx(0.25) and prof(5.0) == pytest.approx(0.25)
    assert prof(0.0) == pytest.approx(0.2) and prof(-1.0) == pytest.approx(0.2)


def test_linear_profile_is_a_straight_line() -> None:
    prof = SpeedProfile.linear(0.15, 0.30, 1.2)
    for t in np.linspace(0.0, 1.2, 5):
        assert prof(t) == pytest.approx(0.15 + 0.15 * t / 1.2, abs=1e-15)


def test_profile_round_trips_through_dict() -> None:
    prof = SpeedProfile([0.2, 0.3, 0.1, 0.25], 0.8)
    assert SpeedProfile.from_dict(prof.to_dict()) == prof


@pytest.mark.parametrize("coeffs, T", [([0.2, np.nan], 1.0), ([], 1.0), ([0.2, 0.3], 0.0), ([0.2], -1.0)])
def test_bad_profile_raises(coeffs: list[float], T: float) -> None:
    with pytest.raises(InvalidInputError):
        SpeedProfile(np.asarray(coeffs, dtype=float), T)


@pytest.mark.parametrize("degree", range(7))
def test_profile_call_is_the_numpy_bezier_bit_for_bit(degree):
    """SpeedProfile.__call__ (Python floats, for the runtime controller's speed) gives exactly the numbers of the
    array evaluation bezier() it replaced: the MuJoCo replays' verdicts stay what they were."""
    rng = np.random.default_rng(degree)
    for _ in range(3000):
        p = SpeedProfile(rng.normal(0.25, 0.05, size=degree + 1), float(rng.uniform(0.3, 1.2)))
        for t in (float(rng.uniform(-0.1, 1.1) * p.duration), 0.0, p.duration, 0.5 * p.duration):
            s = min(max(t / p.duration, 0.0), 1.0)
            assert p(t) == float(bezier(p.coefficients.reshape(1, -1), s)[0]), (degree, t)
