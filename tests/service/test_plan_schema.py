"""The published plan schema (docs/plan.schema.json): it is what the code generates, it is valid JSON Schema
2020-12, and every plan the service serves validates against it (a real validator, the jsonschema package)."""

from __future__ import annotations

import jsonschema
import pytest
from _service_support import PLAN_SCHEMA, assert_valid_plan

from service.plan_schema import DIALECT, plan_schema, plan_schema_text
from service.schemas import PLAN_SCHEMA_VERSION


def test_schema_file_is_what_the_model_generates():
    assert PLAN_SCHEMA.read_text() == plan_schema_text(), (
        "docs/plan.schema.json is out of date: python -m service.plan_schema --out docs/plan.schema.json")


def test_schema_is_2020_12_and_requires_schema_version():
    schema = plan_schema()
    assert schema["$schema"] == DIALECT
    assert "schema_version" in schema["required"]
    assert schema["properties"]["schema_version"]["const"] == PLAN_SCHEMA_VERSION


def test_every_step_field_with_a_unit_says_it():
    steps = plan_schema()["$defs"]
    for model, field, unit in (("PlanStepPublic", "epsilon", "[1/s]"), ("PlanStepPublic", "z2_plus", "[m/s]"),
                               ("PlanStepPublic", "duration", "[s]"), ("PlanStepPublic", "effort", "[N^2 m^2 s]"),
                               ("SurfacePublic", "z1_plus", "[m]"), ("SurfacePublic", "alpha", "[rad]"),
                               ("ProfilePublic", "coefficients", "[m/s]")):
        assert unit in steps[model]["properties"][field]["description"], (model, field)


@pytest.mark.parametrize("method", ["ramp", "same_surface", "connecting", "best"])
def test_served_library_plan_validates_against_published_schema(client, method):
    plan = client.plan_json(0.28, 0.30, steps=3, method=method)
    assert plan["schema_version"] == PLAN_SCHEMA_VERSION
    assert_valid_plan(plan)


def test_served_on_demand_plan_validates_and_a_broken_one_does_not(client):
    plan = client.plan_json(0.285, 0.30, method="same_surface")
    assert plan["source"] == "on_demand"
    assert_valid_plan(plan)
    for broken in ({k: v for k, v in plan.items() if k != "schema_version"}, {**plan, "schema_version": "0.9"},
                   {**plan, "steps": [{**plan["steps"][0], "epsilon": "8"}] + plan["steps"][1:]}):
        with pytest.raises(jsonschema.ValidationError):
            assert_valid_plan(broken)
