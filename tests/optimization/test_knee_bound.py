"""The certified knee bound of (26): de Casteljau subdivision of a Bezier row (eq. (15)) gives control
points that are linear in alpha, bound the curve for every tau, reproduce it exactly piece by piece, and
whose gap to the curve falls like 1/k^2; the optimiser imposes them and the tolerances live in the
settings."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from gaitlib import GaitProblem, GaitSettings, Surface, bezier, evaluate_orbit
from gaitlib.hzd.bezier import BEZIER_DEGREE, subdivision_matrix
from gaitlib.optimization.nlp import knee_matrix

N_DENSE = 4001  # phases at which a curve's minimum is taken
EXACT = 1e-12  # sub-curves reproduce the curve to rounding
PIECES = (1, 2, 4, 8, 16)

rows = arrays(np.float64, BEZIER_DEGREE + 1, elements=st.floats(-3.0, 3.0, allow_nan=False))


@given(rows)
@settings(max_examples=60, deadline=None)
def test_subdivision_control_points_reproduce_each_sub_curve(a: np.ndarray) -> None:
    k = 4
    cp = a @ subdivision_matrix(k)
    assert cp.shape == (BEZIER_DEGREE * k + 1,)
    for j in range(k):
        local = cp[BEZIER_DEGREE * j:BEZIER_DEGREE * (j + 1) + 1]
        s = np.linspace(0.0, 1.0, 11)
        tau = (j + s) / k
        assert np.allclose(bezier(local[None, :], s)[0], bezier(a[None, :], tau)[0], atol=EXACT, rtol=0)


@given(rows)
@settings(max_examples=60, deadline=None)
def test_subdivision_lower_bound_holds_for_every_tau_and_tightens(a: np.ndarray) -> None:
    curve_min = bezier(a[None, :], np.linspace(0.0, 1.0, N_DENSE))[0].min()
    gaps = []
    for k in PIECES:
        bound = (a @ subdivision_matrix(k)).min()
        assert bound <= curve_min + EXACT  # certified: never above the true minimum
        gaps.append(curve_min - bound)
    assert all(g2 <= g1 + EXACT for g1, g2 in zip(gaps, gaps[1:], strict=False))  # refining never loosens


def test_subdivision_gap_falls_like_one_over_k_squared() -> None:
    a = np.array([0.2, 1.2, -2.5, 2.3, -0.25, -0.37, 0.3])  # a stance-knee row of the shape (26) returns
    curve_min = bezier(a[None, :], np.linspace(0.0, 1.0, 20001))[0].min()
    gap = {k: curve_min - (a @ subdivision_matrix(k)).min() for k in (8, 16, 32)}
    assert gap[16] <= gap[8] / 3.0 and gap[32] <= gap[16] / 3.0, gap  # ~4x per halving


def test_one_piece_is_the_raw_coefficients() -> None:
    assert np.allclose(subdivision_matrix(1), np.eye(BEZIER_DEGREE + 1), atol=EXACT, rtol=0)


@pytest.mark.parametrize("pieces", [0, -1, 2.5])
def test_bad_piece_count_is_refused(pieces: object) -> None:
    with pytest.raises(ValueError, match="pieces"):
        subdivision_matrix(pieces)  # type: ignore[arg-type]


def test_knee_forms_map_alpha_rows_linearly() -> None:
    assert knee_matrix(GaitSettings(knee_bound="hull")).shape == (7, 7)
    assert knee_matrix(GaitSettings(knee_bound="subdivision", knee_resolution=16)).shape == (7, 97)
    assert knee_matrix(GaitSettings(knee_bound="points", knee_resolution=201)).shape == (7, 201)


def test_unknown_knee_bound_is_refused_naming_the_choices() -> None:
    with pytest.raises(ValueError, match="knee_bound.*subdivision.*'convex'"):
        GaitSettings(knee_bound="convex")


def test_settings_round_trip_with_their_tolerances() -> None:
    s = GaitSettings(knee_resolution=8)
    d = s.to_dict()
    assert d["tolerances"]["height"] == s.tolerances.height
    assert GaitSettings.from_dict(d) == s


@pytest.mark.slow
def test_violations_apply_the_settings_tolerances() -> None:
    """One place: a found gait whose toe dips 1e-5 m under h(tau) between points passes with the default
    height tolerance and fails with a tolerance tighter than that dip."""
    sol = GaitProblem().solve(0.30)
    assert sol.found
    dip = -sol.margins["toe_clearance"]
    assert 0.0 < dip < GaitSettings().tolerances.height
    strict = GaitSettings(tolerances={**GaitSettings().tolerances.to_dict(), "height": dip / 10})
    orbit = evaluate_orbit(Surface(sol.alpha, sol.z1_plus, sol.z1_minus), 0.30, settings=strict)
    assert "toe_clearance" in orbit.violations()
