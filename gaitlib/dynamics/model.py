"""Hybrid model of the planar biped, section II of the seed paper.

Kinematics of the named points, the floating-base dynamics (D1), the pinned single-support dynamics
M(q) ddq + C(q, dq) dq + G(q) = u, the contact wrench lambda of (D1)-(D2) and the contact quantities
(D3)-(D5), and the domain / guard quantities (7)-(8).

Coordinates follow docs/design.md section 2: absolute link angles th0..th_nq (stance foot, stance shin, stance
thigh, [torso,] swing thigh, swing shin, swing foot), relative joint angles q_i = th_i - th_{i-1}; the floating
base adds (x, y, th0) of the stance sole mid-point in front of q. The number of coordinates nq (5, or 6 with
a torso) comes from the robot (:attr:`BipedParams.nq`). Joint damping enters the bias forces h and rotor
armature the mass matrix's joint diagonal, as in MuJoCo. Every formula is written once, in
CasADi SX, and exposed as named ``casadi.Function`` objects (:class:`SymbolicModel`) and as numpy calls
(:class:`~gaitlib.dynamics.biped.Biped`, which adds the impact of :mod:`gaitlib.dynamics.impact`: this
module does not import it, so the dependency runs model -> impact -> biped).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from .._casadi import spd_solve, sx_function
from ..parameters import BipedParams

__all__ = ["SymbolicModel", "symbolic_model", "contact_margins", "POINT_NAMES", "chain_kinematics"]
POINT_NAMES = (
    "stance_toe",
    "stance_heel",
    "stance_ankle",
    "stance_knee",
    "hip",
    "swing_knee",
    "swing_ankle",
    "swing_sole",
    "swing_toe",
    "swing_heel",
)


def _up(th: ca.SX) -> ca.SX:
    """Unit vector of a link pointing up the chain, angle th from the vertical, CCW positive."""
    return ca.vertcat(-ca.sin(th), ca.cos(th))


def _down(th: ca.SX) -> ca.SX:
    """Unit vector of a link pointing down the chain (swing leg)."""
    return ca.vertcat(ca.sin(th), -ca.cos(th))


def _rot(th: ca.SX, a: float, b: float) -> ca.SX:
    """Body-frame vector (a, b) of a foot at angle th, in world coordinates."""
    return ca.vertcat(a * ca.cos(th) - b * ca.sin(th), a * ca.sin(th) + b * ca.cos(th))


@dataclass(frozen=True)
class _Chain:
    """Symbolic kinematics of the chain in floating-base coordinates qf = (x, y, th0, q1..q_nq)."""

    theta: list[ca.SX]  # absolute angles th0..th_nq
    points: dict[str, ca.SX]  # named points, 2-vectors
    coms: list[tuple[float, float, ca.SX, ca.SX | None]]  # (mass, inertia, CoM position, absolute angle or None)


def _chain(p: BipedParams, qf: ca.SX) -> _Chain:
    x, y, th0 = qf[0], qf[1], qf[2]
    th = [th0]
    for i in range(p.nq):
        th.append(th[-1] + qf[3 + i])
    # links: 0 stance foot, 1 stance shin, 2 stance thigh, [3 torso,] then swing thigh, shin and foot
    k_sw = 4 if p.has_torso else 3  # index of the swing thigh
    sole = ca.vertcat(x, y)
    ankle_st = sole + _rot(th[0], p.ankle_x, p.ankle_height)
    knee_st = ankle_st + p.shin_length * _up(th[1])
    hip = knee_st + p.thigh_length * _up(th[2])
    knee_sw = hip + p.thigh_length * _down(th[k_sw])
    ankle_sw = knee_sw + p.shin_length * _down(th[k_sw + 1])
    foot_sw = th[k_sw + 2]
    sole_sw = ankle_sw + _rot(foot_sw, -p.ankle_x, -p.ankle_height)
    half = 0.5 * p.foot_length
    points = {
        "stance_sole": sole,
        "stance_toe": sole + _rot(th[0], half, 0.0),
        "stance_heel": sole + _rot(th[0], -half, 0.0),
        "stance_ankle": ankle_st,
        "stance_knee": knee_st,
        "hip": hip,
        "swing_knee": knee_sw,
        "swing_ankle": ankle_sw,
        "swing_sole": sole_sw,
        "swing_toe": sole_sw + _rot(foot_sw, half, 0.0),
        "swing_heel": sole_sw + _rot(foot_sw, -half, 0.0),
    }
    dc_shin = p.shin_com_from_knee
    dc_thigh = p.thigh_com_from_hip
    coms = [
        (p.foot_mass, p.inertia('foot'), sole + _rot(th[0], p.foot_com_x, p.foot_com_height), th[0]),
        (p.shin_mass, p.inertia('shin'), knee_st - dc_shin * _up(th[1]), th[1]),
        (p.thigh_mass, p.inertia('thigh'), hip - dc_thigh * _up(th[2]), th[2]),
        (p.thigh_mass, p.inertia('thigh'), hip + dc_thigh * _down(th[k_sw]), th[k_sw]),
        (p.shin_mass, p.inertia('shin'), knee_sw + dc_shin * _down(th[k_sw + 1]), th[k_sw + 1]),
        (p.foot_mass, p.inertia('foot'), sole_sw + _rot(foot_sw, p.foot_com_x, p.foot_com_height), foot_sw),
        (p.pelvis_mass, 0.0, hip, None),
    ]
    if p.has_torso:
        points["torso_top"] = hip + p.torso_length * _up(th[3])
        coms.append((p.torso_mass, p.inertia('torso'), hip + p.torso_com_from_hip * _up(th[3]), th[3]))
    return _Chain(theta=th, points=points, coms=coms)


def chain_kinematics(p: BipedParams, qf: ca.SX) -> tuple[list[ca.SX], dict[str, ca.SX]]:
    """Absolute link angles th0..th_nq and the named points (every point of :data:`POINT_NAMES`, the stance sole
    and, with a torso, its top) as symbols of the floating-base coordinates ``qf``: what an importer's check maps
    onto another model's coordinates."""
    chain = _chain(p, qf)
    return chain.theta, chain.points


@dataclass(frozen=True)
class SymbolicModel:
    """Named CasADi Functions of one robot; built once per parameter set by :func:`symbolic_model`.

    Pinned functions take q, dq (nq) with the stance sole fixed at the origin and flat; ``*_fb`` functions
    take floating-base qf, dqf (nq + 3).
    """

    params: BipedParams
    M_fb: ca.Function  # qf -> M (nq+3 square), (D1), armature on the joint diagonal
    h_fb: ca.Function  # qf, dqf -> C dqf + G + joint damping (nq+3)
    M: ca.Function  # q -> M (nq x nq)
    h: ca.Function  # q, dq -> C(q, dq) dq + G(q) + D dq (nq), D the joint damping
    G: ca.Function  # q -> G (nq)
    inverse_dynamics: ca.Function  # q, dq, ddq -> u = M ddq + h
    forward_dynamics: ca.Function  # q, dq, u -> ddq = M^-1 (u - h)
    contact_wrench: ca.Function  # q, dq, ddq -> lambda = (Fx, Fy, moment about sole mid-point)
    points: ca.Function  # q -> 2 x len(POINT_NAMES) positions
    point_velocities: ca.Function  # q, dq -> 2 x len(POINT_NAMES) velocities
    z1: ca.Function  # q -> hip x relative to the stance sole mid-point, eq. (10)
    Jz1: ca.Function  # q -> dz1/dq (1 x nq), so z2 = Jz1 dq, eq. (12)
    energy: ca.Function  # q, dq -> (kinetic, potential)
    momentum_fb: ca.Function  # qf, dqf -> total linear momentum (2)
    swing_foot: ca.Function  # qf -> (x_sole, y_sole, th5) of the swing foot, the constraint of (4)
    J_swing_foot: ca.Function  # qf -> its Jacobian (3 x (nq+3))
    com: ca.Function  # q -> whole-body CoM (2)

    @property
    def nq(self) -> int:
        """Pinned coordinates of this robot (5, or 6 with a torso)."""
        return self.params.nq

    @property
    def point_index(self) -> dict[str, int]:
        return {name: i for i, name in enumerate(POINT_NAMES)}


@functools.lru_cache(maxsize=16)
def symbolic_model(params: BipedParams | None = None) -> SymbolicModel:
    """Build (once per parameter set) the CasADi Functions of the model."""
    p = params or BipedParams()
    nq = p.nq
    nqf = nq + 3
    qf = ca.SX.sym("qf", nqf)
    dqf = ca.SX.sym("dqf", nqf)
    chain = _chain(p, qf)

    # Lagrangian dynamics (D1), body by body: M = sum m Jv^T Jv + I Jw^T Jw and
    # h = C dq + G = sum m Jv^T (dJv dq + g e_y) (the angles are linear in q, so dJw = 0).
    M = ca.SX.zeros(nqf, nqf)
    h = ca.SX.zeros(nqf)
    V = ca.SX(0.0)
    momentum = ca.SX.zeros(2)
    com_sum = ca.SX.zeros(2)
    for mass, inertia, pos, angle in chain.coms:
        Jv = ca.jacobian(pos, qf)
        vel = Jv @ dqf
        acc_bias = ca.jtimes(vel, qf, dqf)
        M += mass * (Jv.T @ Jv)
        if angle is not None and inertia > 0.0:
            Jw = ca.jacobian(angle, qf)
            M += inertia * (Jw.T @ Jw)
        h += mass * (Jv.T @ (acc_bias + ca.vertcat(0.0, p.g)))
        V += mass * p.g * pos[1]
        momentum += mass * vel
        com_sum += mass * pos
    Gv = ca.gradient(V, qf)
    # rotor armature and viscous damping of each joint (zero by default: then nothing is added)
    for i, (armature, damping) in enumerate(zip(p.joint_values("armature"), p.joint_values("damping"), strict=True)):
        if armature:
            M[3 + i, 3 + i] += armature
        if damping:
            h[3 + i] += damping * dqf[3 + i]

    M_fb = sx_function("M_fb", [qf], [M], ["qf"], ["M"])
    h_fb = sx_function("h_fb", [qf, dqf], [h], ["qf", "dqf"], ["h"])

    # Pinned model: stance sole at the origin, flat, at rest.
    q = ca.SX.sym("q", nq)
    dq = ca.SX.sym("dq", nq)
    ddq = ca.SX.sym("ddq", nq)
    u = ca.SX.sym("u", nq)
    zero3 = ca.SX.zeros(3)
    qf_pin = ca.vertcat(zero3, q)
    dqf_pin = ca.vertcat(zero3, dq)
    M_full = M_fb(qf_pin)
    h_full = h_fb(qf_pin, dqf_pin)
    M_pin = M_full[3:, 3:]
    h_pin = h_full[3:]
    G_pin = ca.substitute(Gv, qf, qf_pin)[3:]
    u_id = M_pin @ ddq + h_pin
    # (D1)-(D2) with h(q) = (x, y, th0): the constraint rows of (D1) give lambda directly.
    lam = M_full[:3, 3:] @ ddq + h_full[:3]

    chain_pin = _chain(p, qf_pin)
    pts = ca.horzcat(*[chain_pin.points[n] for n in POINT_NAMES])
    vel = ca.horzcat(*[ca.jacobian(chain_pin.points[n], q) @ dq for n in POINT_NAMES])
    z1 = chain_pin.points["hip"][0] - chain_pin.points["stance_sole"][0]
    T_pin = 0.5 * ca.dot(dq, M_pin @ dq)
    V_pin = ca.substitute(V, qf, qf_pin)
    com = ca.substitute(com_sum, qf, qf_pin) / p.total_mass

    sw = ca.vertcat(chain.points["swing_sole"], chain.theta[nq])
    return SymbolicModel(
        params=p,
        M_fb=M_fb,
        h_fb=h_fb,
        M=sx_function("M", [q], [M_pin], ["q"], ["M"]),
        h=sx_function("h", [q, dq], [h_pin], ["q", "dq"], ["h"]),
        G=sx_function("G", [q], [G_pin], ["q"], ["G"]),
        inverse_dynamics=sx_function("inverse_dynamics", [q, dq, ddq], [u_id], ["q", "dq", "ddq"], ["u"]),
        forward_dynamics=sx_function(
            "forward_dynamics", [q, dq, u], [spd_solve(M_pin, u - h_pin)], ["q", "dq", "u"], ["ddq"]
        ),
        contact_wrench=sx_function("contact_wrench", [q, dq, ddq], [lam], ["q", "dq", "ddq"], ["lam"]),
        points=sx_function("points", [q], [pts], ["q"], ["p"]),
        point_velocities=sx_function("point_velocities", [q, dq], [vel], ["q", "dq"], ["v"]),
        z1=sx_function("z1", [q], [z1], ["q"], ["z1"]),
        Jz1=sx_function("Jz1", [q], [ca.jacobian(z1, q)], ["q"], ["Jz1"]),
        energy=sx_function("energy", [q, dq], [T_pin, V_pin], ["q", "dq"], ["T", "V"]),
        momentum_fb=sx_function("momentum_fb", [qf, dqf], [momentum], ["qf", "dqf"], ["p"]),
        swing_foot=sx_function("swing_foot", [qf], [sw], ["qf"], ["p"]),
        J_swing_foot=sx_function("J_swing_foot", [qf], [ca.jacobian(sw, qf)], ["qf"], ["J"]),
        com=sx_function("com", [q], [com], ["q"], ["com"]),
    )


def contact_margins(p: BipedParams, lam: Any) -> Any:
    """(D4), (D3) both sides, (D5) both sides from lambda = (Fx, Fy, Mz).

    CasADi in (rows Fx, Fy, Mz of any number of columns), CasADi out: the optimisers' nodes. A numpy array
    in (first axis Fx, Fy, Mz), a numpy array out whose first axis holds the five margins: the full-order
    simulation's samples.
    """
    symbolic = isinstance(lam, (ca.SX, ca.MX, ca.DM))
    rows: Any = lam
    Fx, Fy, Mz = (rows[0, :], rows[1, :], rows[2, :]) if symbolic else (rows[0], rows[1], rows[2])
    half = 0.5 * p.foot_length
    margins = (Fy, p.mu * Fy - Fx, p.mu * Fy + Fx, half * Fy - Mz, half * Fy + Mz)
    return ca.vertcat(*margins) if symbolic else np.array(margins)
