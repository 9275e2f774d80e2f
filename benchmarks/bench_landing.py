"""Where MuJoCo's landing costs effort: each step's effort in MuJoCo against the reduced model's, split at times after
its touch-down, and the hip speed after the landing against the rigid impact (4).

For a plan of the shipped library (default: the optimal 0.15 -> 0.20, N = 3, whose stored verdict is 7.4% over the
predicted effort in one step) the plan is replayed with the trajectory recorded, and for each step the integral of
u^T u over [0, 10 ms], [10, 20 ms] and [20 ms, end] after its start (the touch-down that starts it) is compared
with the same integral of the model's torques (17) along the predicted step; the hip speed z2 at 2, 5, 10 and 20 ms
after the touch-down against the model's z2(t) from the rigid impact's z2+, and the largest error of the outputs'
(14) velocities there against the model's on PZ (the rigid impact lands on PZ: zero output error). With
``--stiff`` the same at a stiffer floor and a smaller time step (contact time constant 0.5 ms, time step 62.5 us).

Writes benchmarks/results/landing.json.

Run: ``.venv/bin/python benchmarks/bench_landing.py [--row 0.15:0.20] [--method optimal] [--stiff]``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from gaitlib import open_default_library, symbolic_model
from gaitlib.hzd.outputs import actual_outputs_matrix
from gaitlib.hzd.profiles import SpeedProfile
from gaitlib.hzd.surface import pz_functions
from gaitlib.mujoco import MjcfOptions, ReplayOptions, replay
from gaitlib.planner import Planner
from gaitlib.transitions.evaluation import ExactSurface, StepRun, grid_samples

OUT = Path(__file__).parent / "results" / "landing.json"
SPLITS = (0.0, 0.010, 0.020)  # [s] after the touch-down
PROBES = (0.002, 0.005, 0.010, 0.020)  # [s]
N_MODEL = 4001  # samples of the predicted step


def _model_step(model: object, step: object) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Times, u^T u, z2 and the joint velocities dq = psi(z1) z2 (nq x n) of the predicted step (the model's
    closed form from its z2+, on its surface PZ)."""
    s = step  # a PlanStep
    run = StepRun(duration=s.duration, z2_plus=s.z2_plus, z2_minus=s.z2_minus, effort=s.effort)  # type: ignore
    prof: SpeedProfile = s.profile  # type: ignore[attr-defined]
    z1, z2, d2 = grid_samples([s.surface], [run], [prof], s.epsilon, N_MODEL)  # type: ignore[attr-defined]
    u = ExactSurface(model, s.surface).torque(z1[0], z2[0], d2[0])  # type: ignore[arg-type, attr-defined]
    S = s.surface  # type: ignore[attr-defined]
    psi = np.array(pz_functions(model).reconstruct.map(N_MODEL)(z1[0], np.tile(S.alpha, (1, N_MODEL)), S.z1_plus,
                                                                   S.z1_minus)[1])
    t = np.linspace(0.0, s.duration, N_MODEL)  # type: ignore[attr-defined]
    return t, np.sum(u * u, axis=0), z2[0], psi * z2[0]


def _integral(t: np.ndarray, f: np.ndarray, a: float, b: float) -> float:
    """The model's integral of f over [a, b) (trapezoids on its fine samples)."""
    m = (t >= a) & (t < b)
    return float(np.trapezoid(f[m], t[m])) if m.sum() > 1 else 0.0


def _held(t: np.ndarray, f: np.ndarray, h: float, a: float, b: float) -> float:
    """MuJoCo's integral of f over [a, b) as the replay sums it: each sample held for its control period h."""
    return float(np.sum(f[(t >= a) & (t < b)]) * h)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--row", default="0.15:0.20")
    ap.add_argument("--method", default="optimal")
    ap.add_argument("--stiff", action="store_true")
    args = ap.parse_args()
    v1, v2 = (float(v) for v in args.row.split(":"))
    lib = open_default_library()
    plan = Planner(lib).plan(v1, v2, steps=lib.spec.steps, method=args.method)
    model = symbolic_model(lib.params)
    results = {}
    for label, opts in [("default floor", ReplayOptions())] + (
            [("stiff floor", ReplayOptions(mjcf=MjcfOptions(timestep=6.25e-5, solref_timeconst=5e-4),
                                           control_period=8))] if args.stiff else []):
        r = replay(plan, len(plan.steps) + 2, options=opts)
        print(f"{v1:.2f} -> {v2:.2f} {args.method}, {label}: {r.verdict.summary()}")
        heads = [f"{a * 1e3:.0f}-{b * 1e3:.0f} ms" if b else f"{a * 1e3:.0f} ms-end"
                 for a, b in zip(SPLITS, [*SPLITS[1:], 0.0], strict=True)]
        print(f"{'step':<6}{'role':<15}" + "".join(f"{h:>22}" for h in heads)
              + f"{'total':>10}  z2 error at " + ", ".join(f"{p * 1e3:g}" for p in PROBES) + " ms")
        rows = []
        for k, step in enumerate(plan.steps):
            mask = r.step_index == k
            if mask.sum() < 2:
                break
            t_mj = r.t[mask] - r.t[mask][0]
            e_mj = np.sum(r.u[mask] ** 2, axis=1)
            t_m, e_m, z2_m, dq_m = _model_step(model, step)
            # MuJoCo's pinned joint velocities (the stance foot's pitch folded into the ankle, as the controller
            # reads them) and the outputs' (14) velocity error against the model's on PZ
            dq_mj = r.qvel[mask][:, 3:].copy()
            dq_mj[:, 0] += r.qvel[mask][:, 2]
            H0 = actual_outputs_matrix(lib.params.nq)
            dy_err = []
            for p in PROBES:
                measured = np.array([np.interp(p, t_mj, dq_mj[:, i]) for i in range(dq_mj.shape[1])])
                modelled = np.array([np.interp(p, t_m, dq_m[i]) for i in range(dq_m.shape[0])])
                dy_err.append(float(np.max(np.abs(H0 @ (measured - modelled)))))
            parts = []
            for a, b in zip(SPLITS, [*SPLITS[1:], np.inf], strict=True):
                mj, md = _held(t_mj, e_mj, float(r.t[1] - r.t[0]), a, b), _integral(t_m, e_m, a, b)
                parts.append({"from_ms": a * 1e3, "to_ms": b * 1e3 if np.isfinite(b) else None, "mujoco": mj,
                              "model": md, "excess_of_step_effort": (mj - md) / step.effort})
            total = (sum(p["mujoco"] for p in parts) - sum(p["model"] for p in parts)) / step.effort
            z2_err = [float(np.interp(p, t_mj, r.z2[mask]) / np.interp(p, t_m, z2_m) - 1.0) for p in PROBES]
            print(f"{k:<6}{step.role:<15}" + "".join(f"{100 * p['excess_of_step_effort']:>+21.2f}%" for p in parts)
                  + f"{100 * total:>+9.2f}%  " + ", ".join(f"{100 * e:+.2f}%" for e in z2_err)
                  + "  |dy error| " + ", ".join(f"{e:.3f}" for e in dy_err) + " rad/s")
            rows.append({"step": k, "role": step.role, "parts": parts, "excess": total, "z2_error": z2_err,
                         "output_velocity_error": dy_err})
        results[label] = {"summary": r.verdict.summary(), "steps": rows}
    OUT.parent.mkdir(exist_ok=True)
    OUT.write_text(json.dumps({"v1": v1, "v2": v2, "method": args.method, "results": results}, indent=2) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
