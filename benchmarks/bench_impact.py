"""MuJoCo's touch-downs against the rigid impact (4), joint by joint (issue 25, item 4).

For each touch-down of a replay (the shipped library's Table I optimal plans, N = 3, and gaits for reference) the
replay is run with a probe on every MuJoCo step (each step's state and contact forces; the replay itself is
unchanged) and this is measured:

- the state at the swing foot's first contact (q-, dq-: pinned coordinates, the stance pitch folded into the ankle
  as the controller reads them), and the model's impact map (4)-(5) of it: dq+, the impulse and its centre of
  pressure M / Py under the landing sole;
- the swing foot then: sole velocity (vx, vy), pitch and pitch rate, which corner MuJoCo touches first;
- MuJoCo's impulse under the landing sole over the impact (the first ``IMPULSE_WINDOW`` after first contact): its
  centre of pressure and the share on the heel's corners; the trailing foot's impulse in the same time;
- MuJoCo's joint velocities (pinned, relabelled) at 2, 5, 10 and 20 ms after first contact against the model's
  dq+ carried along the predicted step (dq+ + dq_pred(t) - dq_pred(0), the drift of the rigid model's own
  closed loop removed), and the outputs' (14) velocity error H0 (dq_mj - dq_ref) there; the torques' peak in the
  first 10 ms;
- the step's effort error in the verdict.

Options: ``--rows`` (``all``: the 12 TABLE1_ROWS, or ``0.15:0.20,...``), ``--gaits 0.15,0.30``, ``--sweep`` (the
contact's convergence: the first row's touch-downs at time constants 2, 1, 0.5 and 0.25 ms with the time step
an eighth of it, and with MuJoCo's impedance solimp raised to (0.99, 0.999)), ``--control-period``.

Writes benchmarks/results/impact.json.

Run: ``.venv/bin/python benchmarks/bench_impact.py [--rows all] [--gaits 0.20] [--sweep]``.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from gaitlib import open_default_library, symbolic_model
from gaitlib.dynamics.impact import impact_function
from gaitlib.dynamics.model import POINT_NAMES
from gaitlib.experiments.table1 import TABLE1_ROWS
from gaitlib.hzd.outputs import actual_outputs_matrix
from gaitlib.mujoco import MjcfOptions, ReplayOptions
from gaitlib.planner import Planner

sys.path.insert(0, str(Path(__file__).parent))
from bench_landing import _model_step  # noqa: E402

replay_module: Any = importlib.import_module("gaitlib.mujoco.replay")  # the module, not the function
OUT = Path(__file__).parent / "results" / "impact.json"
PROBES = (0.002, 0.005, 0.010, 0.020)  # [s] after first contact
IMPULSE_WINDOW = 0.005  # [s] MuJoCo's impulse is summed over this long after first contact
EFFORT_TOL = 0.05  # VerdictTolerances().effort


@dataclass
class _Probe:
    """Stands for the ``mujoco`` module inside :mod:`gaitlib.mujoco.replay`: each ``mj_step(m, d, n)`` is n single
    steps, and before each the state and, after it, the contact forces computed from that state are kept."""

    rows: list[dict[str, Any]] = field(default_factory=list)
    reroots: list[float] = field(default_factory=list)

    def __getattr__(self, name: str) -> Any:
        return getattr(mujoco, name)

    def mj_step(self, m: mujoco.MjModel, d: mujoco.MjData, nstep: int = 1) -> None:
        f6 = np.zeros(6)
        for _ in range(nstep):
            t0, qpos, qvel, ctrl = float(d.time), d.qpos.copy(), d.qvel.copy(), d.ctrl.copy()
            mujoco.mj_step(m, d)
            contacts = []
            for i in range(d.ncon):
                c = d.contact[i]
                geom = c.geom2 if c.geom1 == 0 else c.geom1
                mujoco.mj_contactForce(m, d, i, f6)
                fw = c.frame.reshape(3, 3).T @ f6[:3]  # world force on the foot
                contacts.append((int(geom), float(c.pos[0]), float(c.pos[2]), float(fw[0]), float(fw[2])))
            self.rows.append({"t": t0, "qpos": qpos, "qvel": qvel, "ctrl": ctrl, "contacts": contacts})


def _pinned(qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    q, dq = qpos[3:].copy(), qvel[3:].copy()
    q[0] += qpos[2]
    dq[0] += qvel[2]
    return q, dq


def _run(plan: Any, steps: int, opts: ReplayOptions) -> tuple[Any, _Probe]:
    probe = _Probe()
    reroot = replay_module.reroot

    def noted(m: mujoco.MjModel, d: mujoco.MjData) -> None:
        probe.reroots.append(float(d.time))
        reroot(m, d)

    saved = replay_module.mujoco, replay_module.reroot
    replay_module.mujoco, replay_module.reroot = probe, noted
    try:
        r = replay_module.replay(plan, steps, options=opts)
    finally:
        replay_module.mujoco, replay_module.reroot = saved
    return r, probe


def touchdowns(plan: Any, steps: int, opts: ReplayOptions, model: Any, params: Any,
               orbit_step: Any = None) -> dict[str, Any]:
    """Every touch-down of ``plan`` replayed for ``steps`` steps under ``opts``: see the module docstring.
    ``orbit_step``: the predicted step of the orbit walked after the plan's steps (a gait's own step)."""
    r, probe = _run(plan, steps, opts)
    imp = impact_function(model)
    H0 = actual_outputs_matrix(params.nq)
    mj = replay_module.build_model(params, opts.mjcf)
    g_stance, g_swing = mj.geom("stance_foot").id, mj.geom("swing_foot").id
    half = 0.5 * params.foot_length
    ts = np.array([row["t"] for row in probe.rows])
    steps_of = list(getattr(plan, "steps", []))
    out = []
    for j, t_r in enumerate(probe.reroots):
        k_new = j + 1  # the step this touch-down starts
        # first substep (from at most one control period before the reroot) with a swing-foot contact
        i0 = int(np.searchsorted(ts, t_r - opts.control_period * opts.mjcf.timestep - 1e-9))
        i_r = int(np.searchsorted(ts, t_r - 1e-9))
        first = next((i for i in range(i0, i_r) if any(c[0] == g_swing for c in probe.rows[i]["contacts"])), None)
        if first is None:
            continue
        row0 = probe.rows[first]
        q_m, dq_m = _pinned(row0["qpos"], row0["qvel"])
        q_p, dq_p, _v_p, P, _trail = (np.asarray(a, dtype=float).ravel() for a in imp(q_m, dq_m))
        pts = np.array(model.points(q_m)).reshape(2, -1)
        vel = np.array(model.point_velocities(q_m, dq_m)).reshape(2, -1)
        sole, toe, heel = (POINT_NAMES.index(n) for n in ("swing_sole", "swing_toe", "swing_heel"))
        pitch = float(row0["qpos"][2] + row0["qpos"][3:].sum())
        pitch_rate = float(row0["qvel"][2] + row0["qvel"][3:].sum())
        # which corner first: the first contacts' x against the landing sole's mid-point
        x_sole = float(pts[0, sole]) + float(row0["qpos"][0])
        first_x = [c[1] - x_sole for c in row0["contacts"] if c[0] == g_swing]
        corner = "both" if min(first_x) < 0 < max(first_x) else ("heel" if max(first_x) < 0 else "toe")
        # MuJoCo's impulse under the landing foot (geom swing_foot before the reroot, stance_foot after) and the
        # trailing foot's over IMPULSE_WINDOW; the landing sole mid-point from the probe's own state
        Px = Py = Mz = Py_heel = Py_trail = 0.0
        dt = opts.mjcf.timestep
        i = first
        while i < len(probe.rows) and probe.rows[i]["t"] < row0["t"] + IMPULSE_WINDOW - 1e-12:
            row = probe.rows[i]
            before = row["t"] < t_r - 1e-12
            g_land, g_trail = (g_swing, g_stance) if before else (g_stance, g_swing)
            qi, _ = _pinned(row["qpos"], row["qvel"])
            if before:
                xs = float(np.array(model.points(qi)).reshape(2, -1)[0, sole]) + float(row["qpos"][0])
            else:
                xs = float(row["qpos"][0])
            for g, px, _pz, fx, fz in row["contacts"]:
                if g == g_land:
                    Px += fx * dt
                    Py += fz * dt
                    Mz += (px - xs) * fz * dt
                    if px < xs:
                        Py_heel += fz * dt
                elif g == g_trail:
                    Py_trail += fz * dt
            i += 1
        # MuJoCo's post-impact joint velocities (after the reroot: the new stance leg's coordinates)
        step = steps_of[k_new] if k_new < len(steps_of) else (orbit_step or (steps_of[-1] if steps_of else None))
        ref_t, ref_dq, e_m = None, None, None
        if step is not None:
            t_m, e_m, _z2, dq_pred = _model_step(model, step)
            ref_t, ref_dq = t_m, dq_pred - dq_pred[:, :1]
        probes = []
        for p in PROBES:
            ip = int(np.searchsorted(ts, row0["t"] + p - 1e-12))
            if ip >= len(probe.rows) or probe.rows[ip]["t"] < t_r or \
                    (j + 1 < len(probe.reroots) and probe.rows[ip]["t"] >= probe.reroots[j + 1]):
                break
            _, dq_mj = _pinned(probe.rows[ip]["qpos"], probe.rows[ip]["qvel"])
            drift = np.zeros(params.nq)
            if ref_t is not None and ref_dq is not None:
                drift = np.array([np.interp(p, ref_t, ref_dq[n]) for n in range(params.nq)])
            err = dq_mj - (dq_p + drift)
            probes.append({"t_ms": p * 1e3, "dq_error": err.tolist(),
                           "output_velocity_error": float(np.max(np.abs(H0 @ err)))})
        if len(probes) == len(PROBES):  # back-extrapolated to the first contact from 10 and 20 ms, per joint
            e10, e20 = (np.array(probes[i]["dq_error"]) for i in (2, 3))
            back = (e10 - (e20 - e10) * 0.010 / 0.010).tolist()
        else:
            back = None
        win = (r.t >= t_r - 1e-9) & (r.t < t_r + 0.010)
        u_peak = float(np.max(np.abs(r.u[win]))) if win.any() else float("nan")
        # |u| (2-norm) of the first control sample of the step, against the model's |u| at its start
        u_first = float(np.linalg.norm(r.u[np.argmax(win)])) if win.any() else float("nan")
        u_model0 = float(np.sqrt(e_m[0])) if e_m is not None else None
        excess_10ms = None
        if win.any() and e_m is not None and ref_t is not None and step is not None:
            h = opts.mjcf.timestep * opts.control_period
            m10 = ref_t < 0.010
            excess_10ms = (float(np.sum(r.u[win] ** 2)) * h - float(np.trapezoid(e_m[m10], ref_t[m10]))) / step.effort
        vs = r.verdict.steps
        out.append({
            "touchdown": j, "starts_step": k_new,
            "role": steps_of[k_new].role if k_new < len(steps_of) else "final_orbit",
            "effort_error": vs[k_new].effort / vs[k_new].effort_predicted - 1.0 if k_new < len(vs) else None,
            "swing_sole_velocity": vel[:, sole].tolist(), "toe_vy": float(vel[1, toe]), "heel_vy": float(vel[1, heel]),
            "pitch": pitch, "pitch_rate": pitch_rate, "first_corner": corner,
            "first_sample_after_contact_ms": (t_r - row0["t"]) * 1e3,
            "dq_minus": dq_m.tolist(), "dq_plus_model": dq_p.tolist(),
            "impulse_model": P.tolist(), "cop_model": float(P[2] / P[1]) / half,
            "impulse_mujoco": [Px, Py, Mz], "cop_mujoco": (Mz / Py) / half if Py > 0 else None,
            "heel_share_mujoco": Py_heel / Py if Py > 0 else None, "trailing_impulse_y": Py_trail,
            "probes": probes, "dq_error_back": back, "u_peak_10ms": u_peak,
            "u_first_sample": u_first, "u_model_at_start": u_model0, "effort_excess_10ms": excess_10ms,
        })
    return {"summary": r.verdict.summary(), "touchdowns": out,
            "step0_effort_error": r.verdict.steps[0].effort / r.verdict.steps[0].effort_predicted - 1.0}


def _print(label: str, res: dict[str, Any]) -> None:
    print(f"\n{label}: {res['summary']}")
    print(f"{'td':>3} {'role':<13}{'effort':>8} {'vy sole':>8} {'vx sole':>8} {'vy toe':>7} {'vy heel':>7} {'pitch':>9}"
          f" {'dpitch':>7} {'1st':>5} {'cop(4)':>7} {'cop mj':>7} {'Py(4)':>6} {'Py mj':>6} {'trail':>6} {'|u|0':>5}"
          f" {'model':>5} {'10ms':>6}  dq error at 5 ms q1..q5 [rad/s]; max |H0 e| at "
          + ", ".join(f"{p * 1e3:g}" for p in PROBES) + " ms")
    for d in res["touchdowns"]:
        eff = f"{100 * d['effort_error']:+.2f}%" if d["effort_error"] is not None else "-"
        e5 = " ".join(f"{e:+.3f}" for e in d["probes"][1]["dq_error"]) if len(d["probes"]) > 1 else ""
        dy = ", ".join(f"{p['output_velocity_error']:.3f}" for p in d["probes"])
        x10 = f"{100 * d['effort_excess_10ms']:+.2f}" if d["effort_excess_10ms"] is not None else "-"
        cop_mj = f"{d['cop_mujoco']:+.3f}" if d["cop_mujoco"] is not None else "-"
        um = f"{d['u_model_at_start']:5.1f}" if d["u_model_at_start"] is not None else "    -"
        print(f"{d['touchdown']:>3} {d['role']:<13}{eff:>8} {d['swing_sole_velocity'][1]:+8.4f} "
              f"{d['swing_sole_velocity'][0]:+8.4f} {d['toe_vy']:+7.3f} {d['heel_vy']:+7.3f} {d['pitch']:+9.2e}"
              f" {d['pitch_rate']:+7.3f} {d['first_corner']:>5} {d['cop_model']:+7.3f} {cop_mj:>7}"
              f" {d['impulse_model'][1]:6.3f} {d['impulse_mujoco'][1]:6.3f} {d['trailing_impulse_y']:6.3f}"
              f" {d['u_first_sample']:5.1f} {um} {x10:>6}  {e5}; {dy}")


def _compact(x: Any) -> Any:
    """``x`` with every float to 4 significant digits (the JSON holds ~3000 touch-down records)."""
    if isinstance(x, float):
        return float(f"{x:.4g}")
    if isinstance(x, dict):
        return {k: _compact(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_compact(v) for v in x]
    return x


def _worst(res: dict[str, Any]) -> tuple[float, int]:
    """The largest step effort error of a replay and the number of steps beyond the 5% tolerance."""
    errs = [abs(d["effort_error"]) for d in res["touchdowns"] if d["effort_error"] is not None]
    errs.append(abs(res["step0_effort_error"]))
    return max(errs), sum(e > EFFORT_TOL for e in errs)


SWEEP = (  # (contact time constant [s], MuJoCo time step [s], control period [MuJoCo steps])
    (0.002, 0.00025, 2), (0.002, 0.00025, 1), (0.0005, 6.25e-5, 8), (0.0005, 6.25e-5, 2), (0.0005, 6.25e-5, 1),
    (0.00025, 3.125e-5, 1))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rows", default="all")
    ap.add_argument("--gaits", default="0.15,0.20,0.25,0.30")
    ap.add_argument("--sweep", action="store_true")
    ap.add_argument("--quiet", action="store_true", help="only the summary tables")
    args = ap.parse_args()
    rows = list(TABLE1_ROWS) if args.rows == "all" else [
        tuple(float(v) for v in r.split(":")) for r in args.rows.split(",") if r]
    lib = open_default_library()
    params = lib.params
    model = symbolic_model(params)
    planner = Planner(lib)
    variants = {"measured": ReplayOptions(), "touchdown_reset": ReplayOptions(touchdown_reset=True)}
    results: dict[str, Any] = {"rows": {}, "gaits": {}, "sweep": {}}
    wall = time.perf_counter()
    summary = []
    for v1, v2 in rows:
        plan = planner.plan(v1, v2, steps=lib.spec.steps, method="optimal")
        key = f"{v1:.2f}:{v2:.2f}"
        results["rows"][key] = {}
        for name, opts in variants.items():
            res = touchdowns(plan, len(plan.steps) + 4, opts, model, params)
            results["rows"][key][name] = res
            if not args.quiet:
                _print(f"{v1:.2f} -> {v2:.2f} optimal, {name}", res)
        m, r = results["rows"][key]["measured"], results["rows"][key]["touchdown_reset"]
        tds = [d for d in m["touchdowns"] if d["role"] == "transition"]
        summary.append((key, plan.J2, *_worst(m), *_worst(r), max(-d["heel_vy"] for d in tds),
                        max(-d["toe_vy"] for d in tds), max(abs(d["pitch_rate"]) for d in tds),
                        max(d["u_first_sample"] for d in tds),
                        max(d["u_first_sample"] for d in r["touchdowns"] if d["role"] == "transition")))
    for v in [float(s) for s in args.gaits.split(",") if s]:
        gait = lib.gait(v)
        # the gait's predicted step, for the drift of its closed loop: the orbit step of a Table I row at v
        v1, v2 = next((r for r in TABLE1_ROWS if abs(r[0] - v) < 1e-9 or abs(r[1] - v) < 1e-9), (0.15, 0.20))
        p = planner.plan(v1, v2, steps=lib.spec.steps, method="optimal")
        orbit_step = p.steps[0] if abs(v1 - v) < 1e-9 else p.steps[-1]
        results["gaits"][f"{v:.2f}"] = {}
        for name, opts in variants.items():
            res = touchdowns(gait, 6, opts, model, params, orbit_step=orbit_step)
            results["gaits"][f"{v:.2f}"][name] = res
            if not args.quiet:
                _print(f"gait {v:.2f}, {name}", res)
        m, r = results["gaits"][f"{v:.2f}"]["measured"], results["gaits"][f"{v:.2f}"]["touchdown_reset"]
        summary.append((f"gait {v:.2f}", float("nan"), *_worst(m), *_worst(r),
                        max(-d["heel_vy"] for d in m["touchdowns"]), max(-d["toe_vy"] for d in m["touchdowns"]),
                        max(abs(d["pitch_rate"]) for d in m["touchdowns"]),
                        max(d["u_first_sample"] for d in m["touchdowns"]),
                        max(d["u_first_sample"] for d in r["touchdowns"])))
    print(f"\n{'plan':<12} {'J2':>7} {'max effort error':>17} {'>5%':>4} {'with touchdown_reset':>21} {'>5%':>4}"
          f" {'heel vy':>8} {'toe vy':>7} {'|dpitch|':>8} {'|u| 1st sample':>15} {'reset':>6}")
    for key, J2, e_m, n_m, e_r, n_r, heel, toe, dp, u_m, u_r in summary:
        print(f"{key:<12} {J2:7.4f} {100 * e_m:16.2f}% {n_m:4d} {100 * e_r:20.2f}% {n_r:4d} {heel:8.3f} {toe:7.3f}"
              f" {dp:8.3f} {u_m:15.1f} {u_r:6.1f}")
    results["summary"] = [dict(zip(("plan", "J2", "max_effort_error", "steps_over", "max_effort_error_reset",
                                    "steps_over_reset", "heel_down_speed", "toe_down_speed", "pitch_rate",
                                    "u_first_sample", "u_first_sample_reset"), row, strict=True))
                          for row in summary]
    if args.sweep and rows:
        v1, v2 = rows[0]
        plan = planner.plan(v1, v2, steps=lib.spec.steps, method="optimal")
        print(f"\n{v1:.2f} -> {v2:.2f}: the contact's convergence (max effort error; transition touch-downs: |u| of "
              "the first sample, max |H0 e| at 5 and 20 ms)")
        for tc, dt, cp in SWEEP:
            for reset in (False, True):
                o = ReplayOptions(mjcf=MjcfOptions(timestep=dt, solref_timeconst=tc), control_period=cp,
                                  touchdown_reset=reset)
                res = touchdowns(plan, len(plan.steps) + 4, o, model, params)
                label = f"timeconst {tc * 1e3:g} ms, step {dt * 1e6:g} us, control {cp * dt * 1e6:g} us" + (
                    ", touchdown_reset" if reset else "")
                results["sweep"][label] = res
                tds = [d for d in res["touchdowns"] if d["role"] == "transition"]
                e, n = _worst(res)
                print(f"  {label:<70} {100 * e:6.2f}% ({n} > 5%)  |u|0 "
                      + " ".join(f"{d['u_first_sample']:.1f}" for d in tds) + "  |H0 e| 5 ms "
                      + " ".join(f"{d['probes'][1]['output_velocity_error']:.3f}" for d in tds) + ", 20 ms "
                      + " ".join(f"{d['probes'][3]['output_velocity_error']:.3f}" for d in tds))
    print(f"\n{time.perf_counter() - wall:.1f} s")
    OUT.parent.mkdir(exist_ok=True)
    OUT.write_text(json.dumps(_compact(results), separators=(",", ":")) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
