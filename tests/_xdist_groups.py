"""The xdist groups of the suite (applied by tests/conftest.py): tests that share an instance of a fixture living
longer than one test run on one worker, so that instance is computed once, as in a serial run."""

from __future__ import annotations

import inspect
from collections.abc import Iterator
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
SHARED_SCOPES = ("session", "package", "module", "class")  # fixture scopes that outlive one test, widest first
_HOLDERS: dict[str, type[pytest.Collector]] = {"package": pytest.Package, "module": pytest.Module,
                                               "class": pytest.Class}


def shared_fixtures(item: pytest.Item, root: Path = TESTS) -> Iterator[tuple[int, str]]:
    """The instances of fixtures defined under ``root`` that ``item`` uses (directly or through other fixtures) and
    that live longer than one test, as (rank of the scope in SHARED_SCOPES, ``"<holder>::<name>"``): the holder is
    where the fixture is defined for a session fixture, else the package, module or class of ``item`` (one instance
    each)."""
    info = getattr(item, "_fixtureinfo", None)
    if info is None:  # not a python test function (e.g. a doctest)
        return
    for name in item.fixturenames:  # type: ignore[attr-defined]
        defs = info.name2fixturedefs.get(name)
        if not defs:
            continue
        fixturedef = defs[-1]  # the definition in force for this test (the closest override)
        if fixturedef.scope not in SHARED_SCOPES:
            continue
        try:
            source = Path(inspect.getfile(fixturedef.func)).resolve()
        except TypeError:  # not defined by a Python function
            continue
        if not source.is_relative_to(root):
            continue
        if fixturedef.scope == "session":
            holder = fixturedef.baseid
        else:
            node = item.getparent(_HOLDERS[fixturedef.scope])
            holder = node.nodeid if node is not None else ""
        yield SHARED_SCOPES.index(fixturedef.scope), f"{holder}::{name}"


def shared_setup_groups(items: list[pytest.Item], root: Path = TESTS) -> dict[pytest.Item, str]:
    """An xdist group for every test that uses a shared fixture instance (:func:`shared_fixtures`): two tests that
    share one, directly or through a chain of tests sharing others, get the same group, named after its
    widest-scoped fixture (the first in sorted order of those). Tests that use none are not in the map (xdist
    schedules each on its own)."""
    parent: dict[tuple[int, str], tuple[int, str]] = {}

    def find(key: tuple[int, str]) -> tuple[int, str]:
        while parent.setdefault(key, key) != key:
            parent[key] = parent[parent[key]]
            key = parent[key]
        return key

    used = {item: list(shared_fixtures(item, root)) for item in items}
    for keys in used.values():
        for key in keys:
            parent[find(key)] = find(keys[0])
    names: dict[tuple[int, str], str] = {}
    for key in sorted(parent):
        names.setdefault(find(key), key[1])
    return {item: names[find(keys[0])] for item, keys in used.items() if keys}
