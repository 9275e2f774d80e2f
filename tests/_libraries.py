"""Library versions as another writer would have left them (imported by the tests: ``from _libraries import ...``)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from gaitlib.library.format import attrs_digest


def drop_group(version_dir: Path, group: str, *, reseal: bool) -> None:
    """Remove ``group`` (e.g. "optimal/plan") and its arrays from a version. ``reseal``: also from its manifest,
    with the digest made again, as a writer that never wrote the group would have left the version; otherwise the
    version is damaged (its manifest lists files that are gone)."""
    shutil.rmtree(version_dir / group)
    if not reseal:
        return
    meta_path = version_dir / "zarr.json"
    meta = json.loads(meta_path.read_text())
    attrs = meta["attributes"]
    attrs["manifest"] = {k: v for k, v in attrs["manifest"].items() if not k.startswith(f"{group}/")}
    attrs["digest"] = attrs_digest(attrs)
    meta_path.write_text(json.dumps(meta))
