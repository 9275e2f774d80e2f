"""A robot for the controller tests: the pinned model (9) with its impacts (4), driven by a controller's torques."""

from __future__ import annotations

from typing import Any

import numpy as np

from gaitlib import symbolic_model
from gaitlib.dynamics.impact import impact_map, relabel_matrix
from gaitlib.dynamics.model import POINT_NAMES
from gaitlib.runs import predictions_of

DT = 1e-3  # [s] control period of the model runs (zero-order hold, RK4 in between)


def walk(plan: Any, ctrl: Any, steps: int, *, sensor: bool) -> list[tuple[int, float]]:
    """The pinned model (9) from the plan's initial state under ``ctrl.torques`` held for DT (RK4 in between), with
    its impacts (4). With ``sensor`` the robot's physics decides the impact (the swing sole reaching the floor moving
    down) and reports the contact with the state measured in the old stance leg's coordinates, as a robot that does
    not know yet; without, the controller's guard (8) decides it and the impact is applied at that instant.
    Returns (step, duration [s]) of every step the controller ended."""
    preds, params, q, dq = predictions_of(plan, max(steps, len(plan.steps)))  # a plan runs at least its own steps
    preds = preds[:steps]
    model = symbolic_model(params)
    f, sole, R = model.forward_dynamics, POINT_NAMES.index("swing_sole"), relabel_matrix(params.nq)
    t, t_start, ended = 0.0, 0.0, []
    meas, contact = (q, dq), True  # the trailing foot is on the floor at the start
    while len(ended) < steps - 1 and t < 1.5 * sum(p.duration for p in preds):
        k = ctrl.step
        u = ctrl.torques(*meas, contact=contact) if sensor else ctrl.torques(q, dq)
        if ctrl.step != k:
            ended.append((k, t - t_start))
            t_start = t
            if not sensor:  # the guard: the impact happens now
                r = impact_map(model, q, dq)
                q, dq = r.q_plus, r.dq_plus
        x = np.concatenate([q, dq])

        def rhs(x, u=u):
            return np.concatenate([x[params.nq:], np.array(f(x[:params.nq], x[params.nq:], u)).ravel()])

        k1 = rhs(x)
        k2 = rhs(x + 0.5 * DT * k1)
        k3 = rhs(x + 0.5 * DT * k2)
        k4 = rhs(x + DT * k3)
        x = x + DT / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        q, dq = x[:params.nq], x[params.nq:]
        t += DT
        height = float(np.asarray(model.swing_foot(np.concatenate([np.zeros(3), q]))).ravel()[1])
        meas, contact = (q, dq), height <= 0.0
        if sensor and contact and float(np.asarray(model.point_velocities(q, dq))[1, sole]) < 0.0:
            r = impact_map(model, q, dq)  # the physics' impact; the robot measures it in the old coordinates
            q, dq = r.q_plus, r.dq_plus
            meas = R @ q, R @ dq  # R R = I
    return ended
