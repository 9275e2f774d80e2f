"""Writing a library version (Zarr v3, every array checksummed, a manifest and a digest) and publishing
it atomically (the ``current`` symlink is switched only after the whole version is on disk).
"""

from __future__ import annotations

import datetime as _dt
import logging
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import LibraryError
from ..parameters import BipedParams
from .files import file_manifest
from .format import (
    FORMAT,
    SCHEMA_VERSION,
    STORED_PLANS,
    LibrarySpec,
    attrs_digest,
    code_hash,
    code_version,
)
from .root import LibraryRoot

__all__ = ["write_version", "publish", "put_array", "partial_version", "install_version"]

log = logging.getLogger(__name__)


# ----------------------------------------------------------------------------------------------- writing
def put_array(group: Any, name: str, data: Any) -> None:
    """One array of a version, with its crc32c checksum (strings as Zarr's variable-length strings)."""
    from zarr.codecs import Crc32cCodec

    data = np.asarray(data)
    crc = [Crc32cCodec()]
    if data.dtype.kind in "OUS":
        arr = group.create_array(name, shape=data.shape, dtype="string", compressors=crc)
        if data.size:
            arr[...] = data.astype(object)
    else:
        group.create_array(name, data=data, compressors=crc)


def _stack(records: list[dict[str, Any]], name: str, shape: tuple[int, ...]) -> np.ndarray:
    if not records:
        return np.zeros((0, *shape))
    return np.array([np.asarray(r[name], dtype=float).reshape(shape) for r in records])


def _stack_or_nan(records: list[dict[str, Any] | None], name: str, shape: tuple[int, ...]) -> np.ndarray:
    """Like :func:`_stack` over optional sub-records: NaN where an entry has none (a failed solve)."""
    out = np.full((len(records), *shape), np.nan)
    for i, r in enumerate(records):
        if r is not None:
            out[i] = np.asarray(r[name], dtype=float).reshape(shape)
    return out


def _put_tables(parent: Any, records: list[dict[str, Any]], n_orbits: int, put: Any, params: BipedParams) -> None:
    """``parent/table``: the surface tables of the entries (:class:`~gaitlib.transitions.tables.SurfaceTable`),
    NaN for an entry without one (a failed solve, or a record made without it: plans on it then run on the exact
    model); ``n_orbits`` orbit speeds per table (0 for connections)."""
    from ..constraints import IMPACT_MARGIN_NAMES
    from ..transitions.surrogate import n_series
    from ..transitions.tables import TABLE_DEGREE, geometry_margin_names

    tables = [r.get("table") for r in records]
    t = parent.create_group("table")
    n = TABLE_DEGREE + 1
    rows = n_series(params.nq, any(params.joint_values("damping")))
    for name, shape in (("series", (rows, n)), ("geometry", (len(geometry_margin_names(params)), n)),
                        ("impact", (len(IMPACT_MARGIN_NAMES), 2)), ("delta", ()), ("landing", ()),
                        ("invariance", ()), ("error", ())):
        put(t, name, _stack_or_nan(tables, name, shape))
    if n_orbits:
        for name in ("orbit_z2_plus", "orbit_period", "orbit_J1"):
            put(t, name, _stack_or_nan(tables, name, (n_orbits,)))


def _put_plans(parent: Any, records: list[dict[str, Any]], n_steps: int, put: Any, name: str,
               alpha_shape: tuple[int, int]) -> None:
    """``parent/name``: the "plan steps" records ``record[name]`` of the entries
    (:func:`~gaitlib.library.format.plan_record`), each of ``n_steps`` steps (NaN and a null ``meta`` for an entry
    without one: that plan is then run, not read)."""
    from ..hzd.profiles import PROFILE_DEGREE
    from .format import PLAN_STEP_FIELDS, canonical_json

    plans = [r.get(name) for r in records]
    g = parent.create_group(name)
    for field, shape in (("alpha", (n_steps, *alpha_shape)), ("z1_plus", (n_steps,)),
                         ("z1_minus", (n_steps,)), ("profile", (n_steps, PROFILE_DEGREE + 1)),
                         ("profile_duration", (n_steps,)), *((f, (n_steps,)) for f in PLAN_STEP_FIELDS),
                         ("J2", ()), ("final_orbit_residual", ())):
        put(g, field, _stack_or_nan(plans, field, shape))
    put(g, "meta", np.array([canonical_json(p["meta"]) if p is not None else "null" for p in plans], dtype=object))


def write_version(directory: str | Path, spec: LibrarySpec, gaits: list[dict[str, Any]],
                  connections: list[dict[str, Any]], same_surface: list[dict[str, Any]],
                  optimal: list[dict[str, Any]] | None = None) -> Path:
    """Write one complete version as a Zarr v3 group at ``directory`` (which must not exist)."""
    import zarr

    from ..hzd.profiles import PROFILE_DEGREE
    from ..hzd.surface import alpha_shape as robot_alpha_shape

    directory = Path(directory)
    if directory.exists():
        raise LibraryError(f"refusing to overwrite {directory}")
    root = zarr.open_group(str(directory), mode="w-")
    alpha_shape = robot_alpha_shape(spec.params.nq)
    put = put_array

    def scalars(group: Any, records: list[dict[str, Any]], names: list[str], kind: str = "f8") -> None:
        for name in names:
            put(group, name, np.array([r[name] for r in records], dtype=kind))

    g = root.create_group("gaits")
    scalars(g, gaits, ["speed", "z1_plus", "z1_minus", "z2_plus", "z2_minus", "period", "step_length", "J1",
                       "effort", "multiplier", "solve_time"])
    scalars(g, gaits, ["iterations"], "i8")
    scalars(g, gaits, ["found"], "bool")
    put(g, "status", np.array([r["status"] for r in gaits], dtype=object))
    put(g, "reason", np.array([r["reason"] for r in gaits], dtype=object))
    put(g, "alpha", _stack(gaits, "alpha", alpha_shape))
    margin_names = sorted({k for r in gaits for k in r["margins"]})  # a failed gait may have none
    put(g, "margins", np.array([[r["margins"].get(k, np.nan) for k in margin_names] for r in gaits], dtype=float))
    g.attrs["margin_names"] = margin_names
    _put_tables(g, gaits, len(spec.speeds), put, spec.params)

    c = root.create_group("connections")
    scalars(c, connections, ["v", "v_next", "z1_plus", "z1_minus", "duration", "J1", "z2_plus", "z2_minus",
                             "tr1_residual", "solve_time", "step_length"])
    scalars(c, connections, ["iterations"], "i8")
    scalars(c, connections, ["found"], "bool")
    put(c, "status", np.array([r["status"] for r in connections], dtype=object))
    put(c, "beta", _stack(connections, "beta", alpha_shape))
    put(c, "profile", _stack(connections, "profile", (PROFILE_DEGREE + 1,)))
    _put_tables(c, connections, 0, put, spec.params)

    s = root.create_group("same_surface")
    scalars(s, same_surface, ["v1", "v2", "J2", "final_orbit_residual", "solve_time"])
    scalars(s, same_surface, ["ok"], "bool")
    put(s, "status", np.array([r["status"] for r in same_surface], dtype=object))
    put(s, "profile", _stack(same_surface, "profile", (spec.steps, PROFILE_DEGREE + 1)))
    put(s, "duration", _stack(same_surface, "duration", (spec.steps,)))

    optimal = optimal or []
    o = root.create_group("optimal")
    scalars(o, optimal, ["v1", "v2", "J2", "final_orbit_residual", "solve_time"])
    scalars(o, optimal, ["iterations"], "i8")
    scalars(o, optimal, ["ok"], "bool")
    for name in ("status", "start", "violations"):
        put(o, name, np.array([r[name] for r in optimal], dtype=object))
    put(o, "envelope", _stack(optimal, "envelope", (2,)))
    put(o, "alpha", _stack(optimal, "alpha", (spec.steps, *alpha_shape)))
    put(o, "z1_plus", _stack(optimal, "z1_plus", (spec.steps,)))
    put(o, "z1_minus", _stack(optimal, "z1_minus", (spec.steps,)))
    put(o, "profile", _stack(optimal, "profile", (spec.steps, PROFILE_DEGREE + 1)))
    put(o, "duration", _stack(optimal, "duration", (spec.steps,)))
    entries = {"same_surface": (s, same_surface), "optimal": (o, optimal)}
    for group, sub in STORED_PLANS.values():  # the whole plans, N + 2 steps each (initial and final orbit steps)
        parent, records = entries[group]
        _put_plans(parent, records, spec.steps + 2, put, sub, alpha_shape)

    attrs: dict[str, Any] = {
        "format": FORMAT,
        "schema_version": SCHEMA_VERSION,
        "manifest": file_manifest(directory),
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "code_version": code_version(),
        "code_hash": code_hash(),
        "spec": spec.to_dict(),
        "counts": {"gaits": len(gaits), "connections": len(connections), "same_surface": len(same_surface),
                   "optimal": len(optimal)},
    }
    attrs["digest"] = attrs_digest(attrs)
    root.attrs.update(attrs)
    return directory


def publish(root: str | Path, spec: LibrarySpec, gaits: list[dict[str, Any]], connections: list[dict[str, Any]],
            same_surface: list[dict[str, Any]], optimal: list[dict[str, Any]] | None = None) -> Path:
    """Write a new version under ``root/versions`` and switch ``root/current`` to it atomically
    (:class:`~gaitlib.library.root.LibraryRoot`).

    Readers that opened the previous version keep reading it (it stays on disk); readers opening after the
    switch see the new one; nobody sees a partial version.
    """
    tmp = partial_version(root, spec)
    write_version(tmp, spec, gaits, connections, same_surface, optimal)
    return install_version(root, tmp)


def partial_version(root: str | Path, spec: LibrarySpec) -> Path:
    """A new version's directory while it is written (:meth:`LibraryRoot.partial_version`)."""
    return LibraryRoot(root).partial_version(spec.key())


def install_version(root: str | Path, tmp: Path) -> Path:
    """Publish the complete version written at ``tmp`` (:meth:`LibraryRoot.install`)."""
    return LibraryRoot(root).install(tmp)
