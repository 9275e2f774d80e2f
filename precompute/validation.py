"""The job's validation phase (``--validate``): one MuJoCo replay task per plan the library answers.

The plans are the planner's (:func:`gaitlib.planner.library_plans`), composed by :class:`gaitlib.planner.Planner`
from the complete, not yet published version, exactly as a reader of the published library gets them. Each task
carries the plan as plain data (``TransitionPlan.to_dict()``, or the stored gait) and is replayed by
:func:`gaitlib.library.validation.validate_entry` in a worker, like any other entry; its record is staged under
``verdicts/<method>/`` with the digest of what it replayed, so a resumed job replays only what changed or is
missing. A plan that cannot be composed is an internal fault: its task carries the error and becomes an error
record (it is never silently left out).
"""

from __future__ import annotations

import hashlib
import json
import logging
from collections.abc import Iterator
from typing import Any

from gaitlib.library.format import canonical_json
from gaitlib.library.reader import OrbitLibrary
from gaitlib.library.validation import SUBJECTS, ValidationSpec, gait_subject
from gaitlib.planner import Planner, library_plans

from .tasks import VERDICTS, Task

__all__ = ["VERDICT_KINDS", "verdict_kind", "verdict_tasks"]

log = logging.getLogger(__name__)


def verdict_kind(method: str) -> str:
    """The task and staging kind of the verdicts of ``method`` (e.g. "verdicts/ramp")."""
    return VERDICTS + method


VERDICT_KINDS: tuple[str, ...] = tuple(verdict_kind(m) for m in SUBJECTS)


def _subject(planner: Planner, method: str, v1: float, v2: float) -> dict[str, Any]:
    library = planner.library
    if method == "gait":
        return gait_subject(library.gait(v1))
    plan = planner.plan(v1, v2, steps=library.spec.steps, method=method)
    return json.loads(json.dumps(plan.to_dict(), allow_nan=True))  # the plain data a worker receives


def verdict_tasks(library: OrbitLibrary, vspec: ValidationSpec) -> Iterator[Task]:
    """One task per plan of :func:`~gaitlib.planner.library_plans`, composed as the planner answers it.

    Each task's ``inputs`` digest covers the plan, the steps replayed and ``vspec``: a staged verdict is reused
    only for the same replay.
    """
    planner = Planner(library)
    orbit_steps = library.spec.steps + 2  # a gait walks as many steps as a plan, N + 2, then extra_steps
    for method, v1, v2 in library_plans(library):
        subject: dict[str, Any] | None = None
        error = ""
        try:
            subject = _subject(planner, method, v1, v2)
        except Exception as exc:  # the library lists the plan but cannot compose it: a fault, stored as such
            log.error("composing the %s plan %g -> %g m/s to validate it raised: %r", method, v1, v2, exc)
            error = f"composing the plan raised {type(exc).__name__}: {exc}"
        walked = len(subject["steps"]) if subject is not None and "steps" in subject else orbit_steps
        steps = vspec.steps(walked)
        inputs = hashlib.sha256(canonical_json([subject, steps, vspec.to_dict(), error]).encode()).hexdigest()
        yield Task(verdict_kind(method), (v1, v2), (v1, v2, subject, steps, error, vspec.impact_window, vspec.digest,
                                                     vspec.robustness, vspec.touchdown_reset), inputs)
