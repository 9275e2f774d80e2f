"""The controller exported as C99 (gaitlib export controller), compiled with gcc: its torques are Python's to 1e-10
along MuJoCo replays and model walks of plans (default robot and the dm_control walker), a MuJoCo replay driven by
the compiled library through ctypes gives Python's verdict, plans are read from files or compiled in, and plans of
another robot or malformed files are refused."""

from __future__ import annotations

import ctypes
import dataclasses
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
from _model_walk import DT, walk

from gaitlib import BipedParams, InvalidInputError, Planner, open_default_library, ramp_plan
from gaitlib.__main__ import main
from gaitlib.control import PlanController
from gaitlib.control.compiled import CHECK_TOLERANCE, CompiledController, build, check_export
from gaitlib.control.export import export_controller, plan_text, robot_digest
from gaitlib.mujoco import replay, replay_mjcf
from gaitlib.robots import from_mjcf, walker_xml
from gaitlib.runs import predictions_of

VERDICT_REL = 1e-6  # [-] verdict figures of the C-driven replay against Python's (torques differ by ~1e-13)


@pytest.fixture(scope="module")
def plan():
    lib = open_default_library()
    return Planner(lib).plan(0.20, 0.25, method="same_surface")


@pytest.fixture(scope="module")
def exported(tmp_path_factory) -> Path:
    """The default robot's controller, plans read at run time, compiled once for the module."""
    out = tmp_path_factory.mktemp("phzd_default")
    export_controller(BipedParams(), out)
    return build(out)


@pytest.fixture(scope="module")
def exported_with_plan(tmp_path_factory, plan) -> Path:
    out = tmp_path_factory.mktemp("phzd_default_plan")
    export_controller(BipedParams(), out, plan=plan)
    return build(out)


def test_export_is_c99_with_libm_only_and_builds_warning_free(exported):
    directory = exported.parent
    names = {p.name for p in directory.iterdir()}
    assert {"phzd.h", "phzd.c", "phzd_model.c", "phzd_model.h", "phzd_plan_data.c", "main.c", "Makefile",
            "libphzd.a", "libphzd.so", "phzd_example"} <= names
    for source in ("phzd.c", "phzd_model.c", "phzd_plan_data.c"):  # strict C99, every warning an error
        subprocess.run(["gcc", "-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-Wno-unused-parameter",
                        "-fsyntax-only", str(directory / source)], check=True, cwd=directory)
    needed = subprocess.run(["objdump", "-p", str(exported)], capture_output=True, text=True, check=True).stdout
    libs = {line.split()[-1] for line in needed.splitlines() if line.strip().startswith("NEEDED")}
    assert libs <= {"libm.so.6", "libc.so.6"}, libs


def test_c_torques_are_pythons_along_a_mujoco_replay(exported, plan):
    report = check_export(exported.parent, plan)
    assert report.samples > 1000 and report.step_mismatches == 0
    assert report.max_torque_error <= CHECK_TOLERANCE, report.table()
    assert report.max_phase_error <= CHECK_TOLERANCE and report.max_speed_error <= CHECK_TOLERANCE
    assert report.passed and report.steps_walked == len(plan.steps) + 1


class _Pair:
    """Python's and C's ``torques`` on the same measured states, with the guard or the contact flag."""

    def __init__(self, python, c):
        self.python, self.c, self.max_error, self.calls = python, c, 0.0, 0

    def torques(self, q, dq, contact=None):
        u, uc = self.python.torques(q, dq, contact), self.c.torques(q, dq, contact)
        assert self.c.step == self.python.step
        self.max_error, self.calls = max(self.max_error, float(np.max(np.abs(u - uc)))), self.calls + 1
        return u

    @property
    def step(self):
        return self.python.step

    @property
    def tau(self):
        return self.python.tau


@pytest.mark.parametrize("sensor", [False, True], ids=["guard", "contact_flag"])
def test_c_switches_steps_as_python_on_a_model_walk(exported, plan, sensor):
    pair = _Pair(PlanController(plan, dt=DT), CompiledController(exported, plan, dt=DT))
    ended = walk(plan, pair, 3, sensor=sensor)  # two touch-downs
    assert [k for k, _ in ended] == [0, 1]
    assert pair.calls > 1000 and pair.max_error <= CHECK_TOLERANCE
    assert pair.c.state.step == pair.python.state.step and pair.c.state.role == pair.python.state.role
    np.testing.assert_allclose(pair.c.state.y2, pair.python.state.y2, rtol=0, atol=CHECK_TOLERANCE)


def _same_verdict(got, want):
    assert (got.passed, got.fell, got.steps_completed, got.failures()) == (
        want.passed, want.fell, want.steps_completed, want.failures())
    for a, b in zip(got.steps, want.steps, strict=True):
        assert a.duration == pytest.approx(b.duration, rel=VERDICT_REL)
        assert a.effort == pytest.approx(b.effort, rel=VERDICT_REL)
        assert a.z2_minus == pytest.approx(b.z2_minus, rel=VERDICT_REL)


def test_mujoco_replay_driven_by_the_compiled_library_has_pythons_verdict(exported, plan):
    steps = len(plan.steps) + 1
    c = replay(plan, steps, controller=lambda p, dt: CompiledController(exported, p, dt=dt))
    py = replay(plan, steps)
    assert py.verdict.passed
    _same_verdict(c.verdict, py.verdict)
    np.testing.assert_allclose(c.u[:200], py.u[:200], rtol=0, atol=CHECK_TOLERANCE)  # before chaos can grow


def test_compiled_in_plan_runs_as_the_plan_file(exported, exported_with_plan, plan):
    builtin = CompiledController(exported_with_plan, None, dt=DT)
    filed = CompiledController(exported, plan, dt=DT)
    python = PlanController(plan, dt=DT)
    with pytest.raises(InvalidInputError, match="no plan compiled in"):
        CompiledController(exported, None, dt=DT)
    rng = np.random.default_rng(0)
    _, _, q0, dq0 = predictions_of(plan, len(plan.steps))
    for _ in range(50):
        q, dq = q0 + 0.01 * rng.normal(size=q0.size), dq0 + 0.1 * rng.normal(size=q0.size)
        u, ub, uf = (c.torques(q, dq, contact=False) for c in (python, builtin, filed))
        np.testing.assert_array_equal(ub, uf)  # the same numbers, compiled in or read from the file
        np.testing.assert_allclose(uf, u, rtol=0, atol=CHECK_TOLERANCE)


def test_plan_file_of_another_robot_or_malformed_is_refused_by_the_c_code(exported, plan, tmp_path):
    lib = ctypes.CDLL(str(exported))
    lib.phzd_plan_load.argtypes, lib.phzd_plan_load.restype = [ctypes.c_char_p, ctypes.c_void_p], ctypes.c_int
    lib.phzd_plan_size.restype = ctypes.c_size_t
    buf = ctypes.create_string_buffer(lib.phzd_plan_size())
    text = plan_text(plan)
    other = dataclasses.replace(BipedParams(), foot_length=0.24, name="other")
    cases = {"other_robot": (text.replace(robot_digest(BipedParams()), robot_digest(other)), -4),
             "truncated": (text[: len(text) // 2], -3), "not_a_plan": ("hello 1 2 3\n", -3), "good": (text, 0)}
    for name, (body, code) in cases.items():
        path = tmp_path / f"{name}.txt"
        path.write_text(body)
        assert lib.phzd_plan_load(str(path).encode(), buf) == code, name
    assert lib.phzd_plan_load(str(tmp_path / "missing.txt").encode(), buf) == -2
    with pytest.raises(InvalidInputError, match="not for the robot"):
        CompiledController(exported, dataclasses.replace(plan, params=other), dt=DT)


def test_cli_exports_checks_and_refuses_a_robot_it_cannot_read(plan, tmp_path, capsys):
    plan_json, robot = tmp_path / "plan.json", tmp_path / "robot.json"
    plan_json.write_text(plan.to_json())
    BipedParams().to_file(robot)
    out = tmp_path / "phzd"
    assert main(["export", "controller", "--robot", str(robot), "--out", str(out), "--plan", str(plan_json)]) == 0
    assert main(["export", "plan", str(plan_json), "--out", str(tmp_path / "plan.txt")]) == 0
    assert (tmp_path / "plan.txt").read_text() == plan_text(plan)
    assert main(["export", "check", str(out), "--plan", str(plan_json), "--steps", str(len(plan.steps))]) == 0
    assert "C against Python: passed" in capsys.readouterr().out
    run = subprocess.run([str(out / "phzd_example"), str(tmp_path / "plan.txt")], capture_output=True, text=True,
                         check=True)
    assert "u [N m]:" in run.stdout
    assert main(["export", "controller", "--robot", str(tmp_path / "none.json"), "--out", str(out)]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["export", "controller", "--robot", str(plan_json), "--out", str(out)]) == 2  # a plan, not a robot


# ------------------------------------------------------------------------------------------------- walker
@pytest.fixture(scope="module")
def walker_plan():
    """The walker's (26) gait at 0.4 m/s (one cold solve) and a two-step ramp to 0.42 m/s on its surface."""
    from gaitlib.optimization.gait import GaitProblem, initial_guess

    walker = from_mjcf(walker_xml())
    sol = GaitProblem(walker).solve_from(0.4, initial_guess(walker, 0.4, step_length=0.3))
    assert sol.found, sol.reason
    return ramp_plan(sol, 0.4, 0.42, steps=2)


@pytest.mark.slow
def test_walker_c_torques_are_pythons_on_walker_xml_with_the_same_verdict(walker_plan, tmp_path):
    lib = build(export_controller(walker_xml(), tmp_path / "phzd_walker").directory)
    report = check_export(lib.parent, walker_plan, mjcf=walker_xml())
    assert report.samples > 1000 and report.step_mismatches == 0
    assert report.max_torque_error <= CHECK_TOLERANCE, report.table()
    steps = len(walker_plan.steps) + 1
    c = replay_mjcf(walker_plan, walker_xml(), steps, controller=lambda p, dt: CompiledController(lib, p, dt=dt))
    py = replay_mjcf(walker_plan, walker_xml(), steps)
    _same_verdict(c.verdict, py.verdict)
    assert c.torque_limited == py.torque_limited and math.isclose(c.max_torque_ratio, py.max_torque_ratio,
                                                                  rel_tol=VERDICT_REL)
    pair = _Pair(PlanController(walker_plan, dt=DT), CompiledController(lib, walker_plan, dt=DT))
    ended = walk(walker_plan, pair, len(walker_plan.steps), sensor=False)
    assert len(ended) == len(walker_plan.steps) - 1 and pair.max_error <= CHECK_TOLERANCE
    assert len(pair.python.state.y2) == 5  # the walker's five outputs (torso pitch among them)
