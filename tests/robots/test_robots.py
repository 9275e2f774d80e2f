"""Robots in: the dm_control walker imported from its own MJCF and checked against MuJoCo, MJCF round trips, named
refusals of descriptions that are not planar bipeds with feet, and the generalised model's invariants."""

from __future__ import annotations

import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from gaitlib import BipedParams, InvalidInputError
from gaitlib.dynamics.impact import relabel_matrix
from gaitlib.dynamics.model import symbolic_model
from gaitlib.hzd.outputs import actual_outputs_matrix
from gaitlib.robots import RobotDescriptionError, check_robot, from_mjcf, to_mjcf, walker_xml
from gaitlib.robots.commands import EXIT_OK, EXIT_USAGE

pytest.importorskip("dm_control")

WALKER = Path(walker_xml())
ROUND_TRIP_TOL = 1e-12


@pytest.fixture(scope="module")
def walker() -> BipedParams:
    return from_mjcf(WALKER)


def test_walker_imports_with_the_numbers_of_walker_xml(walker: BipedParams) -> None:
    assert walker.has_torso and walker.nq == 6 and walker.n_outputs == 5
    assert walker.thigh_length == pytest.approx(0.45, abs=1e-12)
    assert walker.shin_length == pytest.approx(0.50, abs=1e-12)
    assert walker.foot_length == pytest.approx(0.20, abs=1e-12)
    assert walker.heel_distance == pytest.approx(0.04, abs=1e-12)  # the ankle 0.04 m from the heel end
    assert walker.ankle_height == pytest.approx(0.05, abs=1e-12)  # the capsule's radius below its axis
    assert walker.torso_length == pytest.approx(0.60, abs=1e-12)
    assert walker.torso_com_from_hip == pytest.approx(0.30, abs=1e-12)
    assert (walker.hip_torque_limit, walker.knee_torque_limit, walker.ankle_torque_limit) == (100.0, 50.0, 20.0)
    assert walker.joint_values("damping") == (0.1,) * 6 and walker.joint_values("armature") == (0.01,) * 6
    assert walker.knee_range == pytest.approx((-math.radians(150), 0.0))
    assert walker.mu == pytest.approx(0.7)
    assert 28.0 < walker.total_mass < 29.0  # density 1000 on the capsules


def test_walker_model_matches_mujoco_on_walker_xml() -> None:
    report = check_robot(WALKER, samples=20)
    assert report.passed, report.table()
    assert set(report.errors) == {"mass matrix", "bias forces", "sole positions", "contact Jacobian"}
    assert max(report.errors.values()) < 1e-12


def test_mjcf_round_trip_is_exact(walker: BipedParams, tmp_path: Path) -> None:
    path = tmp_path / "walker_out.xml"
    path.write_text(to_mjcf(walker))
    back = from_mjcf(path, name=walker.name)
    a, b = walker.to_dict(), back.to_dict()
    assert a.keys() == b.keys()
    for key, value in a.items():
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            assert abs(b[key] - value) <= ROUND_TRIP_TOL * max(1.0, abs(value)), key
        elif isinstance(value, list):
            np.testing.assert_allclose(b[key], value, rtol=0, atol=ROUND_TRIP_TOL)
        else:
            assert b[key] == value, key
    assert check_robot(path, samples=5).passed


def _edited(tmp_path: Path, *edits: tuple[str, str]) -> Path:
    """walker.xml with ``edits`` (pattern, replacement), beside a copy of its includes."""
    shutil.copytree(WALKER.parent / "common", tmp_path / "common", dirs_exist_ok=True)
    text = WALKER.read_text()
    for pattern, replacement in edits:
        text, n = re.subn(pattern, replacement, text, count=1, flags=re.S)
        assert n == 1, pattern
    out = tmp_path / "walker_edited.xml"
    out.write_text(text)
    return out


@pytest.mark.parametrize(("pattern", "replacement", "message"), [
    (r'<joint name="right_knee" pos="0 0 0.25" range="-150 0"/>',
     '<joint name="right_knee" pos="0 0 0.25" range="-150 0" axis="0.3 -1 0"/>', "joint 'right_knee' has axis"),
    ((r'<body name="right_foot".*?</body>', ""), (r'<motor name="right_ankle"[^>]*>', ""),
     "'right_leg' has a missing foot"),
    (r'<geom name="left_leg" size="0.04 0.25"/>', '<geom name="left_leg" size="0.045 0.25"/>',
     "differ in shin_mass"),
    (r'</worldbody>', '</worldbody><equality><connect body1="right_foot" body2="left_foot" anchor="0 0 0"/></equality>',
     "closed loop"),
], ids=["axis off the plane", "missing foot", "legs differ", "closed loop"])
def test_description_that_is_not_a_planar_biped_is_refused_by_name(tmp_path: Path, pattern: object,
                                                                    replacement: object, message: str) -> None:
    edits = (pattern, replacement) if isinstance(pattern, tuple) else ((pattern, replacement),)
    with pytest.raises(RobotDescriptionError, match=re.escape(message)):
        from_mjcf(_edited(tmp_path, *edits))


def test_body_without_inertia_is_refused_by_name(tmp_path: Path) -> None:
    path = _edited(tmp_path, (r'<geom name="right_foot" zaxis="1 0 0" size="0.05 0.1"/>',
                              '<geom name="right_foot" zaxis="1 0 0" size="0.05 0.1" mass="0"/>'))
    with pytest.raises(RobotDescriptionError, match="right_foot"):
        from_mjcf(path)


def test_robot_command_imports_checks_and_refuses(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from gaitlib.__main__ import main

    out = tmp_path / "walker.json"
    assert main(["robot", "import", str(WALKER), "--out", str(out)]) == EXIT_OK
    assert BipedParams.from_file(out) == from_mjcf(WALKER)
    assert main(["robot", "check", str(WALKER), "--samples", "3"]) == EXIT_OK
    assert "mass matrix" in capsys.readouterr().out
    assert main(["robot", "import", str(tmp_path / "robot.txt"), "--out", str(out)]) == EXIT_USAGE


def test_default_robot_dict_is_the_one_written_before_general_robots() -> None:
    """Library keys and verdict digests hash this dict: the default robot's must not move."""
    assert sorted(BipedParams().to_dict()) == sorted([
        "foot_length", "ankle_height", "foot_mass", "foot_com_height", "shin_length", "shin_mass",
        "shin_com_from_knee", "thigh_length", "thigh_mass", "thigh_com_from_hip", "pelvis_mass", "g", "mu",
        "foot_inertia", "shin_inertia", "thigh_inertia", "name"])


def test_relabelling_of_a_robot_with_a_torso_is_an_involution_that_keeps_the_outputs_consistent(
        walker: BipedParams) -> None:
    R = relabel_matrix(walker.nq)
    np.testing.assert_array_equal(R @ R, np.eye(walker.nq))
    # the absolute angles of the torso and of the swing foot after the swap are those of the torso and of the old
    # stance foot (th0 = 0): ya(R q) reads the same links
    q = np.random.default_rng(3).normal(0.0, 0.3, size=walker.nq)
    q[-1] -= q.sum()  # the swing foot lands flat: th6 = q1 + ... + q6 = 0
    H = actual_outputs_matrix(walker.nq)
    assert (H @ (R @ q))[0] == pytest.approx(0.0, abs=1e-15)  # the new swing foot is the old stance foot, flat
    assert (H @ (R @ q))[2] == pytest.approx((H @ q)[2], abs=1e-15)  # the torso keeps its pitch


def test_damping_and_armature_enter_the_pinned_dynamics(walker: BipedParams) -> None:
    rng = np.random.default_rng(0)
    q, dq = rng.normal(0, 0.3, walker.nq), rng.normal(0, 1.0, walker.nq)
    bare = BipedParams(**{**walker.to_dict(), "hip_damping": 0.0, "knee_damping": 0.0, "ankle_damping": 0.0,
                          "hip_armature": 0.0, "knee_armature": 0.0, "ankle_armature": 0.0,
                          "hip_range": tuple(walker.hip_range), "knee_range": tuple(walker.knee_range),
                          "ankle_range": tuple(walker.ankle_range)})
    m, m0 = symbolic_model(walker), symbolic_model(bare)
    np.testing.assert_allclose(np.array(m.M(q)) - np.array(m0.M(q)), 0.01 * np.eye(walker.nq), atol=1e-14)
    np.testing.assert_allclose(np.array(m.h(q, dq)).ravel() - np.array(m0.h(q, dq)).ravel(), 0.1 * dq, atol=1e-12)
    # neither changes the ground wrench's rows at rest on the floor (they act between links)
    ddq = rng.normal(size=walker.nq)
    lam, lam0 = np.array(m.contact_wrench(q, dq, ddq)), np.array(m0.contact_wrench(q, dq, ddq))
    np.testing.assert_allclose(lam, lam0, atol=1e-10)


@pytest.mark.slow
def test_walker_gait_is_found_within_its_torque_limits_and_joint_ranges(walker: BipedParams) -> None:
    """(26) for the walker at 0.4 m/s from one cold start: found on the fine grid, every torque within its
    limit and every joint inside its range there (the one judge; the Bezier joints' ranges certified for every
    tau), and its torques are the pinned model's inverse dynamics."""
    from gaitlib.constraints import constraint_functions
    from gaitlib.optimization.gait import GaitProblem, initial_guess

    problem = GaitProblem(walker)
    sol = problem.solve_from(0.4, initial_guess(walker, 0.4, step_length=0.3))
    assert sol.found, sol.reason
    assert sol.alpha.shape == (5, 7)
    names = constraint_functions(symbolic_model(walker)).path_names
    assert sol.orbit is not None
    margins = sol.orbit.path_margins
    limit_rows = [n for n in names if n.startswith(("torque_", "range_"))]
    assert len(limit_rows) == 24 and all(margins[n] >= -1e-6 for n in limit_rows), margins


@pytest.mark.slow
def test_walker_gait_walks_on_walker_xml_itself(walker: BipedParams) -> None:
    """The (26) gait at 0.4 m/s replayed in MuJoCo on walker.xml as it is (its capsule feet, soft contacts,
    damping, armature, 2.5 ms time step and motor limits): every step completes without a fall and lasts what the
    model predicts; the fidelity figures (effort, post-impact speed) are what docs/robots.md reports."""
    from gaitlib.mujoco import replay_mjcf
    from gaitlib.optimization.gait import GaitProblem, initial_guess

    sol = GaitProblem(walker).solve_from(0.4, initial_guess(walker, 0.4, step_length=0.3))
    run = replay_mjcf(sol, WALKER, steps=6)
    v = run.verdict
    assert run.timestep == 0.0025 and not v.fell and v.steps_completed == 6, v.summary()
    assert max(abs(s.duration / s.duration_predicted - 1.0) for s in v.completed) < 0.01
    assert run.max_torque_ratio_after_landing <= 1.0  # the motors' limits bind only inside the landing windows
    with pytest.raises(InvalidInputError, match="not for the robot of"):
        replay_mjcf(sol, _edited_walker_other_mass(), steps=3)


def _edited_walker_other_mass() -> Path:
    import tempfile

    tmp = Path(tempfile.mkdtemp())
    shutil.copytree(WALKER.parent / "common", tmp / "common")
    out = tmp / "heavier.xml"
    out.write_text(WALKER.read_text().replace('<geom name="torso" size="0.07 0.3"/>',
                                              '<geom name="torso" size="0.08 0.3"/>'))
    return out


def test_urdf_round_trip_is_exact_and_matches_pinocchio(walker: BipedParams, tmp_path: Path) -> None:
    from gaitlib.robots import from_urdf, to_urdf

    path = tmp_path / "walker.urdf"
    path.write_text(to_urdf(walker))
    back = from_urdf(path, mu=walker.mu, name=walker.name, armature={"hip": 0.01, "knee": 0.01, "ankle": 0.01})
    a, b = walker.to_dict(), back.to_dict()
    assert a.keys() == b.keys()
    for key, value in a.items():
        if isinstance(value, float):
            assert abs(b[key] - value) <= ROUND_TRIP_TOL * max(1.0, abs(value)), key
        elif isinstance(value, list):
            np.testing.assert_allclose(b[key], value, rtol=0, atol=ROUND_TRIP_TOL)
        else:
            assert b[key] == value, key
    report = check_robot(path, samples=10)  # against Pinocchio on the URDF
    assert report.passed and max(report.errors.values()) < 1e-12, report.table()


def test_urdf_without_friction_or_with_an_axis_off_the_plane_is_refused(walker: BipedParams, tmp_path: Path) -> None:
    from gaitlib.robots import load_robot, to_urdf

    path = tmp_path / "walker.urdf"
    text = to_urdf(walker)
    path.write_text(text)
    with pytest.raises(InvalidInputError, match="friction coefficient: pass mu"):
        load_robot(path)
    path.write_text(text.replace('<axis xyz="0 -1 0"/>', '<axis xyz="0.2 -1 0"/>', 1))
    with pytest.raises(RobotDescriptionError, match="joint 'right_hip' has axis"):
        load_robot(path, mu=0.7)
