"""The published JSON Schema of a served plan (docs/plan.schema.json), generated from :class:`~.schemas.PlanPublic`.

``python -m service.plan_schema --out docs/plan.schema.json`` writes it; tests/service/test_plan_schema.py checks
that the file in the repository is what this module generates, so the schema cannot drift from the model. The
file is JSON Schema 2020-12 (pydantic's ``$defs``/``$ref`` layout), every field's unit in its description, and
every plan the service sends carries its ``schema_version``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .schemas import PLAN_SCHEMA_VERSION, PlanPublic

__all__ = ["DIALECT", "plan_schema", "plan_schema_text", "main"]

DIALECT = "https://json-schema.org/draft/2020-12/schema"


def plan_schema() -> dict[str, Any]:
    """The JSON Schema (2020-12) of a plan as ``POST /v1/plans`` serves it (the response body)."""
    body = PlanPublic.model_json_schema(mode="serialization")
    body.pop("title", None)
    body.pop("description", None)
    head = {"$schema": DIALECT, "title": "gaitlib transition plan",
            "description": (f"A transition plan as the gaitlib service serves it (POST /v1/plans; schema_version "
                            f"{PLAN_SCHEMA_VERSION}): the initial orbit's step, the N transition steps and the final "
                            "orbit's step, each with what the controller (17) needs (surface alpha, z1+, z1-, "
                            "epsilon, the v_d profile) and what the reduced model predicts. "
                            "gaitlib.TransitionPlan.from_dict reads it back. Units are SI and given in each field's "
                            "description; a number that is not finite is null.")}
    return {**head, **body}


def plan_schema_text() -> str:
    """:func:`plan_schema` as the file holds it (two-space indent, keys in the model's order, a final newline)."""
    return json.dumps(plan_schema(), indent=2, ensure_ascii=False) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m service.plan_schema",
                                description="Write the JSON Schema of a served plan (docs/plan.schema.json).")
    p.add_argument("--out", type=Path, default=None, help="the file to write (default: print to stdout)")
    args = p.parse_args(argv)
    text = plan_schema_text()
    if args.out is None:
        sys.stdout.write(text)
    else:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
