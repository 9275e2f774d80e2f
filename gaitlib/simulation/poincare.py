"""The full-order Poincare map P: x+ -> next x+ (post-impact state to post-impact state, 2 nq-dim: 10 without a
torso, 12 with one),
linearised by central differences of the closed-loop flow (:mod:`gaitlib.simulation.closed_loop`)
and the symbolic Jacobian of the impact (6); see :func:`poincare_eigenvalues` for what its spectrum
should be.
"""

from __future__ import annotations

import functools
import logging
import math
from typing import Any

import casadi as ca
import numpy as np

from .._casadi import sx_function
from ..dynamics.biped import Biped
from ..dynamics.impact import impact_function, impact_map
from ..dynamics.model import SymbolicModel, symbolic_model
from ..errors import InvalidInputError, SimulationError, check_finite_positive
from ..gait import Gait
from ..hzd.orbits import Orbit
from .closed_loop import DEFAULT_METHOD, StepCommand, StepODE, run_step

__all__ = ["poincare_jacobian", "poincare_eigenvalues"]

log = logging.getLogger(__name__)


def _orbit_of(orbit_or_solution: Orbit | Gait) -> Orbit:
    """The orbit itself, or a Gait's orbit."""
    if isinstance(orbit_or_solution, Orbit):
        return orbit_or_solution
    orbit = getattr(orbit_or_solution, "orbit", None)
    if not isinstance(orbit, Orbit):
        raise InvalidInputError(
            f"expected an Orbit or a Gait with an orbit, got {type(orbit_or_solution).__name__}"
        )
    return orbit


@functools.lru_cache(maxsize=16)
def _impact_jacobian(model: SymbolicModel) -> ca.Function:
    """(q-, dq-) -> d(q+, dq+)/d(q-, dq-) (2 nq x 2 nq): the derivative of the reset (6) of
    :func:`gaitlib.dynamics.impact.impact_function`, differentiated symbolically."""
    q, dq = ca.SX.sym("q_minus", model.nq), ca.SX.sym("dq_minus", model.nq)
    q_plus, dq_plus, *_ = impact_function(model)(q, dq)
    jac = ca.jacobian(ca.vertcat(q_plus, dq_plus), ca.vertcat(q, dq))
    return sx_function("impact_jacobian", [q, dq], [jac], ["q_minus", "dq_minus"], ["jacobian"])


def poincare_jacobian(orbit_or_solution: Any, *, h: float = 1e-5, rtol: float = 1e-12, atol: float = 1e-12,
                      method: str = DEFAULT_METHOD) -> tuple[np.ndarray, np.ndarray]:
    """Jacobian of the full-order Poincare map at the orbit's post-impact fixed point.

    P maps a post-impact state x+ = (q+, dq+) (2 nq: 10, or 12 with a torso) through one step of (9) + (17) to
    the guard (8) and through the reset (6) to the next post-impact state: P = Delta o Phi. The fixed point is
    q+ = ``orbit.reset.q_plus``, dq+ = ``orbit.reset.dq_plus_per_z2 * orbit.z2_minus``. The flow to the guard
    Phi (including the change of the impact time) is differentiated by central differences of one simulated
    step, column i = (Phi(x+ + h e_i) - Phi(x+ - h e_i)) / (2 h); the reset by its symbolic Jacobian
    (chain rule). Differencing through :func:`gaitlib.dynamics.impact.impact_map` itself is not usable: its
    dq+ carries ~3e-9 rad/s (up to 1e-8) of rounding noise (the symbolic solve of (4)), which
    2 h = 2e-6 turns into ~3e-3 of noise in the Jacobian, while the integrated flow is smooth to ~1e-12.

    Args:
        orbit_or_solution: an :class:`~gaitlib.hzd.orbits.Orbit` or a ``GaitSolution`` (its ``orbit``).
        h: finite-difference step (the state's own units, rad and rad/s). Measured on the 0.3 m/s gait
            with rtol = atol = 1e-12, the PZ multiplier is reproduced to 3.8e-6 (h = 1e-4), 1.0e-5 (1e-5),
            3.0e-4 (1e-6) and 1.7e-3 (1e-7) relative: below 1e-5 the integrator's and the closed loop's
            rounding noise (~1e-12 in the pre-impact state) divided by 2 h dominates.
        rtol, atol: integrator tolerances (tighter than :func:`simulate`'s default: the differences divide
            the integration error by 2 h).
        method: ``solve_ivp`` method.

    Returns:
        (Jacobian of P (2 nq x 2 nq), fixed-point residual P(x+) - x+ (2 nq)).

    Raises:
        InvalidInputError: not an orbit, or a bad ``h``.
        SimulationError: a perturbed step failed to reach the guard.
    """
    orbit = _orbit_of(orbit_or_solution)
    h = check_finite_positive("h", h)
    model = symbolic_model(orbit.params)
    nq, nx = model.nq, 2 * model.nq
    ode = StepODE(model, Biped(orbit.params), math.inf)  # a map of the ODE: no contact check
    cmd = StepCommand(orbit.surface, orbit.speed)
    max_time = 3.0 * orbit.period

    def flow(x: np.ndarray) -> np.ndarray:
        run = run_step(ode, cmd, orbit.epsilon, x[:nq], x[nq:], method=method, rtol=rtol, atol=atol,
                        max_step_time=max_time, record_dt=None, record=False)
        if run.failure or run.q_minus is None or run.dq_minus is None:
            raise SimulationError(f"Poincare map: the step from a perturbed state failed: {run.failure}")
        return np.concatenate([run.q_minus, run.dq_minus])

    x_star = np.concatenate([orbit.reset.q_plus, orbit.reset.dq_plus_per_z2 * orbit.z2_minus])
    d_flow = np.empty((nx, nx))
    for i in range(nx):
        e = np.zeros(nx)
        e[i] = h
        d_flow[:, i] = (flow(x_star + e) - flow(x_star - e)) / (2.0 * h)
    x_minus = flow(x_star)
    d_reset = np.array(_impact_jacobian(model)(x_minus[:nq], x_minus[nq:]))
    imp = impact_map(model, x_minus[:nq], x_minus[nq:])
    residual = np.concatenate([imp.q_plus, imp.dq_plus]) - x_star
    log.debug("Poincare map: fixed-point residual %.3g", float(np.max(np.abs(residual))))
    return d_reset @ d_flow, residual


def poincare_eigenvalues(orbit_or_solution: Any, *, h: float = 1e-5, rtol: float = 1e-12, atol: float = 1e-12,
                         method: str = DEFAULT_METHOD) -> np.ndarray:
    """Eigenvalues of the full-order Poincare map at the orbit's fixed point, largest modulus first.

    What to expect (2 nq eigenvalues; numbers measured on the default robot's 0.3 m/s gait of (26), eps T = 5.5):

    - the PZ multiplier ``orbit.multiplier`` (2.4997e-3), the restriction of P to PZ (24): the
      (N1)-invariant direction along the orbit's z2. Reproduced to ~1e-5 relative.
    - two zeros up to rounding (~1e-14, ~4e-10): the image of P is 8-dim. One is the section (the guard
      (8) is one condition on the pre-impact state); the other is the plastic flat-foot impact (4), which
      stops the landing foot whatever its ankle rate, so d(q+, dq+)/d(dq5-) = 0 (a null vector of the
      reset's Jacobian, singular value ~5e-12).
    - seven transversal ones from the outputs y2: inside a step (O2) decays them exactly, but its
      transition matrix e^{-eps T} [[1 + eps T, T], [-eps^2 T, 1 - eps T]] is far from normal (entries up
      to eps^2 T e^{-eps T} = 0.17 per rad), and off PZ the impact does not keep y2 = dy2 = 0, so the
      step-to-step factor is not e^{-eps T} (3.9e-3) but up to 25 times that: 9.73e-2, 2.74e-2,
      |8.9e-3| (complex pair), |7.8e-4| (pair), 4.8e-6. The largest is the per-step decay of |y2| seen in
      a perturbed :func:`simulate` run (0.097-0.098 per step).

    All moduli below one is the stability of the full-order orbit under (17).

    Args and the finite-difference scheme: see :func:`poincare_jacobian`.
    """
    jac, _ = poincare_jacobian(orbit_or_solution, h=h, rtol=rtol, atol=atol, method=method)
    ev = np.linalg.eigvals(jac)
    return ev[np.argsort(-np.abs(ev))]
