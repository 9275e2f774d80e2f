"""Table I of the seed: J2 (31) of the three 3-step transition controllers u1, u2, u3 on this robot.

For each row v1 -> v2 of the seed's Table I:

- u1: the ramp of Remark 1 on PZ_alpha(v_f) (``method="ramp"``);
- u2: the optimal profile of (29) on PZ_alpha(v_f) (``method="same_surface"``);
- u3: the chain of one-step connecting surfaces (30) through equally spaced intermediate speeds, from
  O(v1, alpha(v1)) to O(v2, alpha(v2)) (``method="connecting"``);

and the two improvements as the seed defines them (Table I, last two columns):

    (J2(u1) - J2(u2)) / J2(u1) * 100,        (J2(u2) - J2(u3)) / J2(u2) * 100.

The seed's numbers belong to another robot (docs/design.md section 5): they are kept beside ours as data
(:data:`SEED_TABLE1`) so that the orderings and percentages can be compared, not the absolute values. Each
plan also says whether its constraints hold on the fine grid (``ok``): on PZ_alpha(0.30) the slow orbits
violate the ZMP constraint, so u1 and u2 from or to slow speeds are the least-violating plans, not feasible
ones.
"""

from __future__ import annotations

import json
import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InvalidInputError, SolverFailedError
from ..limits import DEFAULT_SPEED_RANGE, V_F, check_speed, check_steps
from ..parameters import BipedParams
from ..planner import plan_transition
from ..settings import GaitSettings
from ..transitions.plans import TransitionPlan, improvement

__all__ = [
    "OPTIMAL",
    "TABLE1_ROWS",
    "SEED_TABLE1",
    "METHOD_OF",
    "SeedRow",
    "Table1Row",
    "Table1Result",
    "improvement",
    "table1",
    "main_table1",
]

log = logging.getLogger(__name__)

#: The controllers of Table I and the planner method that produces each.
METHOD_OF = {"u1": "ramp", "u2": "same_surface", "u3": "connecting"}
#: Beyond the seed: the whole transition optimised as one NLP (``table1(optimal=True)``; minutes per row).
OPTIMAL = "opt"


@dataclass(frozen=True)
class SeedRow:
    """One row of the seed's Table I (its own robot): J2 of u1, u2, u3 and the two improvements [%]."""

    v1: float  # [m/s]
    v2: float  # [m/s]
    J2_u1: float
    J2_u2: float
    J2_u3: float
    improvement_u2: float  # (J2(u1) - J2(u2)) / J2(u1) * 100, as printed
    improvement_u3: float  # (J2(u2) - J2(u3)) / J2(u2) * 100, as printed

    def to_dict(self) -> dict[str, float]:
        return {"v1": self.v1, "v2": self.v2, "J2_u1": self.J2_u1, "J2_u2": self.J2_u2, "J2_u3": self.J2_u3,
                "improvement_u2": self.improvement_u2, "improvement_u3": self.improvement_u3}


#: The seed's Table I, copied from the paper (section V).
SEED_TABLE1: tuple[SeedRow, ...] = (
    SeedRow(0.15, 0.20, 0.9862, 0.7062, 0.3033, 28.3908, 57.0518),
    SeedRow(0.15, 0.22, 0.9687, 0.7297, 0.3544, 24.6650, 51.4321),
    SeedRow(0.15, 0.24, 0.9864, 0.7849, 0.4138, 20.4228, 47.2799),
    SeedRow(0.15, 0.26, 1.0351, 0.8662, 0.4993, 16.3183, 42.3574),
    SeedRow(0.15, 0.28, 1.1123, 0.9791, 0.5961, 11.9716, 39.1176),
    SeedRow(0.15, 0.30, 1.2244, 1.1251, 0.7116, 8.1151, 36.7523),
    SeedRow(0.30, 0.25, 0.3346, 0.3149, 0.2681, 5.8885, 14.8619),
    SeedRow(0.30, 0.23, 0.3835, 0.3509, 0.3101, 8.5029, 11.6272),
    SeedRow(0.30, 0.21, 0.4444, 0.4128, 0.3519, 7.1226, 14.7529),
    SeedRow(0.30, 0.19, 0.5327, 0.4962, 0.4324, 6.8565, 12.8577),
    SeedRow(0.30, 0.17, 0.6540, 0.6026, 0.5308, 7.8580, 11.9150),
    SeedRow(0.30, 0.15, 0.7989, 0.7311, 0.6434, 8.4821, 11.9956),
)

#: The rows (v1, v2) [m/s] of Table I, in the seed's order.
TABLE1_ROWS: tuple[tuple[float, float], ...] = tuple((r.v1, r.v2) for r in SEED_TABLE1)

SPEED_MATCH = 1e-9  # [m/s] a row is the seed's row when both speeds agree to this


def _seed_row(v1: float, v2: float) -> SeedRow | None:
    for r in SEED_TABLE1:
        if abs(r.v1 - v1) < SPEED_MATCH and abs(r.v2 - v2) < SPEED_MATCH:
            return r
    return None


@dataclass(frozen=True)
class Table1Row:
    """One transition v1 -> v2 with the three plans (or the error that stopped one) and the seed's row.

    Attributes:
        plans: "u1", "u2", "u3" -> the plan (missing if its solve raised; see ``errors``).
        errors: "u1", "u2", "u3" -> why that plan could not be made.
        seed: the seed's numbers for the same row (None for a row the seed does not have).
    """

    v1: float  # [m/s]
    v2: float  # [m/s]
    plans: dict[str, TransitionPlan]
    errors: dict[str, str] = field(default_factory=dict)
    seed: SeedRow | None = None

    def J2(self, u: str) -> float:
        """J2 (31) of controller ``u`` ("u1", "u2", "u3" or "opt"); NaN if it has no plan."""
        plan = self.plans.get(u)
        return plan.J2 if plan is not None else math.nan

    def ok(self, u: str) -> bool:
        """Whether controller ``u``'s plan exists, its solves converged and its constraints hold."""
        plan = self.plans.get(u)
        return plan is not None and plan.ok

    @property
    def improvement_u2(self) -> float:
        """(J2(u1) - J2(u2)) / J2(u1) * 100 [%]."""
        return improvement(self.J2("u1"), self.J2("u2"))

    @property
    def improvement_u3(self) -> float:
        """(J2(u2) - J2(u3)) / J2(u2) * 100 [%]."""
        return improvement(self.J2("u2"), self.J2("u3"))

    @property
    def u2_beats_u1(self) -> bool:
        """The seed's first ordering J2(u2) < J2(u1)."""
        return self.J2("u2") < self.J2("u1")

    @property
    def u3_beats_u2(self) -> bool:
        """The seed's second ordering J2(u3) < J2(u2)."""
        return self.J2("u3") < self.J2("u2")

    @property
    def improvement_opt(self) -> float:
        """(J2(u2) - J2(opt)) / J2(u2) * 100 [%]: what optimising the whole transition gains over (29)."""
        return improvement(self.J2("u2"), self.J2(OPTIMAL))

    @property
    def improvement_opt_u3(self) -> float:
        """(J2(u3) - J2(opt)) / J2(u3) * 100 [%]."""
        return improvement(self.J2("u3"), self.J2(OPTIMAL))

    def summary(self) -> dict[str, Any]:
        """Plain data: speeds, J2 and ok of each controller, the improvements, the orderings, the seed's row."""
        out: dict[str, Any] = {"v1": self.v1, "v2": self.v2}
        if OPTIMAL in self.plans or OPTIMAL in self.errors:
            out.update({f"J2_{OPTIMAL}": _num(self.J2(OPTIMAL)), f"ok_{OPTIMAL}": self.ok(OPTIMAL),
                        "improvement_opt": _num(self.improvement_opt),
                        "improvement_opt_u3": _num(self.improvement_opt_u3)})
        for u in METHOD_OF:
            out[f"J2_{u}"] = _num(self.J2(u))
            out[f"ok_{u}"] = self.ok(u)
        out.update({"improvement_u2": _num(self.improvement_u2), "improvement_u3": _num(self.improvement_u3),
                    "u2_beats_u1": self.u2_beats_u1, "u3_beats_u2": self.u3_beats_u2,
                    "violations": {u: dict(p.violations) for u, p in self.plans.items()},
                    "errors": dict(self.errors), "seed": self.seed.to_dict() if self.seed else None})
        return out

    def to_dict(self) -> dict[str, Any]:
        return self.summary() | {"plans": {u: p.to_dict() for u, p in self.plans.items()}}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Table1Row:
        v1, v2 = float(d["v1"]), float(d["v2"])
        return cls(v1=v1, v2=v2, plans={u: TransitionPlan.from_dict(p) for u, p in d.get("plans", {}).items()},
                   errors=dict(d.get("errors", {})), seed=_seed_row(v1, v2))


def _num(x: float) -> float | None:
    """JSON has no NaN: a missing number is null."""
    return None if not math.isfinite(x) else float(x)


def _fmt(x: float | None, digits: int = 4) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


@dataclass(frozen=True)
class Table1Result:
    """Table I on this robot: one :class:`Table1Row` per transition, and how it was computed.

    Attributes:
        rows: the rows, in the order asked for.
        v_f: the speed whose optimal surface carries u1 and u2 [m/s].
        steps: N, the transition steps of every plan.
        wall_time: time to compute the table in this process [s] (solves cached per process are free).
    """

    rows: tuple[Table1Row, ...]
    v_f: float
    steps: int
    wall_time: float = 0.0
    params: BipedParams = field(default_factory=BipedParams)
    settings: GaitSettings = field(default_factory=GaitSettings)

    @property
    def has_optimal(self) -> bool:
        """Whether the table was computed with the optimal transition (``table1(optimal=True)``)."""
        return any(OPTIMAL in r.plans or OPTIMAL in r.errors for r in self.rows)

    @property
    def complete(self) -> bool:
        """Every row has all its plans (three, or four with the optimal transition)."""
        n = len(METHOD_OF) + (1 if self.has_optimal else 0)
        return all(not r.errors and len(r.plans) == n for r in self.rows)

    def orderings(self) -> dict[str, list[tuple[float, float]]]:
        """Rows (v1, v2) where each of the seed's orderings holds / fails on this robot."""
        out: dict[str, list[tuple[float, float]]] = {
            "u2_beats_u1": [], "u2_not_better_than_u1": [], "u3_beats_u2": [], "u3_not_better_than_u2": []}
        for r in self.rows:
            out["u2_beats_u1" if r.u2_beats_u1 else "u2_not_better_than_u1"].append((r.v1, r.v2))
            out["u3_beats_u2" if r.u3_beats_u2 else "u3_not_better_than_u2"].append((r.v1, r.v2))
        return out

    def to_markdown(self) -> str:
        """Ours beside the seed's: J2 of u1, u2, u3, both improvements [%], and whether each plan is ok."""
        head = ("| v1 -> v2 [m/s] | J2(u1) | J2(u2) | J2(u3) | (u1-u2)/u1 [%] | (u2-u3)/u2 [%] | ok u1/u2/u3 "
                "| seed J2(u1) | seed J2(u2) | seed J2(u3) | seed (u1-u2)/u1 [%] | seed (u2-u3)/u2 [%] |")
        lines = [f"Table I on this robot (v_f = {self.v_f:.2f} m/s, N = {self.steps} transition steps; "
                 "J2 of (31) over N + 2 steps)", "", head, "|" + "---|" * 12]
        for r in self.rows:
            s = r.seed
            ok = "/".join("yes" if r.ok(u) else "no" for u in METHOD_OF)
            seed = ([_fmt(s.J2_u1), _fmt(s.J2_u2), _fmt(s.J2_u3), _fmt(s.improvement_u2, 2),
                     _fmt(s.improvement_u3, 2)] if s else ["n/a"] * 5)
            cells = [f"{r.v1:.2f} -> {r.v2:.2f}", _fmt(r.J2("u1")), _fmt(r.J2("u2")), _fmt(r.J2("u3")),
                     _fmt(r.improvement_u2, 2), _fmt(r.improvement_u3, 2), ok, *seed]
            lines.append("| " + " | ".join(cells) + " |")
        o = self.orderings()
        lines += ["", f"J2(u2) < J2(u1) (seed: every row): holds in {len(o['u2_beats_u1'])} of {len(self.rows)} rows"
                  + (f"; fails for {_pairs(o['u2_not_better_than_u1'])}" if o["u2_not_better_than_u1"] else ""),
                  f"J2(u3) < J2(u2) (seed: every row): holds in {len(o['u3_beats_u2'])} of {len(self.rows)} rows"
                  + (f"; fails for {_pairs(o['u3_not_better_than_u2'])}" if o["u3_not_better_than_u2"] else ""),
                  "ok = every solve converged and every constraint of docs/design.md section 4 holds on the fine grid; "
                  "a plan that is not ok is (29)'s least-violating plan (elastic contact slack) or a ramp that "
                  "breaks a constraint."]
        if self.has_optimal:
            lines += ["", "Beyond the seed: the whole transition as one NLP (method optimal; v_d and the mean "
                      "speeds kept in [0.15, 0.30] m/s)", "",
                      "| v1 -> v2 [m/s] | J2(u2) | J2(u3) | J2(opt) | (u2-opt)/u2 [%] | (u3-opt)/u3 [%] | ok opt "
                      "| mean speeds of the transition steps [m/s] |", "|" + "---|" * 8]
            for r in self.rows:
                p = r.plans.get(OPTIMAL)
                speeds = ", ".join(f"{v:.3f}" for v in p.intermediate_speeds) if p else "n/a"
                lines.append("| " + " | ".join([f"{r.v1:.2f} -> {r.v2:.2f}", _fmt(r.J2("u2")), _fmt(r.J2("u3")),
                                                 _fmt(r.J2(OPTIMAL)), _fmt(r.improvement_opt, 2),
                                                 _fmt(r.improvement_opt_u3, 2), "yes" if r.ok(OPTIMAL) else "no",
                                                 speeds]) + " |")
        for r in self.rows:
            for u, msg in r.errors.items():
                lines.append(f"- {r.v1:.2f} -> {r.v2:.2f} {u}: {msg}")
        return "\n".join(lines) + "\n"

    def to_dict(self, *, include_plans: bool = True) -> dict[str, Any]:
        rows = [r.to_dict() if include_plans else r.summary() for r in self.rows]
        return {"table": "seed Table I", "v_f": self.v_f, "steps": self.steps, "wall_time": self.wall_time,
                "params": self.params.to_dict(), "settings": self.settings.to_dict(), "rows": rows,
                "orderings": {k: [list(p) for p in v] for k, v in self.orderings().items()}}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Table1Result:
        return cls(rows=tuple(Table1Row.from_dict(r) for r in d["rows"]), v_f=float(d["v_f"]),
                   steps=int(d["steps"]), wall_time=float(d.get("wall_time", 0.0)),
                   params=BipedParams.from_dict(d["params"]) if "params" in d else BipedParams(),
                   settings=GaitSettings.from_dict(d["settings"]) if "settings" in d else GaitSettings())

    def to_json(self, path: str | Path, *, include_plans: bool = True) -> Path:
        """Write the table (and, by default, every plan, so that it can be re-run) as JSON."""
        path = Path(path)
        path.write_text(json.dumps(self.to_dict(include_plans=include_plans), indent=1, allow_nan=False))
        return path

    def plot(self, path: str | Path) -> Path:
        """Two panels: J2 of u1, u2, u3 per row (hatched where a plan breaks a constraint), and the two
        improvements [%], ours beside the seed's. matplotlib (Agg) is imported here, not at module import."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        path = Path(path)
        labels = [f"{r.v1:.2f}\n→{r.v2:.2f}" for r in self.rows]
        x = np.arange(len(self.rows))
        fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(12, 8), sharex=True)
        controllers = [*METHOD_OF, *([OPTIMAL] if self.has_optimal else [])]
        width = 0.8 / len(controllers)
        colours = {"u1": "tab:gray", "u2": "tab:red", "u3": "tab:blue", OPTIMAL: "tab:green"}
        names = {"u1": "u1 ramp on PZ α(v_f)", "u2": "u2 optimal (29) on PZ α(v_f)",
                 "u3": "u3 connecting surfaces (30)", OPTIMAL: "whole transition as one NLP (optimal)"}
        for i, u in enumerate(controllers):
            J = [r.J2(u) for r in self.rows]
            bars = ax1.bar(x + (i - (len(controllers) - 1) / 2) * width, J, width, color=colours[u], label=names[u])
            for bar, r in zip(bars, self.rows, strict=True):
                if not r.ok(u):
                    bar.set_hatch("//")
                    bar.set_edgecolor("black")
        ax1.set_ylabel("J2 (31) [-]")
        ax1.set_title(f"Table I on this robot (v_f = {self.v_f:.2f} m/s, N = {self.steps}); "
                      "hatched: constraints violated")
        ax1.legend(fontsize=8)
        ax1.grid(axis="y", alpha=0.3)
        w2 = 0.2
        series = [
            ("ours (u1-u2)/u1", [r.improvement_u2 for r in self.rows], "tab:red", None),
            ("seed (u1-u2)/u1", [r.seed.improvement_u2 if r.seed else math.nan for r in self.rows], "mistyrose",
             "tab:red"),
            ("ours (u2-u3)/u2", [r.improvement_u3 for r in self.rows], "tab:blue", None),
            ("seed (u2-u3)/u2", [r.seed.improvement_u3 if r.seed else math.nan for r in self.rows], "lightblue",
             "tab:blue"),
        ]
        for i, (name, vals, colour, edge) in enumerate(series):
            ax2.bar(x + (i - 1.5) * w2, vals, w2, color=colour, edgecolor=edge, label=name)
        ax2.axhline(0.0, color="black", lw=0.8)
        ax2.set_ylabel("improvement [%]")
        ax2.set_xticks(x, labels, fontsize=8)
        ax2.set_xlabel("transition v1 → v2 [m/s]")
        ax2.legend(fontsize=8, ncol=4)
        ax2.grid(axis="y", alpha=0.3)
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)
        return path


def _pairs(rows: list[tuple[float, float]]) -> str:
    return ", ".join(f"{a:.2f}->{b:.2f}" for a, b in rows)


def _check_rows(rows: Any) -> tuple[tuple[float, float], ...]:
    try:
        out = tuple((float(a), float(b)) for a, b in rows)
    except (TypeError, ValueError):
        raise InvalidInputError(f"rows must be a sequence of (v1, v2) pairs [m/s], got {rows!r}") from None
    if not out:
        raise InvalidInputError("rows must hold at least one (v1, v2) pair, got none")
    return out


def table1(*, v_f: float = V_F, steps: int = 3, rows: Sequence[tuple[float, float]] = TABLE1_ROWS,
           params: BipedParams | None = None, settings: GaitSettings | None = None,
           optimal: bool = False) -> Table1Result:
    """Compute Table I: for each (v1, v2), the plans u1 (ramp), u2 ((29)) and u3 (chained (30)) and J2 (31).

    Optimal gaits (26) and connections (30) are cached per process (:func:`gaitlib.transitions.connecting.optimal_gait`,
    :func:`gaitlib.transitions.connecting.connection`), so a second table in the same process re-solves only (29).

    Args:
        v_f: the speed of the surface carrying u1 and u2 [m/s].
        steps: N, the number of transition steps.
        rows: the transitions (v1, v2) [m/s]; default the seed's 12 rows.
        params, settings: robot and problem (defaults of docs/design.md).
        optimal: also plan each row with method "optimal" (the whole transition as one NLP; about a minute
            or more per row), the column "opt".

    Returns:
        The :class:`Table1Result`. A plan whose solve raised a :class:`~gaitlib.errors.SolverFailedError` is
        missing from its row, and the row's ``errors`` says why.

    Raises:
        InvalidInputError: a bad speed, ``steps`` or ``rows`` (checked by the planner before any solve).
    """
    pairs = _check_rows(rows)
    p = params or BipedParams()
    st = settings or GaitSettings()
    t0 = time.perf_counter()
    # validate every argument before the first (slow) solve
    for v1, v2 in pairs:
        _validate(v1, v2, steps, v_f)
    out = []
    for v1, v2 in pairs:
        plans: dict[str, TransitionPlan] = {}
        errors: dict[str, str] = {}
        controllers = {**METHOD_OF, **({OPTIMAL: "optimal"} if optimal else {})}
        for u, method in controllers.items():
            t1 = time.perf_counter()
            try:
                kw: dict[str, Any] = {} if method == "optimal" else {"v_f": v_f}
                plans[u] = plan_transition(v1, v2, steps=steps, method=method, params=p, settings=st, **kw)
            except SolverFailedError as exc:
                log.error("Table I %.2f -> %.2f %s (%s): %s", v1, v2, u, method, exc)
                errors[u] = str(exc)
                continue
            log.info("Table I %.2f -> %.2f %s (%s): J2 = %.5f, ok = %s (%.2f s)", v1, v2, u, method, plans[u].J2,
                     plans[u].ok, time.perf_counter() - t1)
        out.append(Table1Row(v1=v1, v2=v2, plans=plans, errors=errors, seed=_seed_row(v1, v2)))
    wall = time.perf_counter() - t0
    log.info("Table I: %d rows in %.1f s", len(out), wall)
    return Table1Result(rows=tuple(out), v_f=float(v_f), steps=int(steps), wall_time=wall, params=p, settings=st)


def _validate(v1: float, v2: float, steps: Any, v_f: float) -> None:
    """The planner's argument checks (speeds in its default range, N an integer in [1, MAX_STEPS]), made for
    every row before the first (slow) solve."""
    for name, v in (("v1", v1), ("v2", v2), ("v_f", v_f)):
        check_speed(name, v, DEFAULT_SPEED_RANGE)
    check_steps(steps)


def main_table1(out_dir: str | Path, *, optimal: bool = False) -> int:
    """Command-line entry: compute Table I, write table1.md, table1.json, table1.png into ``out_dir`` and
    print the markdown. Returns 0 if every plan was made, 1 otherwise (the files are written either way)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    result = table1(optimal=optimal)
    md = result.to_markdown()
    (out / "table1.md").write_text(md)
    result.to_json(out / "table1.json")
    result.plot(out / "table1.png")
    print(md)  # the command-line layer
    print(f"wrote {out / 'table1.md'}, {out / 'table1.json'}, {out / 'table1.png'} "
          f"({result.wall_time:.1f} s)")
    return 0 if result.complete else 1
