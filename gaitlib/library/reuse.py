"""Libraries that grow: the entries of a published version addressed by their content, so that a build of another
spec (more speeds, a finer spacing, ``optimal`` added) reuses every entry already solved and solves only the rest.

An entry's **content key** hashes what its solve depends on, and nothing else:

- for all: the schema, gaitlib's version and the hash of its sources, the robot (:class:`BipedParams`), the
  problem settings and the solver options;
- a gait (26) at v: v. The gait is the optimum of (26) at v; which starts the sweep tried (which depend on the
  grid) is how it was found, not what it is. Only found gaits are reused: a failed one is solved again, with the
  new grid's neighbours as starts. Its surface table is a view of the gait on the grid (the orbits at every grid
  speed, :func:`~gaitlib.transitions.tables.tabulate_surface`): it is tabulated again on the new grid (milliseconds
  an orbit, no solve) when the grid changed;
- a connection (30) v -> v': the keys of the gaits at v and v';
- a same-surface entry (29) v1 -> v2: N, v1, v2 and the key of the gait at v_f;
- an optimal transition v1 -> v2: N, the envelope (the grid's range), the keys of the gaits at v1 and v2 and the keys
  of the pairs it is continued from (:meth:`LibrarySpec.optimal_starts`), which depend on the grid.

Equal keys mean the same inputs to the same deterministic solve: the entry is reused as the version stores it
(:func:`version_records` reads it back, number for number). A finer grid changes the continuation lines, so its
optimal transitions are solved again; the gaits, connections and same-surface entries between old speeds are not.
"""

from __future__ import annotations

import hashlib
import json
import logging
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from .format import PLAN_STEP_FIELDS, SCHEMA_VERSION, STORED_PLANS, LibrarySpec, code_hash, code_version, speed_key

if TYPE_CHECKING:
    from .reader import OrbitLibrary

__all__ = ["content_keys", "version_records", "reusable_records", "known_gaits", "Key"]

log = logging.getLogger(__name__)

Key = tuple[float, ...]
KINDS = ("gaits", "connections", "same_surface", "optimal")


def _h(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, allow_nan=True).encode()).hexdigest()[:32]


def content_keys(spec: LibrarySpec, *, code: tuple[str, str] | None = None) -> dict[str, dict[Key, str]]:
    """The content key of every entry ``spec`` asks for, by kind and entry key (see the module docstring).

    Args:
        code: (gaitlib version, code hash) the entries were made with; default this process's.
    """
    version, source = code if code is not None else (code_version(), code_hash())
    common = _h({"schema": SCHEMA_VERSION, "code": version, "source": source, "params": spec.params.to_dict(),
                 "settings": spec.settings.to_dict(), "options": spec.options.to_dict()})
    gaits: dict[Key, str] = {(v,): _h([common, "gaits", v]) for v in spec.speeds}
    keys: dict[str, dict[Key, str]] = {"gaits": gaits}
    keys["connections"] = {(a, b): _h([common, "connections", gaits[(a,)], gaits[(b,)]])
                           for a, b in spec.connection_pairs()}
    keys["same_surface"] = {(a, b): _h([common, "same_surface", spec.steps, a, b, gaits[(spec.v_f,)]])
                            for a, b in spec.same_surface_pairs()}
    optimal: dict[Key, str] = {}

    def optimal_key(pair: Key) -> str:  # the start pairs first (no cycle: LibrarySpec.optimal_starts)
        if pair not in optimal:
            starts = [optimal_key(s) for s in spec.optimal_starts(pair)]  # type: ignore[arg-type]
            optimal[pair] = _h([common, "optimal", spec.steps, list(spec.envelope), gaits[(pair[0],)],
                                gaits[(pair[1],)], starts])
        return optimal[pair]

    for pair in spec.optimal_pairs():
        optimal_key(pair)
    keys["optimal"] = optimal
    return keys


# ------------------------------------------------------------------------------------- reading records back
def _f(x: Any) -> float:
    return float(x)


def _table_record(t: Mapping[str, np.ndarray], i: int, h_max: float, orbits: bool) -> dict[str, Any] | None:
    if not np.isfinite(t["delta"][i]):
        return None
    return {"h_max": h_max, "series": t["series"][i].tolist(), "geometry": t["geometry"][i].tolist(),
            "delta": _f(t["delta"][i]), "landing": _f(t["landing"][i]), "impact": t["impact"][i].tolist(),
            "invariance": _f(t["invariance"][i]), "error": _f(t["error"][i]),
            "orbit_z2_plus": t["orbit_z2_plus"][i].tolist() if orbits else [],
            "orbit_period": t["orbit_period"][i].tolist() if orbits else [],
            "orbit_J1": t["orbit_J1"][i].tolist() if orbits else []}


def _plan_record(p: Mapping[str, np.ndarray] | None, i: int) -> dict[str, Any] | None:
    if p is None or str(p["meta"][i]) == "null":
        return None
    record: dict[str, Any] = {name: p[name][i].tolist() for name in ("alpha", "z1_plus", "z1_minus", "profile",
                                                                      "profile_duration", *PLAN_STEP_FIELDS)}
    record.update(J2=_f(p["J2"][i]), final_orbit_residual=_f(p["final_orbit_residual"][i]),
                  meta=json.loads(str(p["meta"][i])))
    return record


def _arrays(lib: OrbitLibrary, group: str) -> Mapping[str, np.ndarray]:
    arrays = lib.arrays(group)
    assert arrays is not None, group  # every version has the four groups and their tables (the reader checks)
    return arrays


def version_records(lib: OrbitLibrary) -> dict[str, dict[Key, dict[str, Any]]]:
    """Every entry of a verified version as the record it was written from (:mod:`gaitlib.library.format`), by kind
    and key: writing them again (:func:`~gaitlib.library.writer.write_version`) gives the same arrays. (The gaits'
    ``starts``, which a version does not store, are empty.)"""
    h_max = lib.settings.clearance
    out: dict[str, dict[Key, dict[str, Any]]] = {k: {} for k in KINDS}
    g, gt = _arrays(lib, "gaits"), _arrays(lib, "gaits/table")
    names = lib.margin_names
    for i, v in enumerate(g["speed"]):
        out["gaits"][(speed_key(v),)] = {
            "speed": speed_key(v), "found": bool(g["found"][i]), "status": str(g["status"][i]),
            "reason": str(g["reason"][i]), "iterations": int(g["iterations"][i]), "solve_time": _f(g["solve_time"][i]),
            "alpha": g["alpha"][i].tolist(), **{k: _f(g[k][i]) for k in ("z1_plus", "z1_minus", "z2_plus",
                                                                        "z2_minus", "period", "step_length", "J1",
                                                                        "effort", "multiplier")},
            "margins": {k: _f(g["margins"][i][j]) for j, k in enumerate(names) if not np.isnan(g["margins"][i][j])},
            "starts": [], "table": _table_record(gt, i, h_max, orbits=True)}
    c, ct = _arrays(lib, "connections"), _arrays(lib, "connections/table")
    for i, (a, b) in enumerate(zip(c["v"], c["v_next"], strict=True)):
        out["connections"][(speed_key(a), speed_key(b))] = {
            "v": speed_key(a), "v_next": speed_key(b), "found": bool(c["found"][i]), "status": str(c["status"][i]),
            "iterations": int(c["iterations"][i]), "solve_time": _f(c["solve_time"][i]), "beta": c["beta"][i].tolist(),
            "profile": c["profile"][i].tolist(), **{k: _f(c[k][i]) for k in ("z1_plus", "z1_minus", "duration", "J1",
                                                                           "z2_plus", "z2_minus", "tr1_residual",
                                                                           "step_length")},
            "table": _table_record(ct, i, h_max, orbits=False)}
    plans = {f"{group}/{sub}": lib.arrays(f"{group}/{sub}") for group, sub in STORED_PLANS.values()}
    s = _arrays(lib, "same_surface")
    for i, (a, b) in enumerate(zip(s["v1"], s["v2"], strict=True)):
        out["same_surface"][(speed_key(a), speed_key(b))] = {
            "v1": speed_key(a), "v2": speed_key(b), "ok": bool(s["ok"][i]), "status": str(s["status"][i]),
            "J2": _f(s["J2"][i]), "final_orbit_residual": _f(s["final_orbit_residual"][i]),
            "solve_time": _f(s["solve_time"][i]), "profile": s["profile"][i].tolist(),
            "duration": s["duration"][i].tolist(), "plan": _plan_record(plans["same_surface/plan"], i),
            "ramp": _plan_record(plans["same_surface/ramp"], i)}
    o = _arrays(lib, "optimal")
    for i, (a, b) in enumerate(zip(o["v1"], o["v2"], strict=True)):
        out["optimal"][(speed_key(a), speed_key(b))] = {
            "v1": speed_key(a), "v2": speed_key(b), "ok": bool(o["ok"][i]), "status": str(o["status"][i]),
            "start": str(o["start"][i]), "J2": _f(o["J2"][i]), "final_orbit_residual": _f(o["final_orbit_residual"][i]),
            "solve_time": _f(o["solve_time"][i]), "iterations": int(o["iterations"][i]),
            "envelope": o["envelope"][i].tolist(), "alpha": o["alpha"][i].tolist(),
            "z1_plus": o["z1_plus"][i].tolist(), "z1_minus": o["z1_minus"][i].tolist(),
            "profile": o["profile"][i].tolist(), "duration": o["duration"][i].tolist(),
            "violations": str(o["violations"][i]), "plan": _plan_record(plans["optimal/plan"], i)}
    return out


def reusable_records(lib: OrbitLibrary, spec: LibrarySpec) -> dict[str, dict[Key, dict[str, Any]]]:
    """The entries of ``spec`` that the version ``lib`` already holds with the same content key (see the module
    docstring), as records (a reused gait's table tabulated again on ``spec``'s grid if it differs); by kind and
    key. Nothing if ``lib`` was made with other code, robot, settings or options: every key then differs."""
    old = lib.spec
    theirs = content_keys(old, code=(str(lib.attrs.get("code_version")), str(lib.attrs.get("code_hash"))))
    ours = content_keys(spec)
    records = version_records(lib)
    out: dict[str, dict[Key, dict[str, Any]]] = {k: {} for k in KINDS}
    for kind in KINDS:
        for key, ck in ours[kind].items():
            record = records[kind].get(key)
            if record is None or theirs[kind].get(key) != ck:
                continue
            if kind == "gaits" and not record["found"]:
                continue  # solved again: the new grid's neighbours may find it
            out[kind][key] = record
    # an entry solved from a gait that is solved again is solved again too (its key names that gait's key, which
    # matches, but the record the new build solves it from is the new one)
    again = {k[0] for k in ours["gaits"] if k not in out["gaits"]}
    for kind in ("connections", "same_surface", "optimal"):
        out[kind] = {key: r for key, r in out[kind].items()
                     if not (again & set(_gaits_of(kind, key, spec)))}
    if out["optimal"]:  # and an optimal pair continued from a pair solved again is solved again
        kept: dict[Key, dict[str, Any]] = {}
        for pair in _in_start_order(spec):
            if pair in out["optimal"] and all(s in kept for s in spec.optimal_starts(pair)):  # type: ignore[arg-type]
                kept[pair] = out["optimal"][pair]
        out["optimal"] = kept
    if old.speeds != spec.speeds and out["gaits"]:
        out["gaits"] = {key: _retabulated(r, spec) for key, r in out["gaits"].items()}
    return out


def _gaits_of(kind: str, key: Key, spec: LibrarySpec) -> tuple[float, ...]:
    return (spec.v_f,) if kind == "same_surface" else key


def _in_start_order(spec: LibrarySpec) -> list[Key]:
    """The optimal pairs, each after the pairs it is continued from."""
    order: list[Key] = []
    placed: set[Key] = set()

    def place(pair: Key) -> None:
        if pair in placed:
            return
        for s in spec.optimal_starts(pair):  # type: ignore[arg-type]
            place(s)
        placed.add(pair)
        order.append(pair)

    for pair in spec.optimal_pairs():
        place(pair)
    return order


def _retabulated(record: dict[str, Any], spec: LibrarySpec) -> dict[str, Any]:
    """A reused gait's record with its surface's table tabulated on ``spec``'s grid (its orbits at every speed)."""
    from ..dynamics.model import symbolic_model
    from ..hzd.surface import Surface
    from ..transitions.tables import tabulate_surface

    surface = Surface(alpha=np.asarray(record["alpha"]), z1_plus=record["z1_plus"], z1_minus=record["z1_minus"])
    table = tabulate_surface(symbolic_model(spec.params), surface, spec.settings, orbit_speeds=spec.speeds)
    return {**record, "table": table.to_record()}


def known_gaits(records: list[dict[str, Any]]) -> tuple[tuple[float, tuple[tuple[float, ...], ...], float, float,
                                                                float], ...]:
    """What :func:`~gaitlib.library.build.grown_optima` needs of the gait records a growing library reuses (speed,
    alpha, z1-, period, z2+ each), hashable, by speed."""
    return tuple(sorted((r["speed"], tuple(tuple(row) for row in r["alpha"]), r["z1_minus"], r["period"],
                         r["z2_plus"]) for r in records))
