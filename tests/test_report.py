"""``python -m gaitlib report``: the results page rendered from a small fixture (tests/data/report/), and the
library's part read from the shipped library."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from gaitlib.__main__ import main
from gaitlib.report import library_results, load_results, render, write_results

FIXTURES = Path(__file__).parent / "data" / "report"
GENERATED = {"date": "2026-03-04T05:06:07+00:00", "machine": {"cpu": "Render CPU", "cpus": 4, "load": 0.5}}


@pytest.fixture
def page() -> str:
    library = json.loads((FIXTURES / "library.json").read_text())
    return render(library, load_results(FIXTURES), generated=GENERATED)


def test_load_results_reads_benchmark_documents_only() -> None:
    docs = load_results(FIXTURES)
    assert [d["benchmark"] for d in docs] == ["gait", "optimal_continuation"]
    assert all(d["file"].endswith(".json") for d in docs)
    assert load_results(FIXTURES / "missing") == []


def test_one_header_names_every_source_with_its_machine_and_date(page: str) -> None:
    header = page.split("## Fig. 2")[0]
    assert "Rendered on 2026-03-04 on Render CPU, 4 CPUs, load 0.5." in header
    assert "| orbit library `fixture_library` |" in header and "| 2026-01-02 |" in header
    assert "Fixture CPU 9000, 2 CPUs, 8 GiB, load 1.5 | 2026-02-03 |" in header
    assert "`python benchmarks/bench_gait.py --json`" in header
    assert page.count("Rendered on") == 1 and "2026-02-04" in header


def test_tables_and_counted_findings(page: str) -> None:
    assert "| 0.29 | 0.90000 | 0.99000 | 10.00 | violates zmp |" in page
    assert "- 2 of 2 optimal gaits are found; 1 of 2 orbits of the fixed surface satisfy every constraint." in page
    # Table I: gains (u1-u2)/u1 = 10%, (u2-u3)/u2 = -5.56%, optimal over the better of u2, u3 = 5.56%
    assert "| 0.30 -> 0.29 | 1.0000 | 0.9000 | 0.9500 | 0.8500 | 10.00 | -5.56 | 5.56 | 10.00 | 11.11 |" in page
    assert "- J2(u2) < J2(u1) in 1 of 1 rows" in page and "- J2(u3) < J2(u2) in 0 of 1 rows" in page
    assert "- The optimal transition is below both u2 and u3 in 1 of 1 rows" in page
    # a "|" inside a cell is escaped, a missing verdict is "-"
    assert "| 0.30 -> 0.29 | passed | passed | - | centre of pressure: \\|M\\| / (L/2 Fy) 1 > 0.999 |" in page


def test_benchmark_sections_and_the_missing_ones(page: str) -> None:
    assert "| exact | 2.50 | 0.75 | 60 | 0.25 | 20 | 11.0 | 2/2 |" in page
    assert "| 0.30 -> 0.29 | near 0.3 (secant) | 32 | 1.25 | 0.8500 | 0.8500 | yes |" in page
    assert "Median 1.25 s and 32 iterations per row (target <= 3.0 s)." in page
    assert "Not measured yet: `python benchmarks/bench_compose.py --json`" in page
    assert "Not measured yet: `python benchmarks/bench_precompute.py --optimal --json`" in page
    assert "| same_surface | 2 | 1 | 0.25 | - | 0 |" in page
    assert "4 of 5 pass, 0 raised" in page and "| optimal | centre of pressure at the foot's edge | 1 |" in page


def test_written_results_round_trip(tmp_path: Path) -> None:
    path = write_results(tmp_path / "r" / "x.json", "compose", {"in_process": [], "nan": float("nan")},
                         ["benchmarks/bench_compose.py", "--json"])
    doc = load_results(tmp_path / "r")[0]
    assert doc["benchmark"] == "compose" and doc["results"]["nan"] is None and doc["file"] == path.as_posix()
    assert doc["command"] == "python benchmarks/bench_compose.py --json"
    assert {"cpu", "cpus", "os", "python", "load"} <= set(doc["machine"]) and doc["date"][:2] == "20"


def test_the_shipped_library_renders(tmp_path: Path) -> None:
    """The library's part read from the shipped library (a second or two), and the command writing the page."""
    import gaitlib

    data = library_results(gaitlib.open_default_library())
    assert len(data["fig2"]) == len(data["speeds"]) == 16 and len(data["table1"]) == 12
    assert all(r[c]["ok"] for r in data["table1"] for c in ("u1", "u2", "u3", "optimal"))
    json.dumps(data, allow_nan=False)  # plain JSON data
    out = tmp_path / "results.md"
    assert main(["report", "--out", str(out), "--results", str(FIXTURES)]) == 0
    text = out.read_text()
    assert text.startswith("# Results\n") and "## Table I on this robot" in text and "Fixture CPU 9000" in text
