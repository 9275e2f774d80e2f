"""Consistency of an imported model with its source: ``gaitlib robot check FILE``.

The MJCF's own MuJoCo model and gaitlib's model of the imported :class:`~gaitlib.parameters.BipedParams` are
compared at random configurations and velocities through the exact map between their coordinates (gaitlib's
floating base at the stance sole, MuJoCo's planar base at the torso): mass matrix (D1) (M = J^T M_mj J), bias
forces with damping (h = J^T (M_mj J' dq + qfrc_bias - qfrc_passive)), the soles' heel and toe positions and their
contact Jacobians. The largest relative error of each must be below :data:`CHECK_TOLERANCE`.
"""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from ..dynamics.model import chain_kinematics, symbolic_model
from ..errors import InvalidInputError
from ..parameters import BipedParams
from .links import TOLERANCE, LegMap, RobotDescriptionError
from .mjcf import from_mjcf_model, load_mjcf

__all__ = ["CheckReport", "check_robot", "load_robot", "CHECK_TOLERANCE", "MjcfMap", "mjcf_map"]

CHECK_TOLERANCE = 1e-8  # largest relative error of any compared quantity
SOLE_POINTS = ("stance_heel", "stance_toe", "swing_heel", "swing_toe")


@dataclass(frozen=True)
class CheckReport:
    """Largest relative errors of the imported model against its source, over ``samples`` random states."""

    source: str
    samples: int
    errors: dict[str, float] = field(default_factory=dict)
    tolerance: float = CHECK_TOLERANCE

    @property
    def passed(self) -> bool:
        return all(e <= self.tolerance for e in self.errors.values())

    def table(self) -> str:
        lines = [f"{'quantity':<28} {'max rel. error':>14}  (tolerance {self.tolerance:g}, {self.samples} states)"]
        lines += [f"{k:<28} {v:14.3e}  {'ok' if v <= self.tolerance else 'FAILED'}" for k, v in self.errors.items()]
        return "\n".join(lines)


def load_robot(path: str | Path, *, mu: float | None = None) -> BipedParams:
    """A robot from a file: MJCF (``.xml``), URDF (``.urdf``, with the friction coefficient ``mu`` it lacks) or
    :class:`BipedParams` JSON (``.json``)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".json":
        return BipedParams.from_file(path)
    if suffix in (".xml", ".mjcf"):
        from .mjcf import from_mjcf

        return from_mjcf(path)
    if suffix == ".urdf":
        from .urdf import from_urdf

        if mu is None:
            raise InvalidInputError(f"{path}: a URDF does not give the feet's friction coefficient: pass mu "
                                    "(gaitlib robot import FILE --mu 0.7)")
        return from_urdf(path, mu=mu)
    raise InvalidInputError(f"a robot file is MJCF (.xml), URDF (.urdf) or BipedParams JSON (.json), got {path.name!r}")


@dataclass(frozen=True)
class MjcfMap:
    """The map from gaitlib's floating-base coordinates (stance = the description's first leg) to MuJoCo's qpos,
    as CasADi Functions: ``qpos(qf)``, ``qvel(qf, dqf)`` = J dqf and ``qacc_bias(qf, dqf)`` = J' dqf."""

    qpos: ca.Function
    jacobian: ca.Function
    jdot_dq: ca.Function
    points: ca.Function  # qf -> (x, z) of SOLE_POINTS, 2 x 4
    points_jacobian: ca.Function  # qf -> d points / d qf, 8 x (nq + 3)


def planar_map(params: BipedParams, n_qpos: int, origin0: np.ndarray, hip0: np.ndarray,
               base: dict[str, tuple[int, float]], legs: tuple[tuple[tuple[int, float], ...], ...]) -> MjcfMap:
    """The map from gaitlib's floating-base coordinates (stance = ``legs[0]``) to another model's configuration
    of ``n_qpos`` entries with a planar base at the torso's origin: ``base`` gives the (index, sign) of its x and z
    translations and of its pitch (the other model's value = sign x gaitlib's), ``legs`` the (index, sign) of
    each leg's hip, knee and ankle. ``origin0`` and ``hip0`` are the torso's origin and the hip in the zero pose."""
    nqf = params.nq + 3
    qf, dqf = ca.SX.sym("qf", nqf), ca.SX.sym("dqf", nqf)
    th, pts = chain_kinematics(params, qf)
    off = np.asarray(origin0, dtype=float) - np.asarray(hip0, dtype=float)
    thT = th[3]
    origin = pts["hip"] + ca.vertcat(ca.cos(thT) * off[0] - ca.sin(thT) * off[1],
                                     ca.sin(thT) * off[0] + ca.cos(thT) * off[1])
    qpos: list[Any] = [ca.SX(0.0)] * n_qpos
    (ix, sx), (iz, sz), (ip, sp) = base["x"], base["z"], base["pitch"]
    qpos[ix] = sx * (origin[0] - origin0[0])
    qpos[iz] = sz * (origin[1] - origin0[1])
    qpos[ip] = sp * thT
    leg_angles = ((th[2] - th[3], th[1] - th[2], th[0] - th[1]),  # stance: hip, knee, ankle (leg convention)
                  (th[4] - th[3], th[5] - th[4], th[6] - th[5]))  # swing
    for leg, angles in zip(legs, leg_angles, strict=True):
        for (i, sign), angle in zip(leg, angles, strict=True):
            qpos[i] = sign * angle
    qp = ca.vertcat(*qpos)
    J = ca.jacobian(qp, qf)
    sole = ca.horzcat(*[pts[n] for n in SOLE_POINTS])
    return MjcfMap(
        qpos=ca.Function("qpos", [qf], [qp]), jacobian=ca.Function("J", [qf], [J]),
        jdot_dq=ca.Function("Jdot_dq", [qf, dqf], [ca.jtimes(J @ dqf, qf, dqf)]),
        points=ca.Function("sole_points", [qf], [sole]),
        points_jacobian=ca.Function("sole_jacobian", [qf], [ca.jacobian(ca.vec(sole), qf)]))


def mjcf_map(model: Any, params: BipedParams, legs: LegMap) -> MjcfMap:
    """The coordinate map of an MJCF with a planar root (slide x, slide z, hinge y at the torso's origin)."""
    import mujoco

    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    root_body = legs.root + 1  # links are bodies 1..nbody-1
    origin0 = np.array([data.xpos[root_body][0], data.xpos[root_body][2]])
    hip_joint = next(j for j in range(model.njnt) if model.jnt_bodyid[j] == legs.legs[0][0] + 1)
    hip0 = np.array([data.xanchor[hip_joint][0], data.xanchor[hip_joint][2]])
    base: dict[str, tuple[int, float]] = {}
    for j in (j for j in range(model.njnt) if model.jnt_bodyid[j] == root_body):
        axis = model.jnt_axis[j]
        adr = int(model.jnt_qposadr[j])
        if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE and abs(axis[1]) < TOLERANCE \
                and (abs(abs(axis[0]) - 1) < TOLERANCE or abs(abs(axis[2]) - 1) < TOLERANCE):
            kind = "x" if abs(axis[0]) > 0.5 else "z"
            base[kind] = (adr, float(axis[0] if kind == "x" else axis[2]))
        elif model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE and abs(abs(axis[1]) - 1) < TOLERANCE and \
                np.allclose(data.xanchor[j], data.xpos[root_body], atol=TOLERANCE):
            base["pitch"] = (adr, -float(axis[1]))
        else:
            raise RobotDescriptionError(f"root joint {model.joint(j).name!r} is not a planar base joint (rule for the "
                                        "check and the replay: slide x, slide z and hinge y at the torso's origin)")
    if set(base) != {"x", "z", "pitch"} or len(base) != sum(1 for j in range(model.njnt)
                                                           if model.jnt_bodyid[j] == root_body):
        raise RobotDescriptionError(f"the root body {model.body(root_body).name!r} has base joints {sorted(base)}; "
                                    "the check and the replay need a planar base: slide x, slide z, hinge y")
    leg_q = []
    for leg in legs.legs:
        entries = []
        for body in leg:
            j = next(j for j in range(model.njnt) if model.jnt_bodyid[j] == body + 1)
            entries.append((int(model.jnt_qposadr[j]), -float(model.jnt_axis[j][1])))
        leg_q.append(tuple(entries))
    return planar_map(params, model.nq, origin0, hip0, base, tuple(leg_q))


def _body_points(model: Any, legs: LegMap, params: BipedParams) -> list[tuple[int, np.ndarray]]:
    """(body, point in the body frame) of the heel and toe of both soles, from the zero pose."""
    import mujoco

    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    out = []
    for leg in legs.legs:  # stance first
        foot = leg[2] + 1
        ankle = data.xanchor[next(j for j in range(model.njnt) if model.jnt_bodyid[j] == foot)]
        for dx in (-params.heel_distance, params.toe_distance):
            world = np.array([ankle[0] + dx, data.xpos[foot][1], ankle[2] - params.ankle_height])
            R = data.xmat[foot].reshape(3, 3)
            out.append((foot, R.T @ (world - data.xpos[foot])))
    return out


def _rel(got: np.ndarray, ref: np.ndarray) -> float:
    return float(np.max(np.abs(got - ref)) / max(float(np.max(np.abs(ref))), 1e-12))


def check_robot(path: str | Path, *, samples: int = 100, seed: int = 0) -> CheckReport:
    """Compare the model imported from the MJCF at ``path`` with MuJoCo on that file (see the module docstring)."""

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".urdf":
        return _check_urdf(path, samples, seed)
    if suffix not in (".xml", ".mjcf"):
        raise InvalidInputError(f"gaitlib robot check compares an MJCF with MuJoCo or a URDF with Pinocchio; got "
                                f"{path.name!r}")
    model = load_mjcf(path)
    params, legs = from_mjcf_model(model, path.stem)
    return _check(model, params, legs, samples, seed, str(path))


def _check_urdf(path: Path, samples: int, seed: int) -> CheckReport:
    """The URDF's model in Pinocchio (a planar base PX, PZ, RY at the base link) against the import."""
    import pinocchio as pin

    from .urdf import from_urdf_robot, load_urdf

    robot = load_urdf(path)
    params, legs = from_urdf_robot(robot, mu=1.0, g=9.81, name=path.stem)
    root = pin.JointModelComposite()
    for j in (pin.JointModelPX(), pin.JointModelPZ(), pin.JointModelRY()):
        root.addJoint(j)
    model = pin.buildModelFromUrdf(str(path), root)
    model.gravity.linear[:] = (0.0, 0.0, -params.g)
    data = model.createData()
    names = list(robot.link_map)
    joint_of = {j.child: j for j in robot.joint_map.values()}
    leg_q: list[tuple[tuple[int, float], ...]] = []
    for leg in legs.legs:
        entries: list[tuple[int, float]] = []
        for i in leg:
            j = joint_of[names[i]]
            axis = np.asarray(j.axis, dtype=float)
            entries.append((model.joints[model.getJointId(j.name)].idx_q, -float(axis[1])))
        leg_q.append(tuple(entries))
    hip_T = robot.get_transform(frame_to=names[legs.legs[0][0]], frame_from=robot.base_link)
    cmap = planar_map(params, model.nq, np.zeros(2), np.array([hip_T[0, 3], hip_T[2, 3]]),
                      {"x": (0, 1.0), "z": (1, 1.0), "pitch": (2, -1.0)}, tuple(leg_q))
    # the soles' heel and toe as frames on the ankle joints (a URDF link's frame is its joint's frame)
    frames: list[int] = []
    for leg in legs.legs:
        foot = names[leg[2]]
        T = robot.get_transform(frame_to=foot, frame_from=robot.base_link)
        jid = model.getJointId(joint_of[foot].name)
        ankle = T[:3, 3]
        for dx in (-params.heel_distance, params.toe_distance):
            world = np.array([ankle[0] + dx, ankle[1], ankle[2] - params.ankle_height])
            local = T[:3, :3].T @ (world - ankle)
            frames.append(model.addFrame(pin.Frame(f"sole_{len(frames)}", jid, 0, pin.SE3(np.eye(3), local),
                                                   pin.FrameType.OP_FRAME)))
    data = model.createData()
    damping = np.zeros(model.nv)
    for joints in leg_q:
        for (iq, _), kind in zip(joints, ("hip", "knee", "ankle"), strict=True):
            damping[iq] = getattr(params, f"{kind}_damping")  # idx_v == idx_q for revolute joints
    M_fb, h_fb = _ours(params)
    rng = np.random.default_rng(seed)
    nqf = params.nq + 3
    err = {"mass matrix": 0.0, "bias forces": 0.0, "sole positions": 0.0, "contact Jacobian": 0.0}
    for _ in range(samples):
        qf = np.concatenate([rng.uniform(-0.5, 0.5, 2), rng.uniform(-0.3, 0.3, 1), rng.uniform(-0.6, 0.6, params.nq)])
        dqf = rng.normal(0.0, 1.0, nqf)
        q = np.array(cmap.qpos(qf)).ravel()
        J = np.array(cmap.jacobian(qf))
        v = J @ dqf
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        a_bias = np.array(cmap.jdot_dq(qf, dqf)).ravel()
        tau = pin.rnea(model, data, q, v, a_bias) + damping * v  # Pinocchio has no joint damping: the URDF's
        err["mass matrix"] = max(err["mass matrix"], _rel(np.array(M_fb(qf)), J.T @ M @ J))
        err["bias forces"] = max(err["bias forces"], _rel(np.array(h_fb(qf, dqf)).ravel(), J.T @ tau))
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        pin.computeJointJacobians(model, data, q)
        ref_pts = np.array([data.oMf[f].translation[[0, 2]] for f in frames]).T
        ref_jac = np.vstack([pin.getFrameJacobian(model, data, f, pin.LOCAL_WORLD_ALIGNED)[[0, 2]] @ J
                             for f in frames])
        err["sole positions"] = max(err["sole positions"], _rel(np.array(cmap.points(qf)), ref_pts))
        err["contact Jacobian"] = max(err["contact Jacobian"], _rel(np.array(cmap.points_jacobian(qf)), ref_jac))
    return CheckReport(source=str(path), samples=samples, errors=err)


@functools.lru_cache(maxsize=4)
def _ours(params: BipedParams) -> tuple[ca.Function, ca.Function]:
    m = symbolic_model(params)
    return m.M_fb, m.h_fb


def _check(model: Any, params: BipedParams, legs: LegMap, samples: int, seed: int, source: str) -> CheckReport:
    import mujoco

    cmap = mjcf_map(model, params, legs)
    M_fb, h_fb = _ours(params)
    body_points = _body_points(model, legs, params)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(seed)
    nqf = params.nq + 3
    err = {"mass matrix": 0.0, "bias forces": 0.0, "sole positions": 0.0, "contact Jacobian": 0.0}
    M_mj = np.zeros((model.nv, model.nv))
    jacp = np.zeros((3, model.nv))
    for _ in range(samples):
        qf = np.concatenate([rng.uniform(-0.5, 0.5, 2), rng.uniform(-0.3, 0.3, 1), rng.uniform(-0.6, 0.6, params.nq)])
        dqf = rng.normal(0.0, 1.0, nqf)
        data.qpos[:] = np.array(cmap.qpos(qf)).ravel()
        J = np.array(cmap.jacobian(qf))
        data.qvel[:] = J @ dqf
        mujoco.mj_forward(model, data)
        if hasattr(data, "qM"):  # MuJoCo 3 takes (m, out, d.qM), MuJoCo 4 (m, d, out)
            mujoco.mj_fullM(model, M_mj, data.qM)
        else:
            mujoco.mj_fullM(model, data, M_mj)
        M_ref = J.T @ M_mj @ J
        h_ref = J.T @ (M_mj @ np.array(cmap.jdot_dq(qf, dqf)).ravel() + data.qfrc_bias - data.qfrc_passive)
        err["mass matrix"] = max(err["mass matrix"], _rel(np.array(M_fb(qf)), M_ref))
        err["bias forces"] = max(err["bias forces"], _rel(np.array(h_fb(qf, dqf)).ravel(), h_ref))
        pts = np.array(cmap.points(qf))
        jac = np.array(cmap.points_jacobian(qf))
        ref_pts = np.empty((2, len(body_points)))
        ref_jac = np.empty((2 * len(body_points), nqf))
        for k, (body, local) in enumerate(body_points):
            world = data.xpos[body] + data.xmat[body].reshape(3, 3) @ local
            ref_pts[:, k] = world[[0, 2]]
            mujoco.mj_jac(model, data, jacp, None, world, body)
            ref_jac[2 * k:2 * k + 2] = jacp[[0, 2]] @ J
        # the contact sits on the floor in the stance frame; compare positions relative to the stance sole
        err["sole positions"] = max(err["sole positions"], _rel(pts, ref_pts))
        err["contact Jacobian"] = max(err["contact Jacobian"], _rel(jac, ref_jac))
    return CheckReport(source=source, samples=samples, errors=err)


def report_json(report: CheckReport) -> str:
    return json.dumps({"source": report.source, "samples": report.samples, "errors": report.errors,
                       "tolerance": report.tolerance, "passed": report.passed}, indent=2)
