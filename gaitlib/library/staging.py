"""Staging of a library job: one verified JSON file per solved entry, so an interrupted job resumes.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

from .format import LibrarySpec, canonical_json
from .root import LibraryRoot

__all__ = ["Staging"]

log = logging.getLogger(__name__)


# ---------------------------------------------------------------------------------------------- staging
class Staging:
    """Per-entry results of a job, one JSON file each, written atomically and verified when read back.

    An interrupted job finds here what it already solved; a file that fails its checksum is ignored (and
    solved again), never trusted.
    """

    KINDS = ("gaits", "connections", "same_surface", "optimal")

    def __init__(self, root: str | Path, spec: LibrarySpec) -> None:
        self.spec = spec
        self.dir = LibraryRoot(root).staging_of(spec.key())
        for kind in self.KINDS:
            (self.dir / kind).mkdir(parents=True, exist_ok=True)
        spec_file = self.dir / "spec.json"
        if not spec_file.exists():
            _atomic_write(spec_file, canonical_json(spec.to_dict()))

    @staticmethod
    def name(key: tuple[float, ...]) -> str:
        return "_".join(f"{v:.6f}" for v in key) + ".json"

    def path(self, kind: str, key: tuple[float, ...]) -> Path:
        return self.dir / kind / self.name(key)

    def put(self, kind: str, key: tuple[float, ...], record: dict[str, Any]) -> None:
        body = canonical_json(record)
        _atomic_write(self.path(kind, key), canonical_json({"sha256": hashlib.sha256(body.encode()).hexdigest(),
                                                        "record": record}))

    def get(self, kind: str, key: tuple[float, ...]) -> dict[str, Any] | None:
        """The verified record, or None if absent or damaged."""
        path = self.path(kind, key)
        try:
            wrapper = json.loads(path.read_text())
            record = wrapper["record"]
            if hashlib.sha256(canonical_json(record).encode()).hexdigest() != wrapper["sha256"]:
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
