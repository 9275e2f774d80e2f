"""One router per resource: health, library, gaits, plans (with compare)."""

from . import gaits, health, library, plans

__all__ = ["gaits", "health", "library", "plans"]
