"""The libraries a service serves, opened from its settings (:class:`~service.config.ServiceSettings`), and what
to do about one that cannot be served."""

from __future__ import annotations

from gaitlib.errors import LibraryCorruptError, LibraryMismatchError
from gaitlib.library.reader import OrbitLibrary

from .config import ServiceSettings

__all__ = ["load_library", "load_extra_libraries", "checks_first", "library_hint", "RELOAD_HINT"]

RELOAD_HINT = ("send the service SIGHUP to serve the library's current version (verified first), or restart it "
               "on a library that is there")


def load_library(settings: ServiceSettings) -> OrbitLibrary:
    """Open and verify the configured library (checksums, digest, schema, robot parameters, problem settings).

    Every file is read and checked against the manifest before the service is ready; the arrays are decoded when a
    plan first needs them (``lazy``: :class:`gaitlib.library.files.VersionFiles`), so a large library costs its
    service little memory and start time.

    Raises:
        gaitlib.library.LibraryError (or a subclass): missing, corrupted or made for other parameters.
    """
    paths = settings.library_paths()
    if not checks_first(settings):
        return OrbitLibrary.open(paths[0], lazy=True)  # several robots: each library serves its own robot and settings
    return OrbitLibrary.open(paths[0], params=settings.robot_params(), settings=settings.gait_settings(), lazy=True)


def checks_first(settings: ServiceSettings) -> bool:
    """Whether the first library must match ``--params-file`` / ``--settings-file`` (or the defaults): always
    with one library, with several only when a file is given."""
    return len(settings.library_paths()) == 1 or settings.params_file is not None \
        or settings.settings_file is not None


def load_extra_libraries(settings: ServiceSettings) -> list[OrbitLibrary]:
    """The libraries served beside the first (:meth:`ServiceSettings.library_paths`), each opened and verified
    (checksums, manifest, digest, schema) for its own robot and problem settings."""
    return [OrbitLibrary.open(path, lazy=True) for path in settings.library_paths()[1:]]


def library_hint(exc: Exception) -> str:
    """What to do about a library that cannot be served."""
    if isinstance(exc, LibraryCorruptError):
        return "the library is damaged: rebuild it with `python -m precompute` (see README) or point " \
               "GAITLIB_LIBRARY_PATH at a good copy"
    if isinstance(exc, LibraryMismatchError):
        return "the library was made for other robot parameters or problem settings than the service expects: " \
               "rebuild it for these parameters, or pass the library's own with --params-file/--settings-file"
    return "build one with `python -m precompute --out DIR` (see README) and pass --library DIR or set " \
           "GAITLIB_LIBRARY_PATH"
