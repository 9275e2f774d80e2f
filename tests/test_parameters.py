"""BipedParams: the default robot of docs/design.md section 1, round trips, validation."""

from __future__ import annotations

import dataclasses
import json
import math

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from gaitlib import BipedParams
from gaitlib.errors import InvalidInputError

MASS_TOL = 1e-12  # [kg] total mass is a sum of decimal fractions
INERTIA_TOL = 1e-15  # [kg m^2]

MASS_FIELDS = ("foot_mass", "shin_mass", "thigh_mass", "pelvis_mass")


def _non_default() -> BipedParams:
    return BipedParams(
        foot_length=0.23,
        shin_length=0.43,
        thigh_mass=2.7,
        pelvis_mass=0.0,
        thigh_inertia=0.05,
        mu=0.8,
        name="other robot",
    )


def test_default_params_match_design_table():
    p = BipedParams()
    assert p.name == "default"
    assert (p.foot_length, p.ankle_height, p.foot_mass, p.foot_com_height) == (0.20, 0.05, 0.4, 0.025)
    assert (p.shin_length, p.shin_mass, p.shin_com_from_knee) == (0.40, 1.2, 0.20)
    assert (p.thigh_length, p.thigh_mass, p.thigh_com_from_hip) == (0.40, 2.0, 0.20)
    assert (p.pelvis_mass, p.g, p.mu) == (3.0, 9.81, 0.6)


def test_default_total_mass_is_10_2_kg():
    assert BipedParams().total_mass == pytest.approx(10.2, abs=MASS_TOL)


def test_default_inertias_are_m_l_squared_over_12():
    p = BipedParams()
    assert p.inertia('foot') == pytest.approx(0.4 * 0.20**2 / 12.0, abs=INERTIA_TOL)
    assert p.inertia('shin') == pytest.approx(1.2 * 0.40**2 / 12.0, abs=INERTIA_TOL)
    assert p.inertia('thigh') == pytest.approx(2.0 * 0.40**2 / 12.0, abs=INERTIA_TOL)


def test_explicit_inertia_overrides_slender_rod_default():
    p = BipedParams(shin_inertia=0.02)
    assert p.inertia('shin') == 0.02
    assert p.inertia('thigh') == pytest.approx(p.thigh_mass * p.thigh_length**2 / 12.0, abs=INERTIA_TOL)


def test_params_are_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        BipedParams().foot_mass = 1.0  # type: ignore[misc]


@pytest.mark.parametrize("params", [BipedParams(), _non_default()], ids=["default", "non_default"])
def test_dict_round_trip_is_exact(params):
    back = BipedParams.from_dict(params.to_dict())
    assert back == params
    assert back.to_dict() == params.to_dict()


@pytest.mark.parametrize("params", [BipedParams(), _non_default()], ids=["default", "non_default"])
def test_file_round_trip_is_exact(params, tmp_path):
    path = tmp_path / "robot.json"
    params.to_file(path)
    back = BipedParams.from_file(path)
    assert back == params
    assert back.to_dict() == params.to_dict()
    assert json.loads(path.read_text()) == params.to_dict()  # the file is plain JSON data


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("foot_mass", -0.4),
        ("pelvis_mass", -1.0),
        ("shin_length", 0.0),
        ("thigh_length", -0.4),
        ("thigh_mass", math.nan),
        ("g", math.inf),
        ("foot_length", -math.inf),
        ("shin_inertia", -0.01),
        ("shin_mass", "heavy"),
        ("shin_mass", "1.2"),  # a numeric string is still a string, not a mass
        ("mu", None),
    ],
)
def test_invalid_value_raises_value_error_naming_field(field, value):
    with pytest.raises(ValueError, match=field) as info:
        BipedParams(**{field: value})
    assert isinstance(info.value, InvalidInputError)


@pytest.mark.parametrize(
    ("field", "value"),
    [("foot_com_height", 0.06), ("shin_com_from_knee", 0.41), ("thigh_com_from_hip", 0.5)],
)
def test_com_outside_its_link_raises_value_error_naming_field(field, value):
    with pytest.raises(ValueError, match=field):
        BipedParams(**{field: value})


def test_unknown_dict_key_raises_value_error_naming_key():
    data = BipedParams().to_dict() | {"torso_mass": 5.0}
    with pytest.raises(ValueError, match="torso_mass"):
        BipedParams.from_dict(data)


def test_unknown_key_in_file_raises_value_error_naming_key(tmp_path):
    path = tmp_path / "robot.json"
    path.write_text(json.dumps(BipedParams().to_dict() | {"shin_lenght": 0.4}))
    with pytest.raises(ValueError, match="shin_lenght"):
        BipedParams.from_file(path)


_positive_finite = st.floats(min_value=0.0, exclude_min=True, allow_nan=False, allow_infinity=False)


@settings(max_examples=200, deadline=None)
@given(masses=st.tuples(_positive_finite, _positive_finite, _positive_finite, _positive_finite))
@example(masses=(5e-324, 1.2, 2.0, 3.0))  # the smallest positive float: its m L^2 / 12 underflows
def test_any_positive_finite_masses_round_trip_or_are_refused_at_construction(masses):
    try:
        params = BipedParams(**dict(zip(MASS_FIELDS, masses, strict=True)))
    except ValueError as exc:  # only a derived inertia that underflows to zero may be refused
        assert "inertia must be > 0" in str(exc)
        return
    assert BipedParams.from_dict(params.to_dict()) == params
    assert BipedParams.from_dict(json.loads(json.dumps(params.to_dict()))) == params  # what to_file writes
