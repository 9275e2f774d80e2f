"""The suite's xdist groups (tests/_xdist_groups.py) on a made-up test tree, collected by pytester: tests that share
an instance of a module-, class- or session-scoped fixture are in one group, chains of sharing join groups, and
tests that share none (or only function-scoped fixtures, or fixtures from outside the tree) are in no group."""

from __future__ import annotations

import pytest

CONFTEST = '''
from pathlib import Path

import pytest
from _xdist_groups import shared_setup_groups


@pytest.fixture(scope="session")
def library(tmp_path_factory):  # a plugin's fixture beneath does not count
    return 1


@pytest.fixture(scope="session")
def planner(library):
    return 2


@pytest.fixture(scope="module")
def table():
    return 3


@pytest.fixture
def fresh(library):  # function-scoped, but it needs the session's library
    return 4


@pytest.fixture
def scratch():
    return 5


def pytest_collection_modifyitems(items):
    for item, group in shared_setup_groups(items, Path(__file__).resolve().parent).items():
        item.add_marker(pytest.mark.xdist_group(group))
'''

TEST_A = '''
import pytest


@pytest.fixture(scope="module")
def sweep():
    return 6


def test_sweep_1(sweep): pass
def test_sweep_2(sweep): pass
def test_table_a(table): pass
def test_alone(scratch, tmp_path): pass
def test_planner(planner): pass


class TestRows:
    @pytest.fixture(scope="class")
    def row(self):
        return 7

    def test_row_1(self, row): pass
    def test_row_2(self, row): pass
'''

TEST_B = '''
def test_table_b(table): pass
def test_fresh(fresh): pass
def test_library_and_table(library, table): pass
'''


def _groups(pytester: pytest.Pytester) -> dict[str, str | None]:
    pytester.makeconftest(CONFTEST)
    pytester.makepyfile(test_a=TEST_A, test_b=TEST_B)
    items, _ = pytester.inline_genitems("-p", "no:cacheprovider")
    out = {}
    for item in items:
        mark = item.get_closest_marker("xdist_group")
        out[item.name] = None if mark is None else mark.args[0]
    return out


def test_tests_sharing_a_module_or_class_fixture_instance_share_a_group(pytester: pytest.Pytester) -> None:
    g = _groups(pytester)
    assert g["test_sweep_1"] == g["test_sweep_2"] == "test_a.py::sweep"
    assert g["test_row_1"] == g["test_row_2"] == "test_a.py::TestRows::row"
    assert g["test_table_a"] == "test_a.py::table"  # a conftest's module fixture: one instance per module


def test_a_chain_of_shared_fixtures_is_one_group_named_after_its_widest_fixture(pytester: pytest.Pytester) -> None:
    """test_b's table instance and the session's library are joined by the test that uses both; planner and fresh
    need library; the group is named after the session fixture."""
    g = _groups(pytester)
    members = ["test_table_b", "test_fresh", "test_library_and_table", "test_planner"]
    assert {g[name] for name in members} == {"::library"}
    assert g["test_table_a"] != g["test_table_b"]


def test_a_test_sharing_nothing_is_in_no_group(pytester: pytest.Pytester) -> None:
    assert _groups(pytester)["test_alone"] is None  # function-scoped scratch, pytest's tmp_path
