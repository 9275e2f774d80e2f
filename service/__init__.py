"""gaitlib's planning service: a thin FastAPI shell over :mod:`gaitlib` (no math of its own).

``python -m service`` serves the orbit library on http://127.0.0.1:8000/v1 (see docs/service.md);
:func:`service.app.create_app` builds the application. This module imports nothing heavy, so that worker
processes can import :mod:`service.engine` cheaply.
"""

from __future__ import annotations

from typing import Any

__all__ = ["create_app", "ServiceSettings"]


def __getattr__(name: str) -> Any:
    if name == "create_app":
        from .app import create_app

        return create_app
    if name == "ServiceSettings":
        from .config import ServiceSettings

        return ServiceSettings
    raise AttributeError(f"module 'service' has no attribute {name!r}")
