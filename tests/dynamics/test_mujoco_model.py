"""The MJCF of gaitlib.mujoco against the model: MuJoCo's dynamics and kinematics are gaitlib's (D1)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from _pinocchio_model import OTHER_PARAMS

from gaitlib import Biped, BipedParams, symbolic_model
from gaitlib.mujoco import build_model, reroot
from gaitlib.mujoco.mjcf import SITE_NAMES

SEED = 20240612
N_STATES = 12
DYN_TOL = 1e-9  # MuJoCo vs gaitlib mass matrix and bias forces, absolute (observed ~6e-14)
KIN_TOL = 1e-12  # [m] site positions vs gaitlib's named points
REROOT_TOL = 1e-12  # [m], [m/s], [J] the physical state before and after re-rooting

PARAM_SETS = [BipedParams(), OTHER_PARAMS]
PARAM_IDS = ["default", "other"]


def _full_mass_matrix(m: mujoco.MjModel, d: mujoco.MjData, out: np.ndarray) -> None:
    """Dense M; MuJoCo 4 takes (m, d, out), MuJoCo 3 (m, out, d.qM)."""
    if hasattr(d, "qM"):
        mujoco.mj_fullM(m, out, d.qM)
    else:
        mujoco.mj_fullM(m, d, out)


def _random_floating_state(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    qf = np.concatenate([rng.uniform(-1.0, 1.0, 2), rng.uniform(-0.6, 0.6, 6)])
    return qf, rng.uniform(-2.0, 2.0, 8)


# --------------------------------------------------------------------------------------------------- MJCF
@pytest.mark.parametrize("params", PARAM_SETS, ids=PARAM_IDS)
def test_mujoco_mass_matrix_and_bias_forces_equal_the_model(params):
    """MuJoCo's CRBA and RNE on the MJCF give gaitlib's floating-base M (D1) and C dq + G at random states."""
    m = build_model(params)
    d = mujoco.MjData(m)
    sym = symbolic_model(params)
    rng = np.random.default_rng(SEED)
    M = np.zeros((m.nv, m.nv))
    for _ in range(N_STATES):
        qf, dqf = _random_floating_state(rng)
        d.qpos[:], d.qvel[:] = qf, dqf
        mujoco.mj_forward(m, d)
        _full_mass_matrix(m, d, M)
        np.testing.assert_allclose(M, np.array(sym.M_fb(qf)), rtol=0, atol=DYN_TOL)
        np.testing.assert_allclose(d.qfrc_bias, np.array(sym.h_fb(qf, dqf)).ravel(), rtol=0, atol=DYN_TOL)


@pytest.mark.parametrize("params", PARAM_SETS, ids=PARAM_IDS)
def test_mjcf_total_mass_is_the_robots(params):
    m = build_model(params)
    assert float(np.sum(m.body_mass)) == pytest.approx(params.total_mass, rel=0, abs=1e-12)


@pytest.mark.parametrize("params", PARAM_SETS, ids=PARAM_IDS)
def test_mjcf_sites_are_the_models_named_points(params):
    m = build_model(params)
    d = mujoco.MjData(m)
    biped = Biped(params)
    rng = np.random.default_rng(SEED)
    for _ in range(N_STATES):
        q = rng.uniform(-0.6, 0.6, 5)
        d.qpos[:] = np.concatenate([[0.0, 0.0, 0.0], q])
        mujoco.mj_kinematics(m, d)
        points = biped.points(q)
        for name in SITE_NAMES:
            if name == "stance_sole":
                continue
            np.testing.assert_allclose(d.site(name).xpos[[0, 2]], points[name], atol=KIN_TOL, err_msg=name)


def test_rerooting_keeps_the_physical_state():
    """Re-rooting at the swing foot moves no point and changes no velocity nor energy."""
    m = build_model()
    d = mujoco.MjData(m)
    rng = np.random.default_rng(SEED)
    qf, dqf = _random_floating_state(rng)
    d.qpos[:], d.qvel[:] = qf, dqf
    mujoco.mj_forward(m, d)
    before = {n: d.site(n).xpos.copy() for n in SITE_NAMES}
    vel = np.zeros(6)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, m.site("hip").id, vel, 0)
    hip_vel = vel[3:].copy()
    mujoco.mj_energyPos(m, d)
    mujoco.mj_energyVel(m, d)
    energy = d.energy.copy()
    reroot(m, d)
    swapped = {"stance": "swing", "swing": "stance"}
    for name, x in before.items():
        side, _, rest = name.partition("_")
        other = f"{swapped[side]}_{rest}" if side in swapped else name
        np.testing.assert_allclose(d.site(other).xpos, x, atol=REROOT_TOL, err_msg=name)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, m.site("hip").id, vel, 0)
    np.testing.assert_allclose(vel[3:], hip_vel, atol=REROOT_TOL)
    mujoco.mj_energyPos(m, d)
    mujoco.mj_energyVel(m, d)
    np.testing.assert_allclose(d.energy, energy, atol=REROOT_TOL)


