"""``python -m gaitlib report``: the results page (docs/results.md) rendered from data, never typed.

Two kinds of input, each a plain JSON-able dict, so the renderer can be tested on a small fixture:

- what an orbit library records (:func:`library_results`): Fig. 2 from its gaits and the orbits its gait at v_f
  carries on the fixed surface, Table I of the seed with the optimal transition (every plan composed from the
  library, as the service answers it), the solve records of its build, and its MuJoCo verdicts;
- what the benchmarks measured (:func:`load_results`): each ``benchmarks/*.py`` run with ``--json`` writes one
  file (:func:`results_document`: the benchmark's name, the machine, the date, the command and its results) into
  ``benchmarks/results/``.

:func:`render` turns both into Markdown with one header that says which machine and which date every number
comes from; the findings under each table are counted from the rows, not written by hand.
"""

from __future__ import annotations

import math
import re
import statistics
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from .benchmark_results import RESULTS_DIR, load_results, machine, now, plain_json, results_document, write_results

__all__ = ["RESULTS_DIR", "machine", "results_document", "write_results", "load_results", "library_results", "render",
           "write_report"]

#: The stored plans Table I compares, as (column, planner method).
TABLE_METHODS = (("u1", "ramp"), ("u2", "same_surface"), ("u3", "connecting"), ("optimal", "optimal"))
#: The kinds of entry of a library, with the field that says whether an entry was found.
KINDS = {"gaits": "found", "connections": "found", "same_surface": "ok", "optimal": "ok"}


# ----------------------------------------------------------------------------------------------- inputs
def _median(xs: Iterable[float]) -> float | None:
    v = [x for x in xs if x is not None and math.isfinite(x)]
    return statistics.median(v) if v else None


def library_results(library: Any) -> dict[str, Any]:
    """What an orbit library gives the results page, as plain data (a second or two for the shipped library).

    Args:
        library: an :class:`~gaitlib.library.OrbitLibrary`.
    """
    import numpy as np
    import zarr

    from .experiments.table1 import SEED_TABLE1
    from .hzd.orbits import evaluate_orbit
    from .planner import Planner

    lib = library
    spec = lib.spec
    # Fig. 2: each grid speed on its own optimal surface, and on the surface of v_f
    fixed = lib.gait(spec.v_f)
    fig2 = []
    for v in lib.speeds:
        own = lib.gait(v)
        orbit = evaluate_orbit(fixed.surface, v, params=lib.params, settings=lib.settings)
        fig2.append({"v": v, "J1_own": own.J1, "J1_fixed": orbit.J1, "found": own.found,
                     "fixed_feasible": orbit.feasible, "fixed_violations": dict(orbit.violations())})
    # Table I at the library's N, every plan as the planner composes it from the library
    planner = Planner(lib)
    rows = []
    for seed in SEED_TABLE1:
        v1, v2 = seed.v1, seed.v2
        if not (lib.on_grid(v1) and lib.on_grid(v2)):
            continue
        row: dict[str, Any] = {"v1": v1, "v2": v2, "seed": seed.to_dict()}
        for column, method in TABLE_METHODS:
            if method == "optimal" and not lib.has_optimal(v1, v2):
                row[column] = None
                continue
            plan = planner.plan(v1, v2, steps=spec.steps, method=method)
            verdict = lib.stored_verdict(plan)
            row[column] = {"J2": plan.J2, "ok": plan.ok, "chain": plan.chain,
                           "verdict": None if verdict is None else
                           {"passed": verdict.passed, "failures": list(verdict.failures),
                            "fidelity_within": verdict.fidelity_within,
                            "fidelity_failures": list(verdict.fidelity_failures)}}
        rows.append(row)
    # the build's solve records
    root: Any = zarr.open_group(str(lib.path), mode="r")
    build = {}
    for kind, found in KINDS.items():
        if kind not in root:
            continue
        a = {name: np.asarray(arr[...]) for name, arr in root[kind].arrays()}
        if "solve_time" not in a or a["solve_time"].size == 0:
            continue
        t = a["solve_time"].astype(float)
        build[kind] = {"entries": int(t.size), "found": int(a[found].sum()), "median_solve": _median(t.tolist()),
                       "total_solve": float(np.nansum(t)),
                       "median_iterations": _median(a["iterations"].astype(float).tolist()) if "iterations" in a
                       else None}
    starts: dict[str, list[float]] = {}
    if spec.optimal:
        for v1, v2 in spec.optimal_pairs():
            _, info = lib.optimal_steps(v1, v2)
            starts.setdefault(_start_kind(lib, spec, v1, v2, info["start"]), []).append(info["solve_time"])
    return plain_json({
        "path": lib.path.name, "created": lib.attrs.get("created"), "code_version": lib.attrs.get("code_version"),
        "speeds": list(lib.speeds), "v_f": spec.v_f, "steps": spec.steps, "max_jump": spec.max_jump,
        "optimal": spec.optimal, "envelope": list(spec.envelope) if spec.optimal else None,
        "fig2": fig2, "table1": rows, "build": build,
        "optimal_starts": {k: {"pairs": len(v), "median_solve": _median(v), "total_solve": sum(v)}
                           for k, v in starts.items()},
        "validation": lib.validation_summary(), "failure_reasons": _failure_reasons(lib),
        "fidelity_reasons": _failure_reasons(lib, fidelity=True),
    })


def _start_kind(lib: Any, spec: Any, v1: float, v2: float, start: str) -> str:
    """How the build solved an optimal pair, from the start its record names (``near ...``: continued from the
    optimum of a pair before it on its line; ``orbit_v1``/``orbit_v2``: from an end orbit)."""
    where = "neighbouring speeds, " if abs(lib.speeds.index(v1) - lib.speeds.index(v2)) == 1 else ""
    if not start.startswith("near"):
        return f"{where}from an end orbit"
    if start.endswith("(secant)"):
        return f"{where}continued, secant predictor"
    if start.endswith("(quadratic)"):
        return f"{where}continued, quadratic predictor"
    if start.endswith("(default settings)"):
        return f"{where}continued, then IPOPT's default settings"
    return f"{where}continued from the previous optimum"


def _failure_reasons(lib: Any, fidelity: bool = False) -> dict[str, dict[str, int]]:
    """Per method, how many stored verdicts failed for which reason (the reason without its numbers); with
    ``fidelity``, how many are beyond the fidelity part's tolerances, by the first figure beyond."""
    if lib.validation is None:
        return {}
    plans = [("gait", v, v) for v in lib.speeds]
    plans += [(m, a, b) for m in ("ramp", "same_surface", "connecting", "optimal") for a in lib.speeds
              for b in lib.speeds if a != b]
    out: dict[str, dict[str, int]] = {}
    for method, v1, v2 in plans:
        try:
            v = lib.verdict(v1, v2, method)
        except Exception:  # noqa: BLE001 - not validated (e.g. no stored plan of that pair): nothing to count
            continue
        if fidelity:
            if v.fidelity_within is not False or not v.fidelity_failures:
                continue
            text = re.sub(r"^step \d+ \([a-z_]+\): ", "", v.fidelity_failures[0])
        elif v.passed:
            continue
        else:
            text = v.error or (v.failures[0] if v.failures else v.reason) or "failed"
        reason = re.sub(r"\s*[-+]?\d[\d.e+-]*$", "", text.split(":")[0].split(" > ")[0])
        out.setdefault(method, {}).setdefault(reason, 0)
        out[method][reason] += 1
    return out


# ----------------------------------------------------------------------------------------------- render
def _f(x: Any, digits: int = 4) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def _pct(a: float | None, b: float | None) -> str:
    """(a - b) / a in percent: the gain of b over a."""
    return "-" if a is None or b is None else f"{100 * (a - b) / a:.2f}"


def _table(head: Sequence[str], rows: Iterable[Sequence[Any]]) -> list[str]:
    out = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    out += ["| " + " | ".join(str(c).replace("|", "\\|") for c in r) + " |" for r in rows]
    return out + [""]


def _machine_text(m: dict[str, Any] | None) -> str:
    if not m:
        return "-"
    parts = [str(m.get("cpu") or "?"), f"{m.get('cpus')} CPUs"]
    if m.get("memory_gib"):
        parts.append(f"{m['memory_gib']:g} GiB")
    if m.get("load") is not None:
        parts.append(f"load {m['load']:g}")
    return ", ".join(parts)


def _day(date: str | None) -> str:
    return (date or "-")[:10]


def _missing(what: str, command: str) -> list[str]:
    return [f"Not measured yet: `{command}` writes {what} into `benchmarks/results/`.", ""]


def render(library: dict[str, Any] | None, benchmarks: Sequence[dict[str, Any]], *,
           generated: dict[str, Any] | None = None, figures: Path | None = None) -> str:
    """The results page as Markdown.

    Args:
        library: :func:`library_results` of the library the tables are read from, or None.
        benchmarks: benchmark documents (:func:`load_results`).
        generated: ``{"date": ..., "machine": ...}`` of this run (default: now, this machine).
        figures: the directory of the page's figures (``fig2.png``, ``table1.png`` are shown if there).
    """
    generated = generated or {"date": now(), "machine": machine()}
    by_name = {d["benchmark"]: d for d in benchmarks}
    lines = ["# Results", "",
             "<!-- generated by `python -m gaitlib report` from data: do not edit by hand, run it again -->", "",
             "Every number on this page is read from an orbit library or from the JSON a benchmark wrote; the "
             "findings under each table are counted from its rows. Run `python -m gaitlib report` to render it "
             "again (see [Developer notes](developer-notes.md#benchmarks-and-this-page)).", "",
             "## Where and when", "",
             f"Rendered on {_day(generated.get('date'))} on {_machine_text(generated.get('machine'))}.", ""]
    src = []
    if library is not None:
        src.append([f"orbit library `{library['path']}`", "Fig. 2, Table I, the build's solve records, MuJoCo "
                    "verdicts", f"built with gaitlib {library.get('code_version')}", _day(library.get("created"))])
    for d in benchmarks:
        src.append([f"`{d.get('file', d['benchmark'])}`", f"`{d.get('command', d['benchmark'])}`",
                    _machine_text(d.get("machine")), _day(d.get("date"))])
    lines += _table(["source", "what", "machine", "date"], src) if src else ["No sources found.", ""]
    if library is not None:
        lines += _fig2(library, figures) + _table1(library, figures)
    lines += _solve_times(library, by_name) + _builds(library, by_name) + _scaling(by_name) + _verdicts(library)
    lines += _robots(by_name)
    lines += _control(by_name) + _replan(by_name)
    return "\n".join(lines).rstrip() + "\n"


def _replan(by_name: dict[str, dict[str, Any]]) -> list[str]:
    """Re-planning from the measured state: its latency, and a plan pushed in MuJoCo with and without it."""
    out = ["## Re-planning after a push", ""]
    rp = by_name.get("replan")
    if not rp:
        return out + _missing("replan.json", "python benchmarks/bench_replan.py --json")
    r = rp["results"]
    t, lat, plan = r["targets"], r["latency"], r["plan"]
    out += [f"`benchmarks/bench_replan.py` ([Re-planning after a push](control.md#re-planning-after-a-push)): "
            f"medians of {lat['ramp']['replans']} re-plans of {plan['v1']:g} -> {plan['v2']:g} m/s in "
            f"{plan['steps']} steps [ms]", ""]
    out += _table(["method", "median", "max", "first solve of each step count [s]"],
                  [[m, _f(lat[m]["median_s"] * 1e3, 1), _f(lat[m]["max_s"] * 1e3, 1),
                    ", ".join(f"{k}: {_f(v, 2)}" for k, v in lat[m]["first_by_step_s"].items())]
                   for m in ("ramp", "same_surface")])
    out += [f"Targets: from the library (ramp, on its tables) <= {t['library_ms']:g} ms; on demand (same_surface, "
            f"(29) again) <= {t['on_demand_s']:g} s.", "",
            "The same_surface plan walked in MuJoCo, pushed at the impact that begins a step (every velocity "
            "scaled), without re-planning and re-planned from the post-impact (q, dq) measured at the next impact or "
            "at the pushed one (`free`: (29) optimising v_d at the impact too, not the default):", ""]
    out += _table(["push at step", "scale", "re-planned", "z2+ pushed / planned", "final z2+ error", "J2 measured",
                   "physical checks", "whole verdict"],
                  [[row["push_step"], _f(row["scale"], 2), row["mode"],
                    _f(row["z2_plus_pushed"][0] / row["z2_plus_pushed"][1], 4),
                    f"{row['final_speed_error']:.2%}", _f(row["J2"], 4),
                    "pass" if row["physical_passed"] else "; ".join(row["physical_failures"]),
                    "pass" if row["verdict_passed"] else "fail"] for row in r["push"]])
    return out


def _control(by_name: dict[str, dict[str, Any]]) -> list[str]:
    """From plan to robot: one evaluation of the runtime controller in Python and of its C export."""
    out = ["## From plan to robot: the runtime controller", ""]
    ctl = by_name.get("control")
    if not ctl:
        return out + _missing("control.json", "python benchmarks/bench_control.py --json")
    r = ctl["results"]
    t = r["targets"]
    out += ["`benchmarks/bench_control.py` ([From plan to robot](control.md)): medians of one evaluation [us]", ""]
    out += _table(["robot", "nq", "Python `torques`", "C `phzd_evaluate`", "C through ctypes", "build [s]"],
                  [[row["robot"], row["nq"], _f(row["python_median_us"], 1), _f(row["c_median_us"], 2),
                    _f(row["ctypes_median_us"], 1), _f(row["build_s"], 1)] for row in r["robots"]])
    return out + [f"Targets: Python <= {t['python_us']:g} us, C <= {t['c_us']:g} us.", ""]


def _robots(by_name: dict[str, dict[str, Any]]) -> list[str]:
    """The dm_control walker: the import check, its cold (26) solves, the default robot's A/B, its Table I."""
    out = ["## Another robot: the dm_control walker", ""]
    rob = by_name.get("robots")
    if rob:
        r = rob["results"]
        out += ["`benchmarks/bench_robots.py` ([Bring your own robot](robots.md)):", ""]
        rows = [["`gaitlib robot check` on walker.xml, 100 states [s]", _f(r["check"]["median_s"], 3),
                 f"<= {r['check']['target_s']:g}"],
                ["largest relative error of the check", f"{r['check']['max_error']:.1e}", "<= 1e-8"],
                [f"walker (26) cold solve, median of {r['walker']['solves']} [s] ({r['walker']['found']} found)",
                 _f(r["walker"]["cold_median_s"], 2), f"<= {r['walker']['target_s']:g}"],
                ["default robot (26) cold solve, median [s]", _f(r["default"]["this_median_s"], 2), "-"]]
        if r["default"].get("ratio") is not None:
            rows.append(["  against the checkout before general robots [s]",
                         _f(r["default"]["baseline_median_s"], 2), "-"])
            rows.append(["  ratio", _f(r["default"]["ratio"], 3), "<= 1.2"])
        out += _table(["quantity", "value", "target"], rows)
    else:
        out += _missing("robots.json", "python benchmarks/bench_robots.py --baseline CHECKOUT --json")
    walker = by_name.get("walker_table1")
    if walker:
        r = walker["results"]
        out += [f"Table I on the walker (N = {r['steps']}, library `{r['library']}`, u1 and u2 on "
                f"PZ_alpha({r['v_f']:g}), optimal in [{r['speed_range'][0]:g}, {r['speed_range'][1]:g}] m/s); "
                "J2 (31), x: not walkable:", ""]

        def cell(c: dict[str, Any]) -> str:
            return "-" if c.get("J2") is None else f"{c['J2']:.3f}{'' if c['ok'] else ' x'}"

        methods = ("ramp", "same_surface", "connecting", "optimal")
        out += _table(["v1 -> v2 [m/s]", "u1", "u2", "u3", "optimal", "optimal solve [s]"],
                      [[f"{row['v1']:.2f} -> {row['v2']:.2f}", *(cell(row[m]) for m in methods),
                        _f(row["optimal"]["time"], 1)] for row in r["rows"]])
        walkable = {m: sum(1 for row in r["rows"] if row[m].get("ok")) for m in methods}
        out += [f"Walkable: u1 {walkable['ramp']}, u2 {walkable['same_surface']}, u3 {walkable['connecting']}, "
                f"optimal {walkable['optimal']} of {len(r['rows'])} rows.", ""]
    else:
        out += _missing("walker_table1.json", "python benchmarks/bench_walker.py --library WALKER_LIBRARY --json")
    return out


def _fig2(lib: dict[str, Any], figures: Path | None) -> list[str]:
    rows = lib["fig2"]
    vf = lib["v_f"]
    out = ["## Fig. 2 on this robot", "",
           f"J1 (25) of the optimal orbit O(v, alpha(v)) at each grid speed, and of the orbit O(v, alpha({vf:.2f})) on "
           f"the fixed surface of v_f = {vf:.2f} m/s (section V of the seed). Reproduce it from scratch with "
           "`python -m gaitlib fig2 --out out` (it solves (26) at every speed: minutes).", ""]
    if figures is not None and (figures / "fig2.png").exists():
        out += ["![Fig. 2](figures/fig2.png)", ""]
    out += _table(["v [m/s]", "J1 own surface", f"J1 on PZ_alpha({vf:.2f})", "excess [%]", "fixed-surface orbit"],
                  [[f"{r['v']:.2f}", _f(r["J1_own"], 5), _f(r["J1_fixed"], 5),
                    "-" if r["J1_fixed"] is None else f"{100 * (r['J1_fixed'] / r['J1_own'] - 1) + 0.0:.2f}"
                    .replace("-0.00", "0.00"),
                    "feasible" if r["fixed_feasible"] else "violates " + ", ".join(r["fixed_violations"])]
                   for r in rows])
    ex = [(r["J1_fixed"] / r["J1_own"] - 1, r["v"]) for r in rows if r["J1_fixed"] is not None]
    worst = max(ex) if ex else (math.nan, math.nan)
    out += [f"- {sum(r['found'] for r in rows)} of {len(rows)} optimal gaits are found; "
            f"{sum(r['fixed_feasible'] for r in rows)} of {len(rows)} orbits of the fixed surface satisfy every "
            "constraint.",
            f"- The fixed surface costs more at every speed but v_f, the most at {worst[1]:.2f} m/s "
            f"({100 * worst[0]:.1f}% above the optimum there)." if ex else "", ""]
    return out


def _verdict_text(cell: dict[str, Any] | None) -> str:
    if cell is None or cell.get("verdict") is None:
        return "-"
    v = cell["verdict"]
    if not v["passed"]:
        return v["failures"][0] if v["failures"] else "failed"
    beyond = v.get("fidelity_failures") or []
    return "passed" if not beyond else f"passed; fidelity: {beyond[0].split(' (')[0]}"


def _table1(lib: dict[str, Any], figures: Path | None) -> list[str]:
    rows = lib["table1"]
    n = lib["steps"]
    out = ["## Table I on this robot, with the optimal transition", "",
           f"J2 (31) of each transition at N = {n}, every plan as the library answers it (v_f = {lib['v_f']:.2f} m/s; "
           "u3 is the least-J2 chain of stored connections; `python -m gaitlib table1 --out out` solves the seed's "
           "equally spaced u3 chains from scratch instead). The gains are the seed's columns "
           "(u1 - u2) / u1 and (u2 - u3) / u2, then the optimal transition's over the better of u2 and u3; "
           "the seed's own gains (its robot) are beside them.", ""]
    if not rows:
        return out + ["The library's grid holds none of the seed's rows.", ""]
    body = []
    for r in rows:
        j = {c: (r[c] or {}).get("J2") for c, _ in TABLE_METHODS}
        best23 = min((x for x in (j["u2"], j["u3"]) if x is not None), default=None)
        s = r["seed"]
        body.append([f"{r['v1']:.2f} -> {r['v2']:.2f}", _f(j["u1"]), _f(j["u2"]), _f(j["u3"]), _f(j["optimal"]),
                     _pct(j["u1"], j["u2"]), _pct(j["u2"], j["u3"]), _pct(best23, j["optimal"]),
                     f"{s['improvement_u2']:.2f}", f"{s['improvement_u3']:.2f}",
                     "/".join("yes" if (r[c] or {}).get("ok") else ("-" if r[c] is None else "no")
                              for c, _ in TABLE_METHODS)])
    out += _table(["v1 -> v2 [m/s]", "J2(u1)", "J2(u2)", "J2(u3)", "J2(optimal)", "(u1-u2)/u1 [%]",
                   "(u2-u3)/u2 [%]", "(best-opt)/best [%]", "seed (u1-u2)/u1 [%]", "seed (u2-u3)/u2 [%]",
                   "walkable u1/u2/u3/opt"], body)

    def below(a: str, *others: str) -> int:  # rows where J2 of a is below J2 of every one of others
        n = 0
        for r in rows:
            j: dict[str, float] = {c: r[c]["J2"] for c, _ in TABLE_METHODS if r[c] is not None}
            n += a in j and all(x in j and j[a] < j[x] for x in others)
        return n

    k = len(rows)
    out += [f"- J2(u2) < J2(u1) in {below('u2', 'u1')} of {k} rows (the seed: 12 of 12).",
            f"- J2(u3) < J2(u2) in {below('u3', 'u2')} of {k} rows (the seed: 12 of 12).",
            ]
    if any(r["optimal"] for r in rows):
        out.append(f"- The optimal transition is below both u2 and u3 in {below('optimal', 'u2', 'u3')} of {k} "
                   f"rows (it keeps v_d and each step's mean speed in the envelope "
                   f"{lib['envelope'][0]:.2f}-{lib['envelope'][1]:.2f} m/s, which u3's links may leave).")
    out.append("")
    if any((r[c] or {}).get("verdict") for r in rows for c, _ in TABLE_METHODS):
        out += [f"The same plans replayed in MuJoCo (stored verdicts: the plan's N + 2 steps and "
                f"{(lib.get('validation') or {}).get('extra_steps', '?')} more of its final orbit):", ""]
        out += _table(["v1 -> v2 [m/s]", "u1", "u2", "u3", "optimal"],
                      [[f"{r['v1']:.2f} -> {r['v2']:.2f}", *(_verdict_text(r[c]) for c, _ in TABLE_METHODS)]
                       for r in rows])
    if figures is not None and (figures / "table1.png").exists():
        out += ["![Table I](figures/table1.png)", "",
                "(The figure is drawn by `python -m gaitlib table1`, with the seed's equally spaced u3 chains.)", ""]
    return out


def _solve_times(lib: dict[str, Any] | None, by_name: dict[str, dict[str, Any]]) -> list[str]:
    out = ["## Solve times", ""]
    gait = by_name.get("gait")
    if gait:
        r = gait["results"]
        out += [f"Gait optimisation (26) over {len(r['speeds'])} speeds {r['speeds'][0]:.2f}-{r['speeds'][-1]:.2f} m/s "
                f"(`benchmarks/bench_gait.py`, targets in brackets):", ""]
        t = r.get("targets", {})
        out += _table(["variant", f"build, fresh process [s] (<= {t.get('build', '-')})",
                       f"cold solve, median [s] (<= {t.get('cold', '-')})", "cold iterations, median",
                       f"warm solve, median [s] (<= {t.get('warm', '-')})", "warm iterations, median",
                       "sweep [s]", "sweep found"],
                      [[v["variant"], _f(v["build"], 2), _f(v["cold_median"], 2), _f(v["cold_iterations"], 0),
                        _f(v["warm_median"], 2), _f(v["warm_iterations"], 0), _f(v["sweep_time"], 1),
                        f"{v['sweep_found']}/{len(r['speeds'])}"] for v in r["variants"]])
        if r.get("evaluate_orbit_ms") is not None:
            out += [f"One orbit evaluated (`evaluate_orbit`, median of {r.get('evaluate_orbit_calls', '?')} calls): "
                    f"{r['evaluate_orbit_ms']:.3f} ms.", ""]
    else:
        out += _missing("gait.json", "python benchmarks/bench_gait.py --json")
    cont = by_name.get("optimal_continuation")
    if cont:
        r = cont["results"]
        out += [f"The optimal transition, each Table I row solved again as the library build solves it "
                f"(`benchmarks/bench_optimal.py --continuation`; both N = {r.get('steps', '?')} solvers built once in "
                f"{_f(r.get('build'), 1)} s):", ""]
        out += _table(["v1 -> v2 [m/s]", "kept start", "iterations", "wall [s]", "J2", "stored J2", "walkable"],
                      [[f"{x['v1']:.2f} -> {x['v2']:.2f}", x["start"], x["iterations"], _f(x["wall"], 2),
                        _f(x["J2"]), _f(x["stored_J2"]), "yes" if x["ok"] else "no"] for x in r["rows"]])
        out += [f"Median {_f(r.get('median_wall'), 2)} s and {_f(r.get('median_iterations'), 0)} iterations per row "
                f"(target <= {r.get('target', '-')} s).", ""]
    else:
        out += _missing("optimal_continuation.json", "python benchmarks/bench_optimal.py --continuation --json")
    comp = by_name.get("compose")
    if comp:
        r = comp["results"]
        out += ["Plans composed from the library (`benchmarks/bench_compose.py`: every grid pair, a fresh planner "
                "each, no plan cache):", ""]
        out += _table(["method", "N", "plans", "p50 [ms]", "p95 [ms]", "max [ms]"],
                      [[x["method"], x["N"], x["plans"], _f(x["p50_ms"], 2), _f(x["p95_ms"], 2), _f(x["max_ms"], 2)]
                       for x in r["in_process"]])
        extra = []
        if r.get("first_plan_ms") is not None:
            extra.append(f"the first plan of a fresh process {r['first_plan_ms']:.2f} ms")
        for what, s in (r.get("service") or {}).items():
            extra.append(f"through the service, {what}: p50 {s['p50_ms']:.2f} ms, p95 {s['p95_ms']:.2f} ms")
        if extra:
            out += ["; ".join(extra).capitalize() + ".", ""]
    else:
        out += _missing("compose.json", "python benchmarks/bench_compose.py --json")
    return out


def _builds(lib: dict[str, Any] | None, by_name: dict[str, dict[str, Any]]) -> list[str]:
    out = ["## Library builds", ""]
    pre = by_name.get("precompute")
    if pre:
        r = pre["results"]
        out += ["`python -m precompute` from scratch (`benchmarks/bench_precompute.py`):", ""]
        out += _table(["run", "wall [s]", "target [s]", "load at start"],
                      [[x["run"], _f(x["wall"], 1), x.get("target") or "-", _f(x.get("load"), 2)] for x in r["runs"]])
        if r.get("capacity") is not None:
            out += [f"Two CPU-bound processes ran {r['capacity']:.2f}x as fast as one after the other on that machine "
                    "(2.00 on an idle 2-core machine).", ""]
    else:
        out += _missing("precompute.json", "python benchmarks/bench_precompute.py --optimal --json")
    if lib is not None and lib.get("build"):
        out += [f"The solve records of the library `{lib['path']}` (each entry's wall time in its worker, as built):",
                ""]
        out += _table(["kind", "entries", "found", "median solve [s]", "median iterations", "total solve [s]"],
                      [[k, b["entries"], b["found"], _f(b["median_solve"], 2), _f(b["median_iterations"], 0),
                        _f(b["total_solve"], 0)] for k, b in lib["build"].items()])
        if lib.get("optimal_starts"):
            out += ["How its optimal transitions were solved:", ""]
            out += _table(["start", "pairs", "median solve [s]", "total solve [s]"],
                          [[k, s["pairs"], _f(s["median_solve"], 2), _f(s["total_solve"], 0)]
                           for k, s in sorted(lib["optimal_starts"].items(), key=lambda kv: -kv[1]["pairs"])])
    return out


def _scaling(by_name: dict[str, dict[str, Any]]) -> list[str]:
    """The 4x finer grid's build, what its task graph allows on more workers, and the service on that library."""
    out = ["## A finer grid and more workers", ""]
    fine = by_name.get("fine_grid")
    if not fine:
        return out + _missing("fine_grid.json", "python benchmarks/bench_fine_grid.py --build OUT --json")
    r = fine["results"]
    c = r["counts"]
    out += [f"`python -m precompute --speeds 0.15:0.30:0.005 --optimal` ({r['speeds']} speeds, {r['entries']} "
            f"entries) on {r['executor']} (`benchmarks/bench_fine_grid.py`): {r['wall_time'] / 60:.1f} min "
            f"(target {r['target_wall_time'] / 60:.0f} min), {r['entries_per_minute_per_worker']:.1f} entries per "
            f"minute per worker" + ("" if r.get("load_at_start") is None else
                                    f", load {r['load_at_start']:.1f} at the start") + ".", ""]
    out += _table(["kind", "entries", "found", "median solve [s]"],
                  [[k, x["total"], x["found"], _f(x["median_solve_s"], 3)] for k, x in c.items()])
    out += [f"Its task graph holds {r['work']:.0f} s of solves; the critical path (the longest chain of entries "
            f"waiting on each other) is {r['critical_path_s']:.0f} s over {r['critical_path_tasks']} tasks. A "
            "list-scheduling simulation of the graph with the build's own task times predicts (no start-up or "
            f"transfer cost; on {r['workers']} workers it gives {r['predicted_vs_measured']:.2f} of the measured "
            "wall time):", ""]
    out += _table(["workers", "predicted wall [s]", "speed-up", "utilisation"],
                  [[x["workers"], _f(x["wall_time"], 0), _f(x["speedup"], 2), _f(x["utilisation"], 2)]
                   for x in r["predicted"]])
    s = r["shipped_pairs"]
    out += [f"On the {s['pairs']} optimal pairs the shipped 0.01 m/s library also holds, {s['both_walkable']} are "
            f"walkable in both ({s['walkable_in_one_only']} in one only), J2 within "
            f"[{s['J2_rel_min']:+.1e}, {s['J2_rel_max']:+.1e}] of the shipped values.", ""]
    mem = by_name.get("service_plans_memory")
    if mem:
        m = mem["results"]
        opened = m.get("open", {})
        lazy = opened.get("lazy", {})
        eager = opened.get("eager", {})
        if lazy and eager:
            out += [f"The service on `{m['library']}` ({m['plans']} distinct plans, "
                    "`benchmarks/bench_service_plans_memory.py`): it opens the library lazily, in "
                    f"{lazy['open_s'] * 1e3:.0f} ms and +{lazy['rss_growth_mb']:.1f} MB (eagerly "
                    f"{eager['open_s'] * 1e3:.0f} ms and +{eager['rss_growth_mb']:.1f} MB); ready after "
                    f"{m['ready_s']:.1f} s; {m['at_ready']['total_mb']:.0f} MB resident at ready, "
                    f"{m['after_composed']['total_mb']:.0f} MB after the plans; composed p50 "
                    f"{m['composed_ms']['p50']:.1f} ms, cache hits p50 {m['hit_ms']['p50']:.1f} ms.", ""]
    return out


def _verdicts(lib: dict[str, Any] | None) -> list[str]:
    out = ["## MuJoCo verdicts", ""]
    v = (lib or {}).get("validation")
    if not v:
        return out + ["The library holds no verdicts (`python -m precompute --validate` adds them).", ""]
    out += [f"Every plan the library answers at its N replayed in MuJoCo (`python -m precompute --validate`: the "
            f"plan's steps and {v.get('extra_steps')} more of its final orbit): {v['passed']} of {v['validated']} "
            f"pass, {v.get('errors', 0)} raised.", ""]
    by_method = v.get("by_method", {})
    two_parts = all("fidelity_within" in c for c in by_method.values()) and bool(by_method)
    if two_parts:
        out[-2] += (f" `passed` is the verdict's physical part (fell, foot rotation, slip, the final orbit, torque "
                    f"limits); {v.get('fidelity_within')} of {v['validated']} are also within the fidelity part's "
                    f"tolerances (each step's effort, duration and post-impact speed against the prediction)"
                    + (" (verdicts of the old format: both parts derived from the figures stored; "
                       f"{v.get('stored_passed')} passed the mixed verdict)." if v.get("format") == "old" else "."))
        out += _table(["plans", "validated", "passed", "fidelity within"],
                      [[m, c["validated"], c["passed"], c["fidelity_within"]] for m, c in by_method.items()])
    else:
        out += _table(["plans", "validated", "passed"],
                      [[m, c["validated"], c["passed"]] for m, c in by_method.items()])
    reasons = (lib or {}).get("failure_reasons") or {}
    if reasons:
        out += ["Why the others failed (all of them, by the first criterion each missed):", ""]
        out += _table(["plans", "criterion", "plans failed"],
                      [[m, r, n] for m, rs in reasons.items() for r, n in sorted(rs.items(), key=lambda kv: -kv[1])])
    fidelity = (lib or {}).get("fidelity_reasons") or {}
    if fidelity:
        out += ["Beyond the fidelity tolerances (reported, not failed), by the first figure beyond:", ""]
        out += _table(["plans", "figure", "plans"],
                      [[m, r, n] for m, rs in fidelity.items() for r, n in sorted(rs.items(), key=lambda kv: -kv[1])])
    return out


# ----------------------------------------------------------------------------------------------- command
def write_report(out: str | Path, *, library: Any = None, results: str | Path = RESULTS_DIR) -> Path:
    """Render the results page to ``out`` from ``library`` (default the shipped one; False: none) and the
    benchmark JSON in ``results``."""
    from .library.reader import open_default_library

    out = Path(out)
    lib = open_default_library() if library is None else library
    data = library_results(lib) if lib is not False else None
    text = render(data, load_results(results), figures=out.parent / "figures")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    return out
