"""The orbit library: optimal surfaces over a speed grid, connecting surfaces (30) and same-surface
profiles (29), stored in Zarr v3 and read back as the plan types of :mod:`gaitlib.plans`.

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
    connections/      v, v_next, found, status, beta (k, 4, 7), z1_plus, z1_minus, profile (k, K+1),
                      duration, J1, z2_plus, z2_minus, tr1_residual, step_length, iterations, solve_time
    same_surface/     v1, v2, ok, status, profile (k, N, K+1), duration (k, N), J2, final_orbit_residual

Every array carries a crc32c checksum (a flipped byte fails the read); the reader loads and so verifies
every chunk when it opens, and checks the digest, the schema version and, if asked, the parameters.
"""

from __future__ import annotations

import datetime as _dt
import functools
import hashlib
import json
import logging
import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import GaitlibError, InvalidInputError
from .parameters import BipedParams
from .settings import GaitSettings, SolverOptions

if TYPE_CHECKING:
    from .orbits import Orbit
    from .zero_dynamics import Surface

__all__ = [
    "SCHEMA_VERSION",
    "LibrarySpec",
    "LibraryError",
    "LibraryCorruptError",
    "LibraryMismatchError",
    "EntryNotFoundError",
    "Staging",
    "write_version",
    "publish",
    "resolve_version",
    "default_library_path",
    "open_default_library",
    "gait_record",
    "connection_record",
    "same_surface_record",
    "StoredGait",
    "OrbitLibrary",
]

log = logging.getLogger(__name__)

FORMAT = "gaitlib-orbit-library"
SCHEMA_VERSION = 2  # 2: per-file manifest, connections/step_length
SPEED_DECIMALS = 6  # speeds are keys: rounded to a micrometre per second


class LibraryError(GaitlibError):
    """Base class of orbit-library errors."""


class LibraryCorruptError(LibraryError, ValueError):
    """The library's bytes do not match their checksums, or its metadata is unreadable."""


class LibraryMismatchError(LibraryError, ValueError):
    """The library was made for other parameters, settings or a different schema."""


class EntryNotFoundError(LibraryError, KeyError):
    """No stored entry for the requested speed or pair."""


def speed_key(v: float) -> float:
    return round(float(v), SPEED_DECIMALS)


def code_version() -> str:
    from . import __version__

    return __version__


@functools.lru_cache(maxsize=1)
def code_hash() -> str:
    """SHA-256 (16 hex digits) of gaitlib's Python sources: staged entries of one code never mix with
    another's, even between releases."""
    h = hashlib.sha256()
    for path in sorted(Path(__file__).resolve().parent.glob("*.py")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


@dataclass(frozen=True)
class LibrarySpec:
    """What a library contains and how it was made.

    Attributes:
        speeds: the speed grid [m/s], ascending.
        max_jump: connecting surfaces (30) are stored for ordered pairs with |v - v'| <= max_jump [m/s].
        v_f: the speed whose surface carries the same-surface profiles (29) [m/s], on the grid.
        steps: N of the stored same-surface profiles.
    """

    speeds: tuple[float, ...]
    max_jump: float = 0.05
    v_f: float = 0.30
    steps: int = 3
    params: BipedParams = field(default_factory=BipedParams)
    settings: GaitSettings = field(default_factory=GaitSettings)
    options: SolverOptions = field(default_factory=SolverOptions)

    def __post_init__(self) -> None:
        try:
            speeds = tuple(speed_key(v) for v in self.speeds)
        except (TypeError, ValueError):
            raise InvalidInputError(f"speeds must be numbers, got {self.speeds!r}") from None
        if len(speeds) < 2 or any(not (0.01 <= v <= 2.0) for v in speeds):
            raise InvalidInputError(f"speeds must be at least two values in [0.01, 2.0] m/s, got {self.speeds!r}")
        if list(speeds) != sorted(set(speeds)):
            raise InvalidInputError(f"speeds must be strictly increasing, got {self.speeds!r}")
        object.__setattr__(self, "speeds", speeds)
        if not (isinstance(self.max_jump, (int, float)) and 0 < self.max_jump < 10):
            raise InvalidInputError(f"max_jump must be in (0, 10) m/s, got {self.max_jump!r}")
        object.__setattr__(self, "max_jump", float(self.max_jump))
        if speed_key(self.v_f) not in speeds:
            raise InvalidInputError(f"v_f must be one of the grid speeds {list(speeds)}, got {self.v_f!r}")
        object.__setattr__(self, "v_f", speed_key(self.v_f))
        if isinstance(self.steps, bool) or not isinstance(self.steps, int) or not 1 <= self.steps <= 10:
            raise InvalidInputError(f"steps must be an integer in [1, 10], got {self.steps!r}")

    def connection_pairs(self) -> list[tuple[float, float]]:
        """Ordered pairs (v, v') of grid speeds, v != v', |v - v'| <= max_jump."""
        tol = 1e-9
        return [(a, b) for a in self.speeds for b in self.speeds if a != b and abs(a - b) <= self.max_jump + tol]

    def same_surface_pairs(self) -> list[tuple[float, float]]:
        """All ordered pairs of distinct grid speeds."""
        return [(a, b) for a in self.speeds for b in self.speeds if a != b]

    def to_dict(self) -> dict[str, Any]:
        return {"speeds": list(self.speeds), "max_jump": self.max_jump, "v_f": self.v_f, "steps": self.steps,
                "params": self.params.to_dict(), "settings": self.settings.to_dict(),
                "options": self.options.to_dict()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> LibrarySpec:
        return cls(speeds=tuple(d["speeds"]), max_jump=d["max_jump"], v_f=d["v_f"], steps=d["steps"],
                   params=BipedParams.from_dict(d["params"]), settings=GaitSettings.from_dict(d["settings"]),
                   options=SolverOptions.from_dict(d["options"]))

    def key(self) -> str:
        """A short content hash: staging of one spec never mixes with another's."""
        blob = json.dumps({**self.to_dict(), "schema": SCHEMA_VERSION, "code": code_version(),
                           "source": code_hash()}, sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _canonical(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=True)


def _digest(attrs: dict[str, Any]) -> str:
    return hashlib.sha256(_canonical({k: v for k, v in attrs.items() if k != "digest"}).encode()).hexdigest()


# ---------------------------------------------------------------------------------------------- staging
class Staging:
    """Per-entry results of a job, one JSON file each, written atomically and verified when read back.

    An interrupted job finds here what it already solved; a file that fails its checksum is ignored (and
    solved again), never trusted.
    """

    KINDS = ("gaits", "connections", "same_surface")

    def __init__(self, root: str | Path, spec: LibrarySpec) -> None:
        self.spec = spec
        self.dir = Path(root) / "staging" / spec.key()
        for kind in self.KINDS:
            (self.dir / kind).mkdir(parents=True, exist_ok=True)
        spec_file = self.dir / "spec.json"
        if not spec_file.exists():
            _atomic_write(spec_file, _canonical(spec.to_dict()))

    @staticmethod
    def name(key: tuple[float, ...]) -> str:
        return "_".join(f"{v:.6f}" for v in key) + ".json"

    def path(self, kind: str, key: tuple[float, ...]) -> Path:
        return self.dir / kind / self.name(key)

    def put(self, kind: str, key: tuple[float, ...], record: dict[str, Any]) -> None:
        body = _canonical(record)
        _atomic_write(self.path(kind, key), _canonical({"sha256": hashlib.sha256(body.encode()).hexdigest(),
                                                        "record": record}))

    def get(self, kind: str, key: tuple[float, ...]) -> dict[str, Any] | None:
        """The verified record, or None if absent or damaged."""
        path = self.path(kind, key)
        try:
            wrapper = json.loads(path.read_text())
            record = wrapper["record"]
            if hashlib.sha256(_canonical(record).encode()).hexdigest() != wrapper["sha256"]:
                raise ValueError("checksum mismatch")
        except FileNotFoundError:
            return None
        except (ValueError, KeyError, TypeError) as exc:
            log.warning("ignoring damaged staged entry %s: %s", path, exc)
            return None
        return record

    def remove(self) -> None:
        shutil.rmtree(self.dir, ignore_errors=True)


def _atomic_write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


# ----------------------------------------------------------------------------------------------- writing
def _stack(records: list[dict[str, Any]], name: str, shape: tuple[int, ...]) -> np.ndarray:
    if not records:
        return np.zeros((0, *shape))
    return np.array([np.asarray(r[name], dtype=float).reshape(shape) for r in records])


def write_version(directory: str | Path, spec: LibrarySpec, gaits: list[dict[str, Any]],
                  connections: list[dict[str, Any]], same_surface: list[dict[str, Any]]) -> Path:
    """Write one complete version as a Zarr v3 group at ``directory`` (which must not exist)."""
    import zarr
    from zarr.codecs import Crc32cCodec

    from .outputs import BEZIER_DEGREE, N_OUTPUTS
    from .profiles import PROFILE_DEGREE

    directory = Path(directory)
    if directory.exists():
        raise LibraryError(f"refusing to overwrite {directory}")
    root = zarr.open_group(str(directory), mode="w-")
    crc = [Crc32cCodec()]
    alpha_shape = (N_OUTPUTS, BEZIER_DEGREE + 1)

    def put(group: Any, name: str, data: Any) -> None:
        data = np.asarray(data)
        if data.dtype.kind in "OUS":
            arr = group.create_array(name, shape=data.shape, dtype="string", compressors=crc)
            if data.size:
                arr[...] = data.astype(object)
        else:
            group.create_array(name, data=data, compressors=crc)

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

    c = root.create_group("connections")
    scalars(c, connections, ["v", "v_next", "z1_plus", "z1_minus", "duration", "J1", "z2_plus", "z2_minus",
                             "tr1_residual", "solve_time", "step_length"])
    scalars(c, connections, ["iterations"], "i8")
    scalars(c, connections, ["found"], "bool")
    put(c, "status", np.array([r["status"] for r in connections], dtype=object))
    put(c, "beta", _stack(connections, "beta", alpha_shape))
    put(c, "profile", _stack(connections, "profile", (PROFILE_DEGREE + 1,)))

    s = root.create_group("same_surface")
    scalars(s, same_surface, ["v1", "v2", "J2", "final_orbit_residual", "solve_time"])
    scalars(s, same_surface, ["ok"], "bool")
    put(s, "status", np.array([r["status"] for r in same_surface], dtype=object))
    put(s, "profile", _stack(same_surface, "profile", (spec.steps, PROFILE_DEGREE + 1)))
    put(s, "duration", _stack(same_surface, "duration", (spec.steps,)))

    attrs: dict[str, Any] = {
        "format": FORMAT,
        "schema_version": SCHEMA_VERSION,
        "manifest": _manifest(directory),
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "code_version": code_version(),
        "code_hash": code_hash(),
        "spec": spec.to_dict(),
        "counts": {"gaits": len(gaits), "connections": len(connections), "same_surface": len(same_surface)},
    }
    attrs["digest"] = _digest(attrs)
    root.attrs.update(attrs)
    return directory


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_tree(directory: Path) -> None:
    for path in sorted(directory.rglob("*"), reverse=True):
        if path.is_file():
            with open(path, "rb") as f:
                os.fsync(f.fileno())
        elif path.is_dir():
            _fsync_dir(path)
    _fsync_dir(directory)


def _manifest(directory: Path) -> dict[str, str]:
    """SHA-256 of every file of a version but the root metadata: a missing chunk (which zarr would read
    as fill values) or a deleted array is found, not only a flipped byte."""
    out = {}
    for path in sorted(directory.rglob("*")):
        rel = path.relative_to(directory).as_posix()
        if path.is_file() and rel != "zarr.json":
            out[rel] = hashlib.sha256(path.read_bytes()).hexdigest()
    return out


def publish(root: str | Path, spec: LibrarySpec, gaits: list[dict[str, Any]], connections: list[dict[str, Any]],
            same_surface: list[dict[str, Any]]) -> Path:
    """Write a new version under ``root/versions`` and switch ``root/current`` to it atomically.

    Readers that opened the previous version keep reading it (it stays on disk); readers opening after the
    switch see the new one; nobody sees a partial version.
    """
    root = Path(root)
    (root / "versions").mkdir(parents=True, exist_ok=True)
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y%m%dT%H%M%S%fZ")
    version = f"{stamp}-{spec.key()}"
    tmp = root / "versions" / f".{version}.partial"
    if tmp.exists():
        shutil.rmtree(tmp)
    write_version(tmp, spec, gaits, connections, same_surface)
    _fsync_tree(tmp)  # the version's bytes are on disk before anything points at them
    final = root / "versions" / version
    os.replace(tmp, final)
    _fsync_dir(root / "versions")
    link_tmp = root / ".current.tmp"
    link_tmp.unlink(missing_ok=True)
    os.symlink(Path("versions") / version, link_tmp)
    os.replace(link_tmp, root / "current")
    _fsync_dir(root)
    log.info("published orbit library version %s at %s", version, root)
    return final


def default_library_path() -> Path:
    """Where the library shipped inside the package lives (grid 0.15..0.30 m/s in 0.01 steps, max jump
    0.05 m/s, v_f = 0.30 m/s, N = 3); rebuild it with ``python -m precompute --out gaitlib/data/default_library``
    (see README)."""
    return Path(__file__).resolve().parent / "data" / "default_library"


def open_default_library() -> OrbitLibrary:
    """The shipped default library, verified (checksums, digest, schema, default parameters and settings)."""
    return OrbitLibrary.open(default_library_path(), params=BipedParams(), settings=GaitSettings())


def resolve_version(path: str | Path) -> Path:
    """The version directory a reader should open: ``path/current`` if present, else ``path`` itself."""
    path = Path(path)
    current = path / "current"
    if current.exists():
        return current.resolve()
    if (path / "zarr.json").exists():
        return path
    raise LibraryError(f"no orbit library at {path} (neither {current} nor {path / 'zarr.json'} exists)")


# ----------------------------------------------------------------------------------------------- records
def gait_record(sol: Any) -> dict[str, Any]:
    """Plain-data record of a :class:`~gaitlib.optimization.GaitSolution` (failed ones included)."""
    o = sol.orbit
    return {
        "speed": speed_key(sol.speed), "found": bool(sol.found), "status": sol.status, "reason": sol.reason,
        "iterations": int(sol.iterations), "solve_time": float(sol.solve_time), "alpha": sol.alpha.tolist(),
        "z1_plus": sol.z1_plus, "z1_minus": sol.z1_minus, "z2_plus": sol.z2_plus, "z2_minus": sol.z2_minus,
        "period": sol.period, "step_length": sol.step_length, "J1": sol.J1,
        "effort": o.effort if o is not None else float("nan"),
        "multiplier": o.multiplier if o is not None else float("nan"),
        "margins": {k: float(v) for k, v in sol.margins.items()},
        "starts": [r.to_dict() for r in getattr(sol, "starts", ())],
    }


def connection_record(c: Any) -> dict[str, Any]:
    """Plain-data record of a :class:`~gaitlib.transitions.ConnectingSolution`."""
    return {
        "v": speed_key(c.v), "v_next": speed_key(c.v_next), "found": bool(c.found), "status": c.status,
        "iterations": int(c.iterations), "solve_time": float(c.solve_time), "beta": c.surface.alpha.tolist(),
        "z1_plus": c.surface.z1_plus, "z1_minus": c.surface.z1_minus,
        "profile": c.profile.coefficients.tolist(), "duration": c.profile.duration, "J1": c.J1,
        "z2_plus": c.z2_plus, "z2_minus": c.z2_minus, "tr1_residual": c.tr1_residual,
        "step_length": c.step_length,
    }


def same_surface_record(plan: Any, solve_time: float = float("nan")) -> dict[str, Any]:
    """Plain-data record of a same-surface (29) :class:`~gaitlib.plans.TransitionPlan`."""
    steps = [s for s in plan.steps if s.role == "transition"]
    return {
        "v1": speed_key(plan.v1), "v2": speed_key(plan.v2), "ok": bool(plan.ok),
        "status": plan.status.get("same_surface_29", "unknown"), "J2": plan.J2,
        "final_orbit_residual": plan.final_orbit_residual, "solve_time": float(solve_time),
        "profile": [s.profile.coefficients.tolist() for s in steps], "duration": [s.profile.duration for s in steps],
    }


# ----------------------------------------------------------------------------------------------- reading
@dataclass(frozen=True)
class StoredGait:
    """An optimal surface as stored: a :class:`~gaitlib.gait.Gait`, as is the solver's GaitSolution, so it
    serves wherever a gait is read (surface, speed, params, settings, epsilon, found, status, orbit)."""

    speed: float
    found: bool
    status: str
    reason: str
    surface: Surface
    J1: float
    period: float
    z2_plus: float
    multiplier: float
    iterations: int
    solve_time: float
    margins: dict[str, float]
    params: BipedParams
    settings: GaitSettings

    @property
    def epsilon(self) -> float:
        return self.settings.epsilon

    @property
    def alpha(self) -> np.ndarray:
        return self.surface.alpha

    @property
    def z1_plus(self) -> float:
        return self.surface.z1_plus

    @property
    def z1_minus(self) -> float:
        return self.surface.z1_minus

    @property
    def step_length(self) -> float:
        return self.surface.step_length

    @functools.cached_property
    def orbit(self) -> Orbit:
        from .orbits import evaluate_orbit

        return evaluate_orbit(self.surface, self.speed, params=self.params, settings=self.settings)


class OrbitLibrary:
    """A read-only orbit library, loaded and verified in full when opened.

    Use :meth:`open`; every chunk's crc32c is checked on load, as are the metadata digest, the format and
    schema version, and the parameters/settings if given.
    """

    def __init__(self, version_dir: Path, attrs: dict[str, Any], data: dict[str, dict[str, np.ndarray]],
                 margin_names: list[str]) -> None:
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

    @classmethod
    def open(cls, path: str | Path, *, params: BipedParams | None = None,
             settings: GaitSettings | None = None) -> OrbitLibrary:
        """Open the library at ``path`` (a library directory or one version directory).

        Raises:
            LibraryError: nothing there. LibraryCorruptError: a checksum or the metadata digest fails.
            LibraryMismatchError: other format, schema version, parameters or settings than asked for.
        """
        import zarr

        version_dir = resolve_version(path)
        try:
            root = zarr.open_group(str(version_dir), mode="r")
            attrs: dict[str, Any] = dict(root.attrs)  # JSON as written by write_version (the digest checks it)
        except Exception as exc:  # zarr raises several types for unreadable metadata
            raise LibraryCorruptError(f"cannot read the library metadata at {version_dir}: {exc}") from exc
        if attrs.get("format") != FORMAT:
            raise LibraryMismatchError(f"{version_dir} is not a {FORMAT} (format={attrs.get('format')!r})")
        if attrs.get("digest") != _digest(attrs):
            raise LibraryCorruptError(f"the metadata digest of {version_dir} does not match its contents")
        if attrs.get("schema_version") != SCHEMA_VERSION:
            raise LibraryMismatchError(f"{version_dir} has schema version {attrs.get('schema_version')!r}; this "
                                       f"code reads version {SCHEMA_VERSION}: rebuild it with the precompute job")
        manifest = attrs.get("manifest", {})
        found = _manifest(version_dir)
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
        data: dict[str, dict[str, np.ndarray]] = {}
        try:
            for group in ("gaits", "connections", "same_surface"):
                grp = root[group]
                assert isinstance(grp, zarr.Group)  # write_version's layout, which the manifest has just checked
                data[group] = {name: np.asarray(arr[...]) for name, arr in grp.arrays()}
            gait_attrs: dict[str, Any] = dict(root["gaits"].attrs)
            margin_names = list(gait_attrs.get("margin_names", []))
        except ValueError as exc:
            raise LibraryCorruptError(f"{version_dir} is corrupted: {exc}") from exc
        except KeyError as exc:
            raise LibraryCorruptError(f"{version_dir} is incomplete: missing {exc}") from exc
        counts = attrs.get("counts", {})
        for group, n in counts.items():
            got = len(next(iter(data[group].values()), []))
            if got != n:
                raise LibraryCorruptError(f"{version_dir}: {group} holds {got} entries, its metadata says {n}")
        return cls(version_dir, attrs, data, margin_names)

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
        from .zero_dynamics import Surface

        i = self._gait_index.get(speed_key(speed))
        if i is None:
            raise EntryNotFoundError(f"no gait at {speed} m/s; grid speeds: {list(self.speeds)}")
        g = self._data["gaits"]
        if not bool(g["found"][i]):
            raise EntryNotFoundError(f"the gait at {speed} m/s failed when the library was made: "
                                     f"{g['status'][i]} ({g['reason'][i]})")
        return StoredGait(
            speed=float(g["speed"][i]), found=True, status=str(g["status"][i]), reason=str(g["reason"][i]),
            surface=Surface(alpha=g["alpha"][i], z1_plus=float(g["z1_plus"][i]), z1_minus=float(g["z1_minus"][i])),
            J1=float(g["J1"][i]), period=float(g["period"][i]), z2_plus=float(g["z2_plus"][i]),
            multiplier=float(g["multiplier"][i]), iterations=int(g["iterations"][i]),
            solve_time=float(g["solve_time"][i]),
            margins={k: float(g["margins"][i][j]) for j, k in enumerate(self._margin_names)},
            params=self.params, settings=self.settings)

    def gait_statuses(self) -> dict[float, str]:
        g = self._data["gaits"]
        return {float(v): str(s) for v, s in zip(g["speed"], g["status"], strict=True)}

    def connection(self, v: float, v_next: float) -> Any:
        """beta(v, v') of (30) as a ConnectingSolution; EntryNotFoundError if not stored or failed."""
        from .profiles import SpeedProfile
        from .transitions import ConnectingSolution
        from .zero_dynamics import Surface

        i = self._conn_index.get((speed_key(v), speed_key(v_next)))
        if i is None:
            raise EntryNotFoundError(f"no connecting surface {v} -> {v_next} m/s (stored for grid pairs at most "
                                     f"{self.spec.max_jump} m/s apart)")
        c = self._data["connections"]
        if not bool(c["found"][i]):
            raise EntryNotFoundError(f"the connecting surface {v} -> {v_next} m/s failed: {c['status'][i]}")
        return ConnectingSolution(
            v=float(c["v"][i]), v_next=float(c["v_next"][i]),
            surface=Surface(alpha=c["beta"][i], z1_plus=float(c["z1_plus"][i]), z1_minus=float(c["z1_minus"][i])),
            profile=SpeedProfile(c["profile"][i], float(c["duration"][i])), J1=float(c["J1"][i]),
            z2_plus=float(c["z2_plus"][i]), z2_minus=float(c["z2_minus"][i]), status=str(c["status"][i]),
            iterations=int(c["iterations"][i]), solve_time=float(c["solve_time"][i]),
            tr1_residual=float(c["tr1_residual"][i]), violations={}, step_length=float(c["step_length"][i]))

    def has_connection(self, v: float, v_next: float) -> bool:
        i = self._conn_index.get((speed_key(v), speed_key(v_next)))
        return i is not None and bool(self._data["connections"]["found"][i])

    def same_surface_profiles(self, v1: float, v2: float) -> tuple[list[Any], str]:
        """The stored (29) profiles of the N transition steps from v1 to v2 on PZ_alpha(v_f), and the status."""
        from .profiles import SpeedProfile

        i = self._same_index.get((speed_key(v1), speed_key(v2)))
        if i is None:
            raise EntryNotFoundError(f"no same-surface profile {v1} -> {v2} m/s in the library")
        s = self._data["same_surface"]
        profiles = [SpeedProfile(s["profile"][i][k], float(s["duration"][i][k])) for k in range(self.spec.steps)]
        return profiles, str(s["status"][i])

    def same_surface_entry(self, v1: float, v2: float) -> dict[str, Any]:
        """What the library records of the (29) entry v1 -> v2: J2, ok, status, final_orbit_residual."""
        i = self._same_index.get((speed_key(v1), speed_key(v2)))
        if i is None:
            raise EntryNotFoundError(f"no same-surface entry {v1} -> {v2} m/s in the library")
        s = self._data["same_surface"]
        return {"v1": float(s["v1"][i]), "v2": float(s["v2"][i]), "J2": float(s["J2"][i]), "ok": bool(s["ok"][i]),
                "status": str(s["status"][i]), "final_orbit_residual": float(s["final_orbit_residual"][i])}

    def summary(self) -> dict[str, Any]:
        """Metadata for humans and the service: spec, counts, when and with what it was made."""
        return {"path": str(self.path), "created": self.attrs.get("created"),
                "code_version": self.attrs.get("code_version"), "schema_version": self.attrs.get("schema_version"),
                "counts": self.attrs.get("counts"), **self.spec.to_dict()}
