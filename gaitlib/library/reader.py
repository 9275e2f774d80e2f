"""Reading the orbit library: optimal surfaces over a speed grid, connecting surfaces (30) and same-surface
profiles (29), stored in Zarr v3 and read back as the plan types of :mod:`gaitlib.transitions.plans`.

Layout of ``PATH`` (a library directory)::

    PATH/current -> versions/<id>     the published version (a symlink switched atomically)
    PATH/versions/<id>/               one complete Zarr v3 group per published version
    PATH/staging/<spec key>/...       per-entry results of an unfinished job (one JSON file per entry)

A version directory (also usable on its own, e.g. the library shipped inside the package) holds::

    zarr.json   attrs: format, schema_version, created, code_version, spec (speed grid, max jump, v_f,
                steps, robot parameters, problem settings, solver options), counts, ``manifest`` (the
                SHA-256 of every other file of the version), and ``digest``, the SHA-256 of the
                canonical JSON of all other attrs
    gaits/            speed, found, status, alpha (n, 4, 7), z1_plus, z1_minus, z2_plus, z2_minus, period,
                      step_length, J1, effort, multiplier, iterations, solve_time, margins (n, m)
      table/          the surfaces' tables (:class:`~gaitlib.transitions.tables.SurfaceTable`): series (n, 24, D+1),
                      geometry (n, 4, D+1), impact (n, 11, 2), delta, landing, invariance, error, and the orbits
                      O(v, alpha) at every grid speed: orbit_z2_plus, orbit_period, orbit_J1 (n, n)
    connections/      v, v_next, found, status, beta (k, 4, 7), z1_plus, z1_minus, profile (k, K+1),
                      duration, J1, z2_plus, z2_minus, tr1_residual, step_length, iterations, solve_time
      table/          the connecting surfaces' tables (as gaits/table/, without orbits)
    same_surface/     v1, v2, ok, status, profile (k, N, K+1), duration (k, N), J2, final_orbit_residual
      plan/           each entry's whole plan, N + 2 steps (:func:`~gaitlib.library.format.plan_record`): alpha
                      (k, N+2, 4, 7), z1_plus, z1_minus, profile (k, N+2, K+1), profile_duration, z2_plus, z2_minus,
                      duration, effort, step_length (k, N+2), J2, final_orbit_residual, meta (JSON)
      ramp/           the ramp u1 of the same pair on the same surface in N steps, likewise
    optimal/          v1, v2, ok, status, start, J2, final_orbit_residual, envelope (k, 2), alpha (k, N, 4, 7),
                      z1_plus (k, N), z1_minus (k, N), profile (k, N, K+1), duration (k, N), violations (JSON),
                      iterations, solve_time (empty unless spec.optimal)
      plan/           each entry's whole plan, N + 2 steps, as same_surface/plan/ (absent in libraries written
                      before optimal plans were stored whole: :data:`~gaitlib.library.format.LATER_PLANS`)
    validation/       optional: one MuJoCo verdict per plan the library answers (gaitlib.library.validation)

Every array carries a crc32c checksum (a flipped byte fails the read); the reader reads every file of the version
once when it opens, checks those very bytes against the manifest, and checks the digest, the schema version and,
if asked, the parameters. It decodes every array then, or (``lazy``) each when first used, from the file opened
and hashed at open (:mod:`gaitlib.library.files`). A version holding a symbolic link (to a file or a folder) or
any entry that is not a regular file or a folder is refused, naming it, and so is root metadata with anything but
the group's attributes (consolidated metadata would replace the arrays' checked metadata).

Plans are composed from what is stored, without the CasADi model: the chains of connections and orbit steps and
the ramps of other N or v_f run on the stored tables, and the plans stored whole
(:data:`~gaitlib.library.format.STORED_PLANS`: the same-surface plan and the ramp of every pair of the library's
N and v_f, and the optimal transition of every pair of its N and envelope) are read back as the plans they were.
A library whose optimal group predates its stored plans is read too; the planner re-runs its optimal entries'
stored steps (:data:`~gaitlib.library.format.LATER_PLANS`).
"""

from __future__ import annotations

import enum
import functools
import json
import logging
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import EntryNotFoundError, LibraryCorruptError, LibraryError, LibraryMismatchError
from ..limits import Method, PlanRequest
from ..parameters import BipedParams
from ..settings import GaitSettings
from .files import (
    FileStamp,
    LazyArrays,
    VersionFiles,
    files_by_array,
    is_metadata,
    read_only_store,
    stamp_version_files,
)
from .format import (
    FORMAT,
    LATER_PLANS,
    PLAN_STEP_FIELDS,
    ROOT_METADATA,
    SCHEMA_VERSION,
    STORED_PLANS,
    LibrarySpec,
    attrs_digest,
    speed_key,
)
from .root import LibraryRoot
from .stored import StoredGait
from .validation import GROUP as VALIDATION_GROUP
from .validation import StoredVerdict, ValidationTable

if TYPE_CHECKING:
    from ..hzd.surface import Surface
    from ..transitions.plans import TransitionPlan
    from ..transitions.tables import SurfaceTable

__all__ = ["resolve_version", "default_library_path", "open_default_library", "StoredGait", "OrbitLibrary", "Holding"]

#: The kinds of entry whose surfaces are tabulated (a ``table`` subgroup).
TABLE_KINDS = ("gaits", "connections")
#: Every kind of entry, one Zarr group each.
GROUPS = ("gaits", "connections", "same_surface", "optimal")

log = logging.getLogger(__name__)


def default_library_path() -> Path:
    """Where the library shipped inside the package lives (grid 0.15..0.30 m/s in 0.01 steps, max jump
    0.05 m/s, v_f = 0.30 m/s, N = 3); rebuild it with ``python -m precompute --out gaitlib/data/default_library``
    (see README)."""
    return Path(__file__).resolve().parent.parent / "data" / "default_library"


def open_default_library() -> OrbitLibrary:
    """The shipped default library, verified (checksums, digest, schema, default parameters and settings)."""
    return OrbitLibrary.open(default_library_path(), params=BipedParams(), settings=GaitSettings())


def resolve_version(path: str | Path) -> Path:
    """The version directory a reader should open: ``path/current`` if present, else ``path`` itself
    (:meth:`LibraryRoot.resolve <gaitlib.library.root.LibraryRoot.resolve>`)."""
    return LibraryRoot(path).resolve()


# ----------------------------------------------------------------------------------------------- reading
#: The keys a version's root metadata may have (consolidated metadata, which zarr would read instead of the
#: manifest-checked metadata of the arrays, is refused).
ROOT_KEYS = frozenset({"zarr_format", "node_type", "attributes"})


def _check_root_metadata(version_dir: Path, contents: dict[str, bytes]) -> None:
    """The root metadata holds nothing but the group and its attributes (which the digest covers)."""
    try:
        meta = json.loads(contents[ROOT_METADATA])
    except (KeyError, ValueError) as exc:
        raise LibraryCorruptError(f"cannot read the library metadata at {version_dir}: {exc!r}") from None
    other = sorted(k for k in meta if k not in ROOT_KEYS and meta[k] is not None)
    if other:
        raise LibraryCorruptError(f"the root metadata of {version_dir} holds {other}, which no library writer "
                                  f"writes (allowed: {sorted(ROOT_KEYS)}): it would not be covered by the digest")


class Holding(enum.Enum):
    """What a library holds of a request (:meth:`OrbitLibrary.lookup`)."""

    PLAN = "plan"  # the whole plan, stored
    PARTS = "parts"  # the entries the plan is composed from without solving


class OrbitLibrary:
    """A read-only orbit library, loaded and verified in full when opened.

    Use :meth:`open`; every chunk's crc32c is checked on load, as are the metadata digest, the format and
    schema version, and the parameters/settings if given.
    """

    def __init__(self, version_dir: Path, attrs: dict[str, Any], data: Mapping[str, Mapping[str, np.ndarray]],
                 margin_names: list[str], *, validation: ValidationTable | None = None) -> None:
        self.path = version_dir
        self.attrs = attrs
        self.spec = LibrarySpec.from_dict(attrs["spec"])
        self._data = data
        self._margin_names = margin_names
        g = data["gaits"]
        self._gait_index = {speed_key(v): i for i, v in enumerate(g["speed"])}
        c = data["connections"]
        self._conn_index = {(speed_key(a), speed_key(b)): i for i, (a, b) in enumerate(zip(c["v"], c["v_next"],
                                                                                            strict=True))}
        s = data["same_surface"]
        self._same_index = {(speed_key(a), speed_key(b)): i for i, (a, b) in enumerate(zip(s["v1"], s["v2"],
                                                                                            strict=True))}
        o = data["optimal"]
        self._optimal_index = {(speed_key(a), speed_key(b)): i for i, (a, b) in enumerate(zip(o["v1"], o["v2"],
                                                                                               strict=True))}
        self.validation = validation  # the verdicts in MuJoCo, if the job stored them
        self._pair_index = {group: {(speed_key(a), speed_key(b)): i for i, (a, b) in enumerate(
            zip(data[group]["v1"], data[group]["v2"], strict=True))} for group, _ in STORED_PLANS.values()}
        self._gaits: dict[int, StoredGait] = {}  # read-only entries, built once when first asked for
        self._stamps: dict[str, FileStamp] | None = None  # the version's files as verified (set by open)
        self._files: VersionFiles | None = None  # the files a lazy library decodes its arrays from (set by open)
        self._connections: dict[int, Any] = {}

    @classmethod
    def open(cls, path: str | Path, *, params: BipedParams | None = None, settings: GaitSettings | None = None,
             lazy: bool = False) -> OrbitLibrary:
        """Open the library at ``path`` (a library directory or one version directory).

        Every file is read and checked against the manifest here. ``lazy``: only the metadata's bytes are held and
        each array is decoded when first asked for, from its file as opened and hashed here
        (:class:`~gaitlib.library.files.VersionFiles`); the default decodes every array now.

        Raises:
            LibraryError: nothing there. LibraryCorruptError: a checksum or the metadata digest fails.
            LibraryMismatchError: other format, schema version, parameters or settings than asked for.
        """
        import zarr

        version_dir = resolve_version(path)
        try:
            files = VersionFiles(version_dir, keep=is_metadata if lazy else None)
        except FileNotFoundError as exc:
            raise LibraryError(f"no orbit library at {version_dir}: {exc}") from None
        try:
            contents = {rel: data for rel, data in files.contents.items() if is_metadata(rel)}
            root = zarr.open_group(store=read_only_store(contents), mode="r", use_consolidated=False)
            attrs: dict[str, Any] = dict(root.attrs)  # JSON as written by write_version (the digest checks it)
        except Exception as exc:  # zarr raises several types for unreadable metadata
            raise LibraryCorruptError(f"cannot read the library metadata at {version_dir}: {exc}") from exc
        _check_root_metadata(version_dir, contents)
        if attrs.get("format") != FORMAT:
            raise LibraryMismatchError(f"{version_dir} is not a {FORMAT} (format={attrs.get('format')!r})")
        if attrs.get("digest") != attrs_digest(attrs):
            raise LibraryCorruptError(f"the metadata digest of {version_dir} does not match its contents")
        if attrs.get("schema_version") != SCHEMA_VERSION:
            raise LibraryMismatchError(f"{version_dir} has schema version {attrs.get('schema_version')!r}; this "
                                       f"code reads version {SCHEMA_VERSION}: rebuild it with the precompute job")
        manifest = attrs.get("manifest", {})
        found = files.manifest()  # of the very bytes decoded below (held, or read again and checked against it)
        missing = sorted(set(manifest) - set(found))
        changed = sorted(k for k in manifest if k in found and found[k] != manifest[k])
        extra = sorted(set(found) - set(manifest))
        if missing or changed or extra:
            raise LibraryCorruptError(f"{version_dir} does not match its manifest: missing {missing[:5]}, "
                                      f"changed {changed[:5]}, unexpected {extra[:5]}")
        spec = LibrarySpec.from_dict(attrs["spec"])
        for name, expected, stored in (("robot parameters", params, spec.params),
                                       ("problem settings", settings, spec.settings)):
            if expected is not None and expected != stored:
                diff = {k: (v, stored.to_dict()[k]) for k, v in expected.to_dict().items()
                        if stored.to_dict().get(k) != v}
                raise LibraryMismatchError(f"{version_dir} was made for other {name}: (wanted, stored) = {diff}")
        rels = files_by_array(files.digests)
        data: dict[str, LazyArrays] = {}

        def arrays_of(grp: Any, path: str) -> LazyArrays:
            return LazyArrays(files, path, {name: rels.get(f"{path}/{name}", []) for name, _ in grp.arrays()})

        try:
            for group in GROUPS:
                grp = root[group]
                assert isinstance(grp, zarr.Group)  # write_version's layout, which the manifest has just checked
                data[group] = arrays_of(grp, group)
                subgroups = ["table"] * (group in TABLE_KINDS) + [s for g, s in STORED_PLANS.values() if g == group]
                later = {s for m, (g, s) in STORED_PLANS.items() if g == group and m in LATER_PLANS}
                for sub in subgroups:
                    if sub in later and sub not in grp:  # its writer predates them (the manifest lists none)
                        log.info("%s has no %s/%s: written before those plans were stored; they are re-run",
                                 version_dir, group, sub)
                        continue
                    sg = grp[sub]
                    assert isinstance(sg, zarr.Group)
                    data[f"{group}/{sub}"] = arrays_of(sg, f"{group}/{sub}")
            if not lazy:
                for arrays in data.values():
                    arrays.load_all()
            gait_attrs: dict[str, Any] = dict(root["gaits"].attrs)
            margin_names = list(gait_attrs.get("margin_names", []))
            validation = None
            if VALIDATION_GROUP in root:
                grp = root[VALIDATION_GROUP]
                validation = ValidationTable(dict(arrays_of(grp, VALIDATION_GROUP).load_all()), dict(grp.attrs))
        except ValueError as exc:
            raise LibraryCorruptError(f"{version_dir} is corrupted: {exc}") from exc
        except KeyError as exc:
            raise LibraryCorruptError(f"{version_dir} is incomplete: missing {exc}") from exc
        counts = attrs.get("counts", {})
        index = {"gaits": "speed", "connections": "v"}
        for group, n in counts.items():
            got = len(data[group][index.get(group, "v1")])
            if got != n:
                raise LibraryCorruptError(f"{version_dir}: {group} holds {got} entries, its metadata says {n}")
        lib = cls(version_dir, attrs, data, margin_names, validation=validation)
        lib._stamps = files.stamps
        lib._files = files  # what a lazy library reads its arrays from (closed with it)
        return lib

    def disk_problem(self) -> str | None:
        """None if the version directory still holds exactly the files verified when it was opened, unchanged
        (by their stamps: device, inode, size, modification and change times; nothing is read), else what is
        wrong: the version is gone (e.g. removed by ``precompute --keep`` while it was served) or was changed.

        What was read at :meth:`open` stays served as verified, whatever happens on disk; this says whether the
        disk still holds it, for those that open the version again (e.g. a service's solver processes)."""
        if self._stamps is None:
            return None
        try:
            now = stamp_version_files(self.path)
        except FileNotFoundError:
            return (f"the library version {self.path} is gone: it was removed after it was opened and verified "
                    "(e.g. by `python -m precompute --keep`)")
        except LibraryCorruptError as exc:
            return f"the library version on disk is damaged: {exc}"
        missing = sorted(set(self._stamps) - set(now))
        changed = sorted(k for k in self._stamps if k in now and now[k] != self._stamps[k])
        extra = sorted(set(now) - set(self._stamps))
        if not (missing or changed or extra):
            return None
        if not now:
            return f"the library version {self.path} is gone: its files were removed after it was opened and verified"
        return (f"the library version {self.path} changed on disk after it was opened and verified: missing "
                f"{missing[:5]}, changed {changed[:5]}, unexpected {extra[:5]}")

    # grid and metadata
    @property
    def speeds(self) -> tuple[float, ...]:
        return self.spec.speeds

    @property
    def speed_range(self) -> tuple[float, float]:
        return self.spec.speeds[0], self.spec.speeds[-1]

    @property
    def params(self) -> BipedParams:
        return self.spec.params

    @property
    def settings(self) -> GaitSettings:
        return self.spec.settings

    def on_grid(self, v: float) -> bool:
        return speed_key(v) in self._gait_index

    def nearest_grid_speeds(self, v: float) -> tuple[float, float]:
        below = [s for s in self.speeds if s <= v]
        above = [s for s in self.speeds if s >= v]
        return (below[-1] if below else self.speeds[0]), (above[0] if above else self.speeds[-1])

    # entries
    def gait(self, speed: float) -> StoredGait:
        """The optimal surface alpha(speed) of (26); raises EntryNotFoundError off the grid or if it failed."""
        from ..hzd.surface import Surface

        i = self._gait_index.get(speed_key(speed))
        if i is None:
            raise EntryNotFoundError(f"no gait at {speed} m/s; grid speeds: {list(self.speeds)}")
        g = self._data["gaits"]
        if not bool(g["found"][i]):
            raise EntryNotFoundError(f"the gait at {speed} m/s failed when the library was made: "
                                     f"{g['status'][i]} ({g['reason'][i]})")
        gait = self._gaits.get(i)
        if gait is None:
            surface = Surface(alpha=g["alpha"][i], z1_plus=float(g["z1_plus"][i]), z1_minus=float(g["z1_minus"][i]))
            gait = self._gaits[i] = StoredGait(
                speed=float(g["speed"][i]), found=True, status=str(g["status"][i]), reason=str(g["reason"][i]),
                surface=surface, J1=float(g["J1"][i]), period=float(g["period"][i]), z2_plus=float(g["z2_plus"][i]),
                multiplier=float(g["multiplier"][i]), iterations=int(g["iterations"][i]),
                solve_time=float(g["solve_time"][i]),
                margins={k: float(g["margins"][i][j]) for j, k in enumerate(self._margin_names)},
                params=self.params, settings=self.settings, table=self._table("gaits", i, surface))
        return gait

    def _table(self, kind: str, i: int, surface: Surface) -> SurfaceTable | None:
        """The stored table of entry ``i`` of ``kind`` ("gaits": with its orbits at the grid speeds), None if the
        entry has none (its plans then run on the exact model)."""
        from ..transitions.tables import SurfaceTable

        t = self._data[f"{kind}/table"]
        if not np.isfinite(t["delta"][i]):
            return None
        orbits = kind == "gaits"
        return SurfaceTable(surface=surface, params=self.params, h_max=self.settings.clearance,
                            series=t["series"][i], geometry=t["geometry"][i], delta=float(t["delta"][i]),
                            landing=float(t["landing"][i]), impact=t["impact"][i],
                            invariance=float(t["invariance"][i]), error=float(t["error"][i]),
                            orbit_speeds=self.speeds if orbits else (),
                            orbit_z2_plus=t["orbit_z2_plus"][i] if orbits else np.zeros(0),
                            orbit_period=t["orbit_period"][i] if orbits else np.zeros(0),
                            orbit_J1=t["orbit_J1"][i] if orbits else np.zeros(0))

    def arrays(self, group: str) -> Mapping[str, np.ndarray] | None:
        """The verified arrays of a group (e.g. "gaits", "gaits/table", "optimal/plan") by name, None if the version
        has none; read-only (:func:`gaitlib.library.reuse.version_records`)."""
        return self._data.get(group)

    @property
    def margin_names(self) -> list[str]:
        """The names of the columns of the gaits' ``margins`` array."""
        return list(self._margin_names)

    def gait_statuses(self) -> dict[float, str]:
        g = self._data["gaits"]
        return {float(v): str(s) for v, s in zip(g["speed"], g["status"], strict=True)}

    def connection(self, v: float, v_next: float) -> Any:
        """beta(v, v') of (30) as a ConnectingSolution; EntryNotFoundError if not stored or failed."""
        from ..hzd.profiles import SpeedProfile
        from ..hzd.surface import Surface
        from ..transitions.connecting import ConnectingSolution

        i = self._conn_index.get((speed_key(v), speed_key(v_next)))
        if i is None:
            raise EntryNotFoundError(f"no connecting surface {v} -> {v_next} m/s (stored for grid pairs at most "
                                     f"{self.spec.max_jump} m/s apart)")
        c = self._data["connections"]
        if not bool(c["found"][i]):
            raise EntryNotFoundError(f"the connecting surface {v} -> {v_next} m/s failed: {c['status'][i]}")
        link = self._connections.get(i)
        if link is None:
            surface = Surface(alpha=c["beta"][i], z1_plus=float(c["z1_plus"][i]), z1_minus=float(c["z1_minus"][i]))
            link = self._connections[i] = ConnectingSolution(
                v=float(c["v"][i]), v_next=float(c["v_next"][i]), surface=surface,
                profile=SpeedProfile(c["profile"][i], float(c["duration"][i])), J1=float(c["J1"][i]),
                z2_plus=float(c["z2_plus"][i]), z2_minus=float(c["z2_minus"][i]), status=str(c["status"][i]),
                iterations=int(c["iterations"][i]), solve_time=float(c["solve_time"][i]),
                tr1_residual=float(c["tr1_residual"][i]), violations={}, step_length=float(c["step_length"][i]),
                table=self._table("connections", i, surface))
        return link

    def has_connection(self, v: float, v_next: float) -> bool:
        i = self._conn_index.get((speed_key(v), speed_key(v_next)))
        return i is not None and bool(self._data["connections"]["found"][i])

    def same_surface_profiles(self, v1: float, v2: float) -> tuple[list[Any], str]:
        """The stored (29) profiles of the N transition steps from v1 to v2 on PZ_alpha(v_f), and the status."""
        from ..hzd.profiles import SpeedProfile

        i = self._same_index.get((speed_key(v1), speed_key(v2)))
        if i is None:
            raise EntryNotFoundError(f"no same-surface profile {v1} -> {v2} m/s in the library")
        s = self._data["same_surface"]
        profiles = [SpeedProfile(s["profile"][i][k], float(s["duration"][i][k])) for k in range(self.spec.steps)]
        return profiles, str(s["status"][i])

    def lookup(self, request: PlanRequest) -> Holding | None:
        """What the library holds of ``request`` (the one question the planner's routing asks it,
        :func:`gaitlib.routing.route`):

        - :attr:`Holding.PLAN`: the whole plan, read back as stored (:meth:`stored_plan`): ramp and same_surface for
          grid pairs v1 != v2 at the library's N and v_f, optimal for its stored pairs at its N in its envelope;
        - :attr:`Holding.PARTS`: what the planner composes the plan from without solving: the v_f orbit's tables
          (ramp, for grid speeds at any N), the (29) profiles (same_surface where no whole plan is stored), the stored
          connections (connecting and, with its same-surface part stored, best), the optimal transition's
          stored steps (a library written before optimal plans were stored whole);
        - None: nothing; the plan is solved on demand (or refused: off the grid, for the methods that chain
          grid speeds).
        """
        v1, v2, n = request.v1, request.v2, request.steps
        if not (self.on_grid(v1) and self.on_grid(v2)):
            return None
        own_surface = n == self.spec.steps and request.v_f == self.spec.v_f and v1 != v2
        method = request.method
        if method == Method.RAMP:
            return Holding.PLAN if own_surface and self.has_stored_plan("ramp", v1, v2) else Holding.PARTS
        if method in (Method.SAME_SURFACE, Method.BEST):
            if not own_surface:
                return None
            if method == Method.SAME_SURFACE and self.has_stored_plan("same_surface", v1, v2):
                return Holding.PLAN
            return Holding.PARTS
        if method == Method.CONNECTING:
            return Holding.PARTS
        own_envelope = request.envelope is None or tuple(speed_key(v) for v in request.envelope) == tuple(
            self.spec.envelope)
        if n != self.spec.steps or not own_envelope or not self.has_optimal(v1, v2):
            return None
        return Holding.PLAN if self.has_stored_plan("optimal", v1, v2) else Holding.PARTS

    def has_stored_plan(self, method: str, v1: float, v2: float) -> bool:
        """Whether the library stores the whole ``method`` plan v1 -> v2 (:meth:`stored_plan`): False for an entry
        without one, and for a library written before that method's plans were stored
        (:data:`~gaitlib.library.format.LATER_PLANS`)."""
        where = self._stored(method, v1, v2)
        return where is not None and str(self._data[where[0]]["meta"][where[1]]) != "null"

    def _stored(self, method: str, v1: float, v2: float) -> tuple[str, int] | None:
        """Where the stored ``method`` plan v1 -> v2 is: (its arrays' group, entry), None if no entry holds one."""
        if method not in STORED_PLANS:
            return None
        group, sub = STORED_PLANS[method]
        i = self._pair_index[group].get((speed_key(v1), speed_key(v2)))
        return None if i is None or f"{group}/{sub}" not in self._data else (f"{group}/{sub}", i)

    def stored_plan(self, method: str, v1: float, v2: float) -> TransitionPlan:
        """The whole ``method`` plan v1 -> v2 the library stores (:data:`~gaitlib.library.format.STORED_PLANS`), read
        back as the :class:`~gaitlib.transitions.plans.TransitionPlan` it was (every number as stored; nothing is
        run).

        Raises:
            EntryNotFoundError: no such plan stored.
        """
        from ..hzd.profiles import SpeedProfile
        from ..hzd.surface import Surface
        from ..transitions.plans import PlanStep, TransitionPlan

        where = self._stored(method, v1, v2) if self.has_stored_plan(method, v1, v2) else None
        if where is None:
            raise EntryNotFoundError(f"no stored {method} plan {v1} -> {v2} m/s in the library (stored: "
                                     f"{', '.join(STORED_PLANS)} plans of pairs of distinct grid speeds; optimal "
                                     "ones in libraries built with optimal transitions)")
        p, i = self._data[where[0]], where[1]
        meta = json.loads(str(p["meta"][i]))
        steps = []
        for k, role in enumerate(meta["roles"]):
            surface = Surface(alpha=p["alpha"][i][k], z1_plus=float(p["z1_plus"][i][k]),
                              z1_minus=float(p["z1_minus"][i][k]))
            profile = SpeedProfile(p["profile"][i][k], float(p["profile_duration"][i][k]))
            steps.append(PlanStep(role=role, surface=surface, profile=profile, epsilon=float(meta["epsilon"][k]),
                                  **{f: float(p[f][i][k]) for f in PLAN_STEP_FIELDS}))
        envelope = meta["envelope"]
        return TransitionPlan(
            v1=float(v1), v2=float(v2), method=meta["method"], steps=tuple(steps), J2=float(p["J2"][i]),
            final_orbit_residual=float(p["final_orbit_residual"][i]),
            intermediate_speeds=tuple(meta["intermediate_speeds"]), status=meta["status"],
            violations=meta["violations"], warnings=tuple(meta["warnings"]), v_f=meta["v_f"], chain=meta["chain"],
            params=self.params, envelope=(envelope[0], envelope[1]) if envelope else None)

    @functools.cached_property
    def _step_efforts(self) -> dict[float, list[tuple[float, float]]]:
        return self._compute_step_efforts()

    def step_efforts(self) -> dict[float, list[tuple[float, float]]]:
        """Every step a chain can take from the stored entries, by the speed it leaves: a -> [(b, effort of the
        step)], the effort J1 m g d of a found connection beta(a, b) (its stored J1 and landing step length) or,
        for b = a, of one step of the orbit O(a, alpha(a)) (its tabulated J1 and the reset's step length), in grid
        order; gaits that failed have no steps. Computed once per library (do not modify it)."""
        return self._step_efforts

    def _compute_step_efforts(self) -> dict[float, list[tuple[float, float]]]:
        g, t = self._data["gaits"], self._data["gaits/table"]
        c = self._data["connections"]
        mg = self.params.total_mass * self.params.g
        out: dict[float, list[tuple[float, float]]] = {}
        for column, a in enumerate(self.speeds):  # the orbits' columns are the grid's speeds
            i = self._gait_index[a]
            if not bool(g["found"][i]):
                continue
            for b in self.speeds:
                if a == b:
                    J1, d = float(t["orbit_J1"][i][column]), float(t["landing"][i])
                else:
                    j = self._conn_index.get((a, b))
                    if j is None or not bool(c["found"][j]):
                        continue
                    J1, d = float(c["J1"][j]), float(c["step_length"][j])
                out.setdefault(a, []).append((b, J1 * mg * d))
        return out

    def same_surface_entry(self, v1: float, v2: float) -> dict[str, Any]:
        """What the library records of the (29) entry v1 -> v2: J2, ok, status, final_orbit_residual."""
        i = self._same_index.get((speed_key(v1), speed_key(v2)))
        if i is None:
            raise EntryNotFoundError(f"no same-surface entry {v1} -> {v2} m/s in the library")
        s = self._data["same_surface"]
        return {"v1": float(s["v1"][i]), "v2": float(s["v2"][i]), "J2": float(s["J2"][i]), "ok": bool(s["ok"][i]),
                "status": str(s["status"][i]), "final_orbit_residual": float(s["final_orbit_residual"][i])}

    def has_optimal(self, v1: float, v2: float) -> bool:
        """Whether the optimal transition v1 -> v2 (the library's N, its envelope) is stored."""
        return (speed_key(v1), speed_key(v2)) in self._optimal_index

    def optimal_steps(self, v1: float, v2: float) -> tuple[list[tuple[Surface, Any]], dict[str, Any]]:
        """The stored optimal transition v1 -> v2: its N transition steps as (surface, v_d profile), and what
        the library records of it (ok, status, start, J2, envelope, violations, iterations, solve_time)."""
        import json

        from ..hzd.profiles import SpeedProfile
        from ..hzd.surface import Surface

        i = self._optimal_index.get((speed_key(v1), speed_key(v2)))
        if i is None:
            raise EntryNotFoundError(f"no optimal transition {v1} -> {v2} m/s in the library (stored for every ordered "
                                     f"pair of grid speeds when it is built with optimal transitions: "
                                     f"{'yes' if self.spec.optimal else 'no'})")
        o = self._data["optimal"]
        steps = [(Surface(alpha=o["alpha"][i][k], z1_plus=float(o["z1_plus"][i][k]),
                          z1_minus=float(o["z1_minus"][i][k])),
                  SpeedProfile(o["profile"][i][k], float(o["duration"][i][k]))) for k in range(self.spec.steps)]
        info = {"v1": float(o["v1"][i]), "v2": float(o["v2"][i]), "ok": bool(o["ok"][i]),
                "status": str(o["status"][i]), "start": str(o["start"][i]), "J2": float(o["J2"][i]),
                "final_orbit_residual": float(o["final_orbit_residual"][i]),
                "envelope": (float(o["envelope"][i][0]), float(o["envelope"][i][1])),
                "violations": json.loads(str(o["violations"][i])), "iterations": int(o["iterations"][i]),
                "solve_time": float(o["solve_time"][i])}
        return steps, info
    # verdicts in MuJoCo (python -m precompute --validate; gaitlib.library.validation)
    def verdict(self, v1: float, v2: float, method: str) -> StoredVerdict:
        """The stored MuJoCo verdict of the library's ``method`` plan v1 -> v2 at its N (method "gait": the orbit
        at v1 == v2); EntryNotFoundError if the library holds no verdicts or none of that plan."""
        if self.validation is None:
            raise EntryNotFoundError(f"the library at {self.path} holds no verdicts: it was built without "
                                     "--validate (python -m precompute --validate adds them)")
        return self.validation.verdict(v1, v2, method)

    def stored_verdict(self, plan: Any) -> StoredVerdict | None:
        """The stored verdict of exactly this plan (a plan the library answers, as it answers it), else None."""
        return self.validation.for_plan(plan) if self.validation is not None else None

    def validation_summary(self) -> dict[str, Any] | None:
        """How many plans were validated in MuJoCo and passed (by method, and the failures briefly); None if
        the library holds no verdicts."""
        return self.validation.summary() if self.validation is not None else None

    def summary(self) -> dict[str, Any]:
        """Metadata for humans and the service: spec, counts, when and with what it was made."""
        return {"path": str(self.path), "created": self.attrs.get("created"),
                "code_version": self.attrs.get("code_version"), "schema_version": self.attrs.get("schema_version"),
                "counts": self.attrs.get("counts"), **self.spec.to_dict()}
