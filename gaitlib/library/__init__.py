"""The orbit library (Zarr v3): optimal surfaces over a speed grid, connecting surfaces (30) and
same-surface profiles (29), written by the precompute job and read back as plan ingredients.

- :mod:`.format`: the spec (:class:`LibrarySpec`), the plain-data records, the errors
- :mod:`.root`: the library directory (:class:`LibraryRoot`): ``current``, ``versions/``, ``staging/``, the
  writer lock, pruning
- :mod:`.staging`: per-entry results of an unfinished job, so an interrupted job resumes
- :mod:`.writer`: writing a version and publishing it atomically
- :mod:`.reader`: the verified reader (:class:`OrbitLibrary`, :class:`StoredGait`) and the shipped library
- :mod:`.build`: the library's three kinds of entry as pure functions of plain records
- :mod:`.validation`: the MuJoCo verdicts of the plans it answers (``validation/`` group, optional)
"""

from ..errors import EntryNotFoundError, LibraryCorruptError, LibraryError, LibraryMismatchError
from .format import SCHEMA_VERSION, LibrarySpec, connection_record, gait_record, same_surface_record
from .reader import OrbitLibrary, StoredGait, default_library_path, open_default_library, resolve_version
from .root import LibraryRoot
from .staging import Staging
from .validation import StoredVerdict, ValidationSpec
from .writer import publish, write_version

__all__ = [
    "SCHEMA_VERSION",
    "EntryNotFoundError",
    "LibraryCorruptError",
    "LibraryError",
    "LibraryMismatchError",
    "LibraryRoot",
    "LibrarySpec",
    "OrbitLibrary",
    "Staging",
    "StoredGait",
    "StoredVerdict",
    "ValidationSpec",
    "connection_record",
    "default_library_path",
    "gait_record",
    "open_default_library",
    "publish",
    "resolve_version",
    "same_surface_record",
    "write_version",
]
