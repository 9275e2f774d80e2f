"""The exported C controller from Python: build it (make), run it through ctypes (:class:`CompiledController`, the
interface of :class:`~gaitlib.control.PlanController`), and check it against Python along a MuJoCo replay of a plan
(:func:`check_export`, ``gaitlib export check DIR --plan plan.json``).
"""

from __future__ import annotations

import ctypes
import math
import shutil
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InvalidInputError
from ..transitions.plans import TransitionPlan
from .controller import ControllerState, PlanController, plan_of
from .export import ROLE_CODES, plan_text, robot_digest

__all__ = ["CHECK_TOLERANCE", "ExportCheck", "build", "CompiledController", "Tandem", "check_export"]

#: The largest difference of a torque [N m] (and of tau, v_d, z2) between C and Python that `export check` accepts.
CHECK_TOLERANCE = 1e-10
_ROLES = {code: role for role, code in ROLE_CODES.items()}
_DOUBLE_P = ctypes.POINTER(ctypes.c_double)
_ERRORS = {-1: "non-finite torques", -2: "the file cannot be opened", -3: "not a plan file of this format",
           -4: "the plan is for another robot", -5: "out of memory", -6: "a bad argument"}


def build(directory: str | Path, *, make: str = "make") -> Path:
    """Compile the exported controller in ``directory`` with its Makefile; returns the path of libphzd.so.

    Raises:
        InvalidInputError: not an exported controller, make is missing, or the compilation fails (its output).
    """
    directory = Path(directory)
    if not (directory / "Makefile").is_file() or not (directory / "phzd.h").is_file():
        raise InvalidInputError(f"{directory} is not an exported controller (gaitlib export controller --out DIR)")
    if shutil.which(make) is None:
        raise InvalidInputError(f"{make!r} is not on PATH: the exported controller is built with make and a C99 "
                                "compiler (gcc or clang)")
    run = subprocess.run([make, "-C", str(directory)], capture_output=True, text=True, check=False)
    if run.returncode != 0:
        raise InvalidInputError(f"make in {directory} failed (exit {run.returncode}):\n{run.stdout}{run.stderr}")
    return directory / "libphzd.so"


def _load(path: Path) -> ctypes.CDLL:
    lib = ctypes.CDLL(str(path))
    p = ctypes.c_void_p
    sig = {"phzd_controller_size": ([], ctypes.c_size_t), "phzd_plan_size": ([], ctypes.c_size_t),
           "phzd_nq": ([], ctypes.c_int), "phzd_ny": ([], ctypes.c_int), "phzd_digest": ([], ctypes.c_char_p),
           "phzd_builtin_plan": ([], p), "phzd_plan_load": ([ctypes.c_char_p, p], ctypes.c_int),
           "phzd_plan_free": ([p], None), "phzd_init": ([p, p, ctypes.c_double], ctypes.c_int),
           "phzd_set_floor_tolerance": ([p, ctypes.c_double], None),
           "phzd_torques": ([p, _DOUBLE_P, _DOUBLE_P, ctypes.c_int, _DOUBLE_P], ctypes.c_int),
           "phzd_evaluate": ([p, _DOUBLE_P, _DOUBLE_P, _DOUBLE_P], ctypes.c_int),
           "phzd_touchdown": ([p, ctypes.c_int], ctypes.c_int), "phzd_state": ([p, _DOUBLE_P], None)}
    for name, (args, res) in sig.items():
        fn = getattr(lib, name)
        fn.argtypes, fn.restype = args, res
    return lib


class CompiledController:
    """The exported C controller (libphzd.so) behind :class:`~gaitlib.control.PlanController`'s interface.

    Args:
        library: path of libphzd.so (:func:`build`).
        plan: the plan to run (anything :class:`PlanController` takes), handed to the C code as the plan file of
            ``gaitlib export plan``; None: the plan compiled in (``--plan``).
        dt: the control period [s].
        floor_tolerance: the guard's swing-sole height at the floor [m]; None: the C default.

    Each call goes through ctypes (a few microseconds of call overhead on top of the C evaluation).
    """

    def __init__(self, library: str | Path, plan: Any = None, *, dt: float,
                 floor_tolerance: float | None = None) -> None:
        self._lib = lib = _load(Path(library))
        self.nq, self.ny = int(lib.phzd_nq()), int(lib.phzd_ny())
        self._plan_buf = ctypes.create_string_buffer(int(lib.phzd_plan_size()))
        self._owned = False
        if plan is None:
            plan_ptr = lib.phzd_builtin_plan()
            if not plan_ptr:
                raise InvalidInputError(f"{library} has no plan compiled in: pass the plan")
        else:
            plan = plan_of(plan)
            digest = lib.phzd_digest().decode()
            if robot_digest(plan.params) != digest:
                raise InvalidInputError(f"the plan is for robot {plan.params.name!r}, not for the robot {library} was "
                                        f"exported for (digest {digest})")
            with tempfile.TemporaryDirectory() as tmp:
                path = Path(tmp) / "plan.txt"
                path.write_text(plan_text(plan))
                rc = lib.phzd_plan_load(str(path).encode(), self._plan_buf)
            if rc != 0:
                raise InvalidInputError(f"the C code refused the plan file: {_ERRORS.get(rc, rc)}")
            self._owned = True
            plan_ptr = ctypes.addressof(self._plan_buf)
        self._c = ctypes.create_string_buffer(int(lib.phzd_controller_size()))
        if lib.phzd_init(self._c, plan_ptr, float(dt)) != 0:
            raise InvalidInputError(f"phzd_init refused dt = {dt!r} (a finite number > 0 [s])")
        if floor_tolerance is not None:
            lib.phzd_set_floor_tolerance(self._c, float(floor_tolerance))
        self._q, self._dq, self._u = np.zeros(self.nq), np.zeros(self.nq), np.zeros(self.nq)
        self._s = np.zeros(8 + 2 * self.ny)
        self._qp, self._dqp, self._up, self._sp = (a.ctypes.data_as(_DOUBLE_P) for a in
                                                   (self._q, self._dq, self._u, self._s))

    def __del__(self) -> None:
        if getattr(self, "_owned", False):
            self._lib.phzd_plan_free(self._plan_buf)

    def _refresh(self) -> None:
        self._lib.phzd_state(self._c, self._sp)

    def evaluate(self, q: Any, dq: Any) -> np.ndarray:
        """``phzd_evaluate``: (17) of the running step, no touch-down check; the array is overwritten by the next
        call."""
        self._q[:], self._dq[:] = q, dq
        self._lib.phzd_evaluate(self._c, self._qp, self._dqp, self._up)
        self._refresh()
        return self._u

    def touchdown(self, contact: bool) -> bool:
        switched = bool(self._lib.phzd_touchdown(self._c, int(bool(contact))))
        self._refresh()
        return switched

    def torques(self, q: Any, dq: Any, contact: bool | None = None) -> np.ndarray:
        """``phzd_torques`` (see :meth:`PlanController.torques`); a new array."""
        self._q[:], self._dq[:] = q, dq
        self._lib.phzd_torques(self._c, self._qp, self._dqp, -1 if contact is None else int(bool(contact)), self._up)
        self._refresh()
        return self._u.copy()

    @property
    def step(self) -> int:
        return int(self._s[0])

    @property
    def tau(self) -> float:
        return float(self._s[2])

    @property
    def v_d(self) -> float:
        return float(self._s[3])

    @property
    def z2(self) -> float:
        return float(self._s[4])

    @property
    def lifted(self) -> bool:
        return bool(self._s[6])

    @property
    def state(self) -> ControllerState:
        s, ny = self._s, self.ny
        k = int(s[0])
        return ControllerState(step=k, role=_ROLES[int(s[1])], stance=k % 2, time_in_step=float(s[7]),
                               tau=float(s[2]), v_d=float(s[3]), z2=float(s[4]), y1=float(s[5]),
                               y2=tuple(float(x) for x in s[8:8 + ny]), dy2=tuple(float(x) for x in s[8 + ny:]),
                               lifted=bool(s[6]))


@dataclass
class Tandem:
    """Python's controller drives; the C one is evaluated on the same states beside it and the largest differences
    are kept (what :func:`check_export` reports)."""

    python: PlanController
    c: CompiledController
    samples: int = 0
    max_torque_error: float = 0.0  # [N m]
    max_phase_error: float = 0.0  # [-]
    max_speed_error: float = 0.0  # [m/s] of v_d and z2
    max_torque: float = 0.0  # [N m], the scale
    step_mismatches: int = 0
    switches: list[int] = field(default_factory=list)

    def evaluate(self, q: Any, dq: Any) -> np.ndarray:
        u = self.python.evaluate(q, dq)
        uc = self.c.evaluate(q, dq)
        self.samples += 1
        err = float(np.max(np.abs(uc - u))) if np.all(np.isfinite(u)) else math.inf
        self.max_torque_error = max(self.max_torque_error, err)
        self.max_torque = max(self.max_torque, float(np.max(np.abs(u))))
        self.max_phase_error = max(self.max_phase_error, abs(self.c.tau - self.python.tau))
        self.max_speed_error = max(self.max_speed_error, abs(self.c.v_d - self.python.v_d),
                                   abs(self.c.z2 - self.python.z2))
        return u

    def touchdown(self, contact: bool) -> bool:
        switched = self.python.touchdown(contact)
        if self.c.touchdown(contact) != switched:
            self.step_mismatches += 1
        if switched:
            self.switches.append(self.python.step)
        return switched

    @property
    def v_d(self) -> float:
        return self.python.v_d

    @property
    def tau(self) -> float:
        return self.python.tau

    @property
    def z2(self) -> float:
        return self.python.z2

    @property
    def lifted(self) -> bool:
        return self.python.lifted


@dataclass(frozen=True)
class ExportCheck:
    """C against Python along a MuJoCo replay of a plan: the largest differences, and the replay's verdict."""

    samples: int
    max_torque_error: float  # [N m]
    max_torque: float  # [N m]
    max_phase_error: float  # [-]
    max_speed_error: float  # [m/s]
    step_mismatches: int
    steps_walked: int
    verdict: Any
    tolerance: float = CHECK_TOLERANCE

    @property
    def passed(self) -> bool:
        worst = max(self.max_torque_error, self.max_phase_error, self.max_speed_error)
        return self.samples > 0 and self.step_mismatches == 0 and worst <= self.tolerance

    def table(self) -> str:
        rows = [("samples (control periods)", f"{self.samples}"),
                ("largest torque error [N m]", f"{self.max_torque_error:.3e}"),
                ("  largest torque [N m]", f"{self.max_torque:.3g}"),
                ("largest phase error [-]", f"{self.max_phase_error:.3e}"),
                ("largest v_d / z2 error [m/s]", f"{self.max_speed_error:.3e}"),
                ("touch-down decisions that differ", f"{self.step_mismatches}"),
                ("steps walked in MuJoCo", f"{self.steps_walked}"),
                ("verdict", self.verdict.summary())]
        width = max(len(r[0]) for r in rows)
        head = f"C against Python: {'passed' if self.passed else 'FAILED'} (tolerance {self.tolerance:g})"
        return "\n".join([head] + [f"  {name:<{width}}  {value}" for name, value in rows])


def check_export(directory: str | Path, plan: Any, *, steps: int | None = None, mjcf: str | Path | None = None,
                 tolerance: float = CHECK_TOLERANCE) -> ExportCheck:
    """Build the exported controller in ``directory`` and compare its torques, phase and speeds with Python's at every
    control period of a MuJoCo replay of ``plan`` (``steps``: default its N + 2 and one of the final orbit; ``mjcf``:
    the robot's own MJCF, default the one regenerated from the plan's robot). Needs the ``mujoco`` extra."""
    from ..mujoco import validate  # optional heavy dependency (the mujoco extra), needed only for the check

    plan = plan_of(plan)
    library = build(directory)
    n = steps if steps is not None else (len(plan.steps) if isinstance(plan, TransitionPlan) else 1) + 1
    made: list[Tandem] = []

    def factory(p: Any, dt: float) -> Tandem:
        made.append(Tandem(PlanController(p, dt=dt), CompiledController(library, p, dt=dt)))
        return made[-1]

    verdict = validate(plan, n, mjcf=None if mjcf is None else str(mjcf), controller=factory)
    t = made[0]
    return ExportCheck(samples=t.samples, max_torque_error=t.max_torque_error, max_torque=t.max_torque,
                       max_phase_error=t.max_phase_error, max_speed_error=t.max_speed_error,
                       step_mismatches=t.step_mismatches, steps_walked=verdict.steps_completed, verdict=verdict,
                       tolerance=tolerance)
