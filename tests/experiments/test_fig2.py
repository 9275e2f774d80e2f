"""The orbit family on a fixed surface (Fig. 2 of the seed), the sweep that feeds it, and the command line."""

from __future__ import annotations

import csv
import dataclasses
import json
import logging
import math
import sys

import numpy as np
import pytest

from gaitlib import GaitProblem, GaitSolution, InvalidInputError, evaluate_orbit
from gaitlib.__main__ import main, parse_speeds
from gaitlib.experiments.fig2 import FIG2_SPEEDS, V_F, FamilyResult, fig2, orbit_family
from gaitlib.optimization.sweep import solve_sweep

OPTIMUM_REL_TOL = 1e-9  # O(v, alpha(v)) is a local optimum: the fixed surface may not beat it by more
AT_V_F_REL_TOL = 1e-8  # at v_f the two curves are the same orbit
CLI_SPEEDS = "0.29:0.30:0.01"  # two speeds: the command line is tested, the sweep elsewhere


def _at(solutions: list[GaitSolution], speed: float) -> GaitSolution:
    (sol,) = [s for s in solutions if abs(s.speed - speed) < 1e-9]
    return sol


@pytest.fixture(scope="module")
def family(sweep_solutions: list[GaitSolution]) -> FamilyResult:
    return FamilyResult.from_solutions(sweep_solutions, v_f=V_F)


# ---------------------------------------------------------------------------------------------------------
# Fig. 2's shape
# ---------------------------------------------------------------------------------------------------------


def test_family_has_one_row_per_speed(family: FamilyResult) -> None:
    assert family.speeds.tolist() == FIG2_SPEEDS.tolist()
    assert family.v_f == V_F
    assert not family.failed


def test_fixed_surface_orbits_cost_at_least_the_optimum(family: FamilyResult) -> None:
    """J1 of O(v, alpha(v_f)) >= J1 of O(v, alpha(v)) at every speed (red above blue in Fig. 2)."""
    below = {
        r.speed: (r.J1_fixed, r.J1_optimal, r.excess)
        for r in family.rows
        if not r.J1_fixed >= r.J1_optimal * (1.0 - OPTIMUM_REL_TOL)
    }
    assert not below, f"fixed-surface orbit cheaper than the optimum (J1_fixed, J1_opt, excess): {below}"


def test_fixed_surface_and_optimum_coincide_at_v_f(family: FamilyResult) -> None:
    (row,) = [r for r in family.rows if r.speed == V_F]
    assert row.J1_fixed == pytest.approx(row.J1_optimal, rel=AT_V_F_REL_TOL)
    assert row.fixed_feasible and row.optimal_found


def test_fixed_surface_excess_grows_away_from_v_f(family: FamilyResult) -> None:
    """The seed: J1 of O(v_d, alpha(v_f)) 'gets larger as v_d further deviates from v_f', relative to the
    optimum at v_d; here every speed is below v_f, so the excess grows as v_d falls."""
    excess = np.array([r.excess for r in family.rows])  # ascending speeds, v_f last
    assert np.all(np.diff(excess) < 0.0), dict(zip(family.speeds.tolist(), excess.tolist(), strict=True))


def test_fixed_surface_feasibility_is_the_fine_grid_verdict(family: FamilyResult,
                                                            sweep_solutions: list[GaitSolution]) -> None:
    ref = _at(sweep_solutions, V_F)
    for row in family.rows:
        orbit = evaluate_orbit(ref, row.speed)
        assert row.fixed_violations == orbit.violations()
        assert row.fixed_feasible == orbit.feasible == (not row.fixed_violations)
        assert row.J1_fixed == orbit.J1 and row.period_fixed == orbit.period
        assert row.step_length_fixed == ref.step_length


def test_orbit_family_evaluates_each_speed_on_the_fixed_surface(family: FamilyResult,
                                                                 sweep_solutions: list[GaitSolution]) -> None:
    orbits = orbit_family(_at(sweep_solutions, V_F), FIG2_SPEEDS[::-1])  # any order in, sorted out
    assert [o.speed for o in orbits] == FIG2_SPEEDS.tolist()
    assert [o.J1 for o in orbits] == family.J1_fixed.tolist()
    assert all(o.surface == orbits[0].surface for o in orbits)


def test_orbit_family_rejects_a_failed_surface(sweep_solutions: list[GaitSolution]) -> None:
    failed = dataclasses.replace(_at(sweep_solutions, V_F), found=False, status="Forced_Failure")
    with pytest.raises(InvalidInputError, match="surface_solution"):
        orbit_family(failed, [0.2])


def test_fig2_reuses_given_solutions(family: FamilyResult, sweep_solutions: list[GaitSolution]) -> None:
    assert fig2(solutions=sweep_solutions).to_dict() == family.to_dict()


# ---------------------------------------------------------------------------------------------------------
# the sweep's chain (solver replaced by the session's solutions: no solving here)
# ---------------------------------------------------------------------------------------------------------


class _Recorder:
    """Stands in for GaitProblem.solve_from, answering every start with the session's solution at that speed
    (optionally changed for starts whose label begins with a prefix) and recording (speed, label)."""

    def __init__(self, solutions: list[GaitSolution],
                 override: dict[tuple[float, str], tuple[bool, float]] | None = None) -> None:
        self.solutions = solutions
        self.override = override or {}
        self.calls: list[tuple[float, str]] = []

    def __call__(self, problem: GaitProblem, speed: float, x0: object, label: str = "") -> GaitSolution:
        self.calls.append((speed, label))
        sol = dataclasses.replace(_at(self.solutions, speed), starts=())
        for (v, prefix), (found, factor) in self.override.items():
            if abs(speed - v) < 1e-9 and label.startswith(prefix):
                return dataclasses.replace(sol, found=found, J1=sol.J1 * factor,
                                           status="Solve_Succeeded" if found else "Forced_Failure")
        return sol

    def install(self, monkeypatch: pytest.MonkeyPatch) -> None:
        def solve_from(problem: GaitProblem, speed: float, x0: object, label: str = "") -> GaitSolution:
            return self(problem, speed, x0, label)

        monkeypatch.setattr(GaitProblem, "solve_from", solve_from)


FIRST = ["cold d=0.25", "cold d=0.3"]  # the sweep's cold starts at every speed


def test_sweep_starts_at_v_f_goes_outward_then_polishes_from_untried_neighbours(
        monkeypatch: pytest.MonkeyPatch, sweep_solutions: list[GaitSolution]) -> None:
    rec = _Recorder(sweep_solutions)
    rec.install(monkeypatch)
    seen = []
    out = solve_sweep([0.20, 0.30, 0.25, 0.28], start=0.27,
                      progress=lambda done, n, sol: seen.append((done, n, sol.speed)))
    first = [(0.28, x) for x in FIRST]
    for v, nb in ((0.30, 0.28), (0.25, 0.28), (0.20, 0.25)):
        first += [(v, x) for x in [*FIRST, f"warm from {nb:g} m/s"]]
    polish = [(0.25, "warm from 0.2 m/s (polish 1)"), (0.28, "warm from 0.25 m/s (polish 1)"),
              (0.28, "warm from 0.3 m/s (polish 1)")]
    assert rec.calls == first + polish
    assert [s.speed for s in out] == [0.20, 0.25, 0.28, 0.30]
    assert seen == [(1, 4, 0.28), (2, 4, 0.30), (3, 4, 0.25), (4, 4, 0.20)]
    assert all(len(s.starts) >= 2 for s in out)


def test_sweep_keeps_a_lower_minimum_found_by_polishing_and_passes_it_on(
        monkeypatch: pytest.MonkeyPatch, sweep_solutions: list[GaitSolution]) -> None:
    rec = _Recorder(sweep_solutions, override={(0.25, "warm from 0.2 m/s (polish 1)"): (True, 0.9)})
    rec.install(monkeypatch)
    out = {s.speed: s for s in solve_sweep([0.20, 0.25, 0.28, 0.30], start=0.27)}
    assert out[0.25].J1 == pytest.approx(0.9 * _at(sweep_solutions, 0.25).J1, rel=1e-12)
    assert out[0.25].starts[-1].label == "warm from 0.2 m/s (polish 1)"
    # the new optimum at 0.25 is passed on to both sides: to 0.28 later in the same round, to 0.20 (already
    # visited in that round) in the next
    improved_at = rec.calls.index((0.25, "warm from 0.2 m/s (polish 1)"))
    assert (0.28, "warm from 0.25 m/s (polish 1)") in rec.calls[improved_at:]
    assert (0.20, "warm from 0.25 m/s (polish 2)") in rec.calls


def test_sweep_never_keeps_a_failed_start_however_low_its_J1(
        monkeypatch: pytest.MonkeyPatch, sweep_solutions: list[GaitSolution]) -> None:
    rec = _Recorder(sweep_solutions, override={(0.28, "cold d=0.25"): (False, 0.5)})
    rec.install(monkeypatch)
    out = {s.speed: s for s in solve_sweep([0.28, 0.29, 0.30])}
    assert out[0.28].found
    assert out[0.28].J1 == _at(sweep_solutions, 0.28).J1
    assert out[0.28].n_converged == len(out[0.28].starts) - 1


# ---------------------------------------------------------------------------------------------------------
# input validation (nothing is solved)
# ---------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("speeds", "fragment"),
    [([0.2, math.nan], "nan"), ([0.2, 0.0], "0.0"), ([0.2, -0.1], "-0.1"), ([0.2, math.inf], "inf"),
     ([], "non-empty"), ("abc", "abc"), ([0.2, 0.2], "repeat"), ([[0.2, 0.3]], "1-D")],
    ids=["nan", "zero", "negative", "inf", "empty", "string", "repeat", "2-D"],
)
def test_bad_speeds_are_rejected_by_name(speeds: object, fragment: str) -> None:
    for call in (lambda: solve_sweep(speeds), lambda: fig2(speeds=speeds)):  # type: ignore[arg-type]
        with pytest.raises(ValueError, match="speeds") as info:
            call()
        assert fragment in str(info.value)
    with pytest.raises(ValueError, match=r"\[0\.01, 2\]"):
        solve_sweep([0.2, 5.0])


@pytest.mark.parametrize("v_f", [0.5, 0.1, math.nan, "fast"], ids=["above", "below", "nan", "string"])
def test_v_f_outside_the_speeds_is_rejected_by_name(v_f: object) -> None:
    with pytest.raises(ValueError, match=r"v_f .*\[0\.2, 0\.3\]"):
        fig2(v_f=v_f, speeds=[0.2, 0.25, 0.3])  # type: ignore[arg-type]


def test_from_solutions_needs_a_solution_at_v_f(sweep_solutions: list[GaitSolution]) -> None:
    with pytest.raises(ValueError, match="v_f"):
        FamilyResult.from_solutions(sweep_solutions, v_f=0.305)


@pytest.mark.parametrize(("text", "expected"), [("0.15:0.30:0.01", FIG2_SPEEDS.tolist()),
                                                ("0.28:0.30:0.01", [0.28, 0.29, 0.30]),
                                                ("0.2,0.25", [0.2, 0.25]), ("0.3", [0.3])])
def test_speeds_argument_parses_ranges_and_lists(text: str, expected: list[float]) -> None:
    assert parse_speeds(text).tolist() == expected


# ---------------------------------------------------------------------------------------------------------
# storage and the figure
# ---------------------------------------------------------------------------------------------------------


def test_json_round_trips(family: FamilyResult, tmp_path) -> None:
    back = FamilyResult.from_json(family.to_json(tmp_path / "fig2.json"))
    assert back.to_dict() == family.to_dict()
    assert back.rows == family.rows
    assert np.array_equal(back.surface.alpha, family.surface.alpha)


def test_json_writes_nan_as_null(family: FamilyResult, tmp_path) -> None:
    row = dataclasses.replace(family.rows[0], J1_fixed=math.nan, multiplier_fixed=math.nan)
    broken = dataclasses.replace(family, rows=(row, *family.rows[1:]))
    path = broken.to_json(tmp_path / "nan.json")
    assert json.loads(path.read_text())["rows"][0]["J1_fixed"] is None
    assert math.isnan(FamilyResult.from_json(path).rows[0].J1_fixed)


def test_csv_has_a_row_per_speed(family: FamilyResult, tmp_path) -> None:
    with family.to_csv(tmp_path / "fig2.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [float(r["speed"]) for r in rows] == family.speeds.tolist()
    assert [float(r["J1_fixed"]) for r in rows] == family.J1_fixed.tolist()
    for r, row in zip(rows, family.rows, strict=True):
        assert (r["fixed_violations"] == "") == row.fixed_feasible


def test_plot_writes_a_png(family: FamilyResult, tmp_path) -> None:
    path = family.plot(tmp_path / "fig2.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plot_without_matplotlib_says_how_to_install_it(family: FamilyResult, tmp_path,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    for name in ("matplotlib", "matplotlib.figure", "matplotlib.backends", "matplotlib.backends.backend_agg"):
        monkeypatch.setitem(sys.modules, name, None)
    with pytest.raises(ImportError, match=r"gaitlib\[figures\]"):
        family.plot(tmp_path / "fig2.png")


# ---------------------------------------------------------------------------------------------------------
# the command line, in-process
# ---------------------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_fig2_command_writes_figure_table_and_json(tmp_path, capsys: pytest.CaptureFixture) -> None:
    code = main(["fig2", "--out", str(tmp_path), "--speeds", CLI_SPEEDS, "--no-progress"])
    assert code == 0
    for name in ("fig2.png", "fig2.csv", "fig2.json"):
        assert (tmp_path / name).stat().st_size > 0, name
    result = FamilyResult.from_json(tmp_path / "fig2.json")
    assert result.speeds.tolist() == [0.29, 0.30]
    assert FamilyResult.from_dict(json.loads(json.dumps(result.to_dict()))) == result
    out = capsys.readouterr().out
    assert "J1 own" in out and "0.290" in out


@pytest.mark.slow
def test_sweep_command_writes_each_summary(tmp_path) -> None:
    """One speed (its two cold starts): what the command writes is tested here, the sweep itself elsewhere."""
    assert main(["sweep", "--out", str(tmp_path), "--speeds", "0.30", "--no-progress"]) == 0
    data = json.loads((tmp_path / "sweep.json").read_text())
    assert [s["speed"] for s in data["solutions"]] == [0.30]
    assert all(s["found"] and s["status"] == "Solve_Succeeded" for s in data["solutions"])
    assert {"J1", "iterations", "solve_time", "surface", "violations"} <= set(data["solutions"][0])
    assert data["settings"]["min_step_length"] == 0.2


def test_command_exits_non_zero_listing_failed_speeds(tmp_path, monkeypatch: pytest.MonkeyPatch,
                                                      sweep_solutions: list[GaitSolution],
                                                      caplog: pytest.LogCaptureFixture) -> None:
    def solve_from(problem: GaitProblem, speed: float, x0: object, label: str = "") -> GaitSolution:
        sol = dataclasses.replace(_at(sweep_solutions, speed), starts=())
        return dataclasses.replace(sol, found=False, status="Forced_Failure") if speed == 0.29 else sol

    monkeypatch.setattr(GaitProblem, "solve_from", solve_from)
    with caplog.at_level(logging.ERROR):
        code = main(["fig2", "--out", str(tmp_path), "--speeds", CLI_SPEEDS, "--no-progress"])
    assert code == 1
    assert "0.29 m/s (Forced_Failure)" in caplog.text
    assert (tmp_path / "fig2.json").exists()  # the files are still written, with the failure in them
    with caplog.at_level(logging.ERROR):
        assert main(["sweep", "--out", str(tmp_path), "--speeds", CLI_SPEEDS, "--no-progress"]) == 1


@pytest.mark.parametrize("argv", [["fig2", "--out", "X", "--speeds", "abc"],
                                  ["fig2", "--out", "X", "--speeds", "0.3:0.2:0.01"],
                                  ["fig2", "--out", "X", "--speeds", "0.2:0.25:0.01", "--v-f", "0.3"],
                                  ["fig2", "--out", "X", "--speeds", "0:0.2:0.1"],
                                  ["fig2"], ["walk", "--out", "X"]],
                         ids=["not-speeds", "backwards", "v_f-outside", "zero", "no-out", "no-command"])
def test_command_bad_arguments_exit_2(argv: list[str], tmp_path) -> None:
    argv = [str(tmp_path / a) if a == "X" else a for a in argv]
    assert main(argv) == 2
