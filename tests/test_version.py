"""One version: the package metadata's, as gaitlib.__version__, in GET /v1/health and `gaitlib --version`; the
CHANGELOG's newest section is pyproject's version; `gaitlib --help` lists every command."""

from __future__ import annotations

import asyncio
import re
import tomllib
from importlib import metadata
from pathlib import Path

import pytest

import gaitlib
from gaitlib.__main__ import _build_parser, main

ROOT = Path(__file__).resolve().parents[1]


def test_version_is_the_package_metadata() -> None:
    assert gaitlib.__version__ == metadata.version("gaitlib")


def test_health_serves_the_version() -> None:
    from service.routes.health import health

    assert asyncio.run(health()).version == gaitlib.__version__


def test_changelog_heads_with_pyproject_version() -> None:
    version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    headings = re.findall(r"^## (\S+)", (ROOT / "CHANGELOG.md").read_text(), flags=re.M)
    released = re.sub(r"\.dev\d+$|(a|b|rc)\d+$", "", version)
    assert headings[0] == released, (headings[:3], version)
    assert {"0.1.0", "0.2.0"} <= set(headings)


def test_version_flag(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"gaitlib {gaitlib.__version__}"


def test_help_lists_every_command_in_plain_text(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    commands = next(a for a in _build_parser()._actions if a.dest == "command").choices
    assert set(commands) == {"fig2", "sweep", "table1", "report", "validate", "plot", "animate", "robot", "export"}
    for name in commands:
        assert re.search(rf"^\s+{name}\s+\S", out, flags=re.M), name
    assert "``" not in out and "{" not in out
