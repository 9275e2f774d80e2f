"""A build that grows the published library: the entries of the current version whose content keys match the new
spec's (:mod:`gaitlib.library.reuse`) are staged for the new spec before the job starts, so the job reuses them as
it reuses any staged entry and solves only the rest.

Each is staged as the job will look for it: the record as the version stores it (read from the version after its
manifest, checksums and digest were verified) with the digest of the records the job will give it as inputs
(:data:`~precompute.tasks.INPUTS_FIELD`), computed here from the reused gait and optimal records exactly as the job
computes it (:func:`start_chain`). A reused gait's table is tabulated again on the new grid if the grid changed.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gaitlib.errors import LibraryError
from gaitlib.library.format import LibrarySpec
from gaitlib.library.reader import OrbitLibrary
from gaitlib.library.reuse import reusable_records
from gaitlib.library.root import LibraryRoot
from gaitlib.library.staging import Staging

from .tasks import INPUTS_FIELD, KINDS, Key, inputs_digest, plain

__all__ = ["Grown", "stage_published_entries", "start_chain"]

log = logging.getLogger(__name__)


@dataclass
class Grown:
    """What a build took from the published version: its name, and the entries staged from it by kind."""

    version: str
    staged: dict[str, int] = field(default_factory=dict)
    gaits: list[dict[str, Any]] = field(default_factory=list)  # the reused gait records, as staged

    @property
    def total(self) -> int:
        return sum(self.staged.values())


def start_chain(starts: tuple[Key, ...], walkable: Callable[[Key], dict[str, Any] | None]) -> list[dict[str, Any]]:
    """The records an optimal pair is continued from: those of its start pairs, nearest first, for as long as each
    is walkable (``walkable(key)``: the record if it is in and walkable, else None)."""
    chain: list[dict[str, Any]] = []
    for key in starts:
        record = walkable(key)
        if record is None:
            break
        chain.append(record)
    return chain


def stage_published_entries(out: Path, spec: LibrarySpec, staging: Staging) -> Grown | None:
    """Stage for ``spec`` every entry of the current version at ``out`` with the same content key (one already
    staged is left as it is). None if nothing is published there or it does not open (then every entry is
    solved)."""
    if not LibraryRoot(out).has_current():
        return None
    try:
        lib = OrbitLibrary.open(out)
    except LibraryError as exc:
        log.warning("the published version at %s cannot be read (%s): no entry of it is reused", out, exc)
        return None
    reusable = {kind: {k: plain(r) for k, r in recs.items()} for kind, recs in reusable_records(lib, spec).items()}
    grown = Grown(version=lib.path.name, gaits=list(reusable["gaits"].values()))
    gaits = reusable["gaits"]
    optimal = reusable["optimal"]

    def walkable(key: Key) -> dict[str, Any] | None:
        record = optimal.get(key)
        return record if record is not None and record["ok"] else None

    def inputs(kind: str, key: Key) -> str | None:
        if kind == "gaits":
            return None
        if kind == "connections":
            return inputs_digest(gaits[(key[0],)], gaits[(key[1],)])
        if kind == "same_surface":
            return inputs_digest(gaits[(spec.v_f,)])
        chain = start_chain(spec.optimal_starts(key), walkable)  # type: ignore[arg-type]
        return inputs_digest(gaits[(key[0],)], gaits[(key[1],)], *chain)

    for kind in KINDS:
        for key, record in reusable[kind].items():
            if staging.get(kind, key) is None:
                digest = inputs(kind, key)
                staging.put(kind, key, record if digest is None else {**record, INPUTS_FIELD: digest})
        grown.staged[kind] = len(reusable[kind])
    if grown.total:
        log.info("reusing %d entries of the published version %s (content keys match: %s); solving the rest",
                 grown.total, grown.version, _counts(grown.staged))
    else:
        log.info("no entry of the published version %s has this spec's content (other robot, settings, options or "
                 "code, or no common speed): solving every entry", grown.version)
    return grown


def _counts(counts: Mapping[str, int]) -> str:
    return ", ".join(f"{k} {n}" for k, n in counts.items())
