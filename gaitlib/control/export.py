"""The controller (17) of one robot as self-contained C99: ``gaitlib export controller --robot FILE --out DIR``.

CasADi's code generation writes the mathematics for that robot (phzd_model.c: ``control`` of (17) from
:func:`gaitlib.controller_functions` without the inspection-only decoupling matrix, the impact map (3)-(5) and the
swing sole's height for the guard (8)); hand-written C (gaitlib/control/c/phzd.c) runs a plan with it as
:class:`~gaitlib.control.PlanController` does (phase, steps, v_d, touch-down, the held final orbit). A plan is data:
read at run time from the flat text file :func:`write_plan_file` writes (``gaitlib export plan``), or compiled in
(``--plan``: phzd_plan_data.c). Nothing but libm; a Makefile builds libphzd.a, libphzd.so and an example.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from .._version import __version__
from ..dynamics.impact import impact_function
from ..dynamics.model import symbolic_model
from ..errors import InvalidInputError
from ..hzd.controller import controller_functions
from ..parameters import BipedParams
from ..runs import predictions_of
from ..transitions.plans import TransitionPlan
from .controller import FLOOR_TOLERANCE, GUARD_PHASE, plan_of, robot_of

__all__ = ["ROLE_CODES", "MAX_COEFFS", "ExportedFiles", "robot_digest", "model_functions", "plan_records",
           "plan_text", "write_plan_file", "export_controller"]

#: The roles of the steps as the C code numbers them (phzd.h: PHZD_GAIT, ...).
ROLE_CODES = {"gait": 0, "initial_orbit": 1, "transition": 2, "final_orbit": 3}
#: Most Bezier coefficients of a v_d profile the C structs hold (the planner's profiles have PROFILE_DEGREE + 1 = 4).
MAX_COEFFS = 16
PLAN_FORMAT = "phzd-plan"
PLAN_FORMAT_VERSION = 1
C_SOURCES = ("phzd.h", "phzd.c", "main.c", "Makefile")


@dataclass(frozen=True)
class ExportedFiles:
    """What :func:`export_controller` wrote: the directory, its files, the robot and whether a plan is compiled in."""

    directory: Path
    files: tuple[Path, ...]
    robot: BipedParams
    builtin_plan: bool


def robot_digest(params: BipedParams) -> str:
    """The first 16 hex digits of the SHA-256 of the robot's parameters (its dict as sorted JSON): a plan file and
    a compiled controller must carry the same."""
    return hashlib.sha256(json.dumps(params.to_dict(), sort_keys=True).encode()).hexdigest()[:16]


def model_functions(params: BipedParams) -> tuple[ca.Function, ca.Function, ca.Function]:
    """The three CasADi Functions the C code evaluates, built from gaitlib's own (no second implementation):

    - ``phzd_control(q, dq, alpha, z1_plus, z1_minus, v_d, epsilon) -> (u, y1, y2, dy2, tau)``: (17), the
      ``runtime`` Function of :func:`gaitlib.controller_functions`;
    - ``phzd_impact(q_minus, dq_minus) -> (q_plus, dq_plus)``: the impact map (3)-(5);
    - ``phzd_swing_height(q) -> height``: the swing sole mid-point's height above the floor [m], the guard (8).
    """
    model = symbolic_model(params)
    runtime = controller_functions(model).runtime
    args = runtime.sx_in()
    ctrl = ca.Function("phzd_control", args, [ca.densify(o) for o in runtime.call(args)], runtime.name_in(),
                       runtime.name_out())
    impact = impact_function(model)
    args = impact.sx_in()
    outs = impact.call(args)
    reset = ca.Function("phzd_impact", args, [ca.densify(outs[0]), ca.densify(outs[1])], ["q_minus", "dq_minus"],
                        ["q_plus", "dq_plus"])
    q = ca.SX.sym("q", params.nq)
    sole = model.swing_foot(ca.vertcat(ca.SX.zeros(3), q))
    height = ca.Function("phzd_swing_height", [q], [ca.densify(sole[1])], ["q"], ["height"])
    return ctrl, reset, height


def plan_records(plan_or_gait: Any) -> tuple[list[dict[str, Any]], np.ndarray, np.ndarray, BipedParams]:
    """The steps of a plan or a gait as the C code holds them (role code, alpha row by row, z1+, z1-, epsilon, the
    v_d profile's coefficients and duration), its initial post-impact state (q0, dq0) and its robot. A gait is one
    step with a constant profile (its speed), held forever."""
    plan_or_gait = plan_of(plan_or_gait)
    _, params, q0, dq0 = predictions_of(plan_or_gait, len(plan_or_gait.steps)
                                        if isinstance(plan_or_gait, TransitionPlan) else 1)
    if isinstance(plan_or_gait, TransitionPlan):
        steps = [(s.role, s.surface, s.epsilon, s.profile.coefficients, s.profile.duration) for s in plan_or_gait.steps]
    else:
        orbit = plan_or_gait.orbit
        steps = [("gait", orbit.surface, float(orbit.epsilon), np.array([float(orbit.speed)]), float(orbit.period))]
    records = []
    for role, surface, epsilon, coeffs, duration in steps:
        if not 1 <= len(coeffs) <= MAX_COEFFS:
            raise InvalidInputError(f"a step's v_d profile must have 1 to {MAX_COEFFS} coefficients for the C "
                                    f"export, got {len(coeffs)}")
        records.append({"role": ROLE_CODES[role], "alpha": np.asarray(surface.alpha, dtype=float),
                        "z1_plus": float(surface.z1_plus), "z1_minus": float(surface.z1_minus),
                        "epsilon": float(epsilon), "duration": float(duration),
                        "coeffs": [float(c) for c in coeffs]})
    return records, np.asarray(q0, dtype=float), np.asarray(dq0, dtype=float), params


def _num(x: float) -> str:
    return repr(float(x))  # the shortest text that reads back as the same double (C's strtod rounds correctly)


def plan_text(plan_or_gait: Any) -> str:
    """The plan file of phzd.h's ``phzd_plan_load`` (whitespace-separated numbers; docs/control.md)."""
    records, q0, dq0, params = plan_records(plan_or_gait)
    ny, nb = records[0]["alpha"].shape
    lines = [f"{PLAN_FORMAT} {PLAN_FORMAT_VERSION} {robot_digest(params)} {params.nq} {ny} {nb} {len(records)}",
             " ".join(map(_num, q0)), " ".join(map(_num, dq0))]
    for r in records:
        lines.append(f"{r['role']} {_num(r['z1_plus'])} {_num(r['z1_minus'])} {_num(r['epsilon'])} "
                     f"{_num(r['duration'])} {len(r['coeffs'])} " + " ".join(map(_num, r["coeffs"])))
        lines += [" ".join(map(_num, row)) for row in r["alpha"]]
    return "\n".join(lines) + "\n"


def write_plan_file(plan_or_gait: Any, path: str | Path) -> Path:
    """Write :func:`plan_text` to ``path`` (``gaitlib export plan plan.json --out plan.txt``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(plan_text(plan_or_gait))
    return path


def _c_list(xs: Any) -> str:
    return "{" + ", ".join(_num(x) for x in xs) + "}"


def _plan_data_c(plan_or_gait: Any | None) -> str:
    head = "/* phzd_plan_data.c: the plan compiled in, written by gaitlib export controller. */\n"
    head += "#include \"phzd.h\"\n\n"
    if plan_or_gait is None:
        return head + "const phzd_plan *phzd_builtin_plan(void) { return 0; }\n"
    records, q0, dq0, _ = plan_records(plan_or_gait)
    steps = []
    for r in records:
        alpha = "{" + ", ".join(_c_list(row) for row in r["alpha"]) + "}"
        steps.append(f"    {{{r['role']}, {alpha},\n     {_num(r['z1_plus'])}, {_num(r['z1_minus'])}, "
                     f"{_num(r['epsilon'])}, {_num(r['duration'])}, {len(r['coeffs'])}, {_c_list(r['coeffs'])}}}")
    return (head + f"static const phzd_step steps[{len(records)}] = {{\n" + ",\n".join(steps) + "\n};\n\n"
            f"static const phzd_plan plan = {{{len(records)}, steps, {_c_list(q0)}, {_c_list(dq0)}, 0}};\n\n"
            "const phzd_plan *phzd_builtin_plan(void) { return &plan; }\n")


def export_controller(robot: Any, out: str | Path, plan: Any | None = None) -> ExportedFiles:
    """Write the C99 controller of ``robot`` (a BipedParams or a robot file) to the directory ``out``: phzd.h (the
    API), phzd.c (the plan runtime), phzd_model.c/.h (CasADi's code of (17), the impact map and the guard's height),
    phzd_plan_data.c (the plan compiled in, or none), main.c (an example) and a Makefile.

    Raises:
        InvalidInputError: the robot cannot be read, or ``plan`` is for another robot.
    """
    params = robot_of(robot)
    if plan is not None:
        plan = plan_of(plan)
        if plan.params != params:
            raise InvalidInputError(f"the plan is for robot {plan.params.name!r}, not for the robot exported "
                                    f"({params.name!r}): plan for that robot, or export its robot")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    fns = model_functions(params)
    gen = ca.CodeGenerator("phzd_model.c", {"with_header": True})
    for fn in fns:
        gen.add(fn)
    gen.generate(str(out) + "/")
    ny, nb = fns[0].size_in(2)
    subs = {"@ROBOT_NAME@": params.name, "@GAITLIB_VERSION@": __version__, "@NQ@": str(params.nq),
            "@NY@": str(ny), "@NB@": str(nb), "@MAX_COEFFS@": str(MAX_COEFFS),
            "@ROBOT_DIGEST@": robot_digest(params), "@GUARD_PHASE@": _num(GUARD_PHASE),
            "@FLOOR_TOLERANCE@": _num(FLOOR_TOLERANCE)}
    written = [out / "phzd_model.c", out / "phzd_model.h"]
    source = resources.files("gaitlib.control") / "c"
    for name in C_SOURCES:
        text = (source / name).read_text()
        for key, value in subs.items():
            text = text.replace(key, value)
        (out / name).write_text(text)
        written.append(out / name)
    (out / "phzd_plan_data.c").write_text(_plan_data_c(plan))
    written.append(out / "phzd_plan_data.c")
    for stale in ("libphzd.a", "libphzd.so", "phzd_example"):
        (out / stale).unlink(missing_ok=True)
    for obj in out.glob("*.o"):
        obj.unlink()
    return ExportedFiles(directory=out, files=tuple(written), robot=params, builtin_plan=plan is not None)
