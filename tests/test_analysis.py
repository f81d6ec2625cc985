"""The flying-space analysis: refits against Tables I-III, heave optimum, grid method, CLIs."""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from twin import analysis
from twin.commands import analysis as analysis_cli
from twin.commands import catenary as catenary_tool
from twin.physics import catenary
from twin.physics import polynomials as poly


@dataclass(frozen=True)
class Sweep:
    dx: np.ndarray
    dy: np.ndarray
    optima: analysis.Optima
    fits: dict[str, tuple[float, ...]]


@pytest.fixture(scope="module")
def paper_sweep() -> Sweep:
    """The paper's 0.5 m flying space with continuous optima (~2.5 s)."""
    dx, dy = analysis.flying_space(0.5, 60.0)
    optima = analysis.continuous_optima(dx, dy)
    return Sweep(dx, dy, optima, analysis.refit_all(dx, dy, optima))


def run_cli(argv: list[str]) -> int:
    """A stand-in for twin/commands/main.py: both subcommands on one parser."""
    parser = argparse.ArgumentParser(prog="twin")
    sub = parser.add_subparsers(dest="command", required=True)
    analysis_cli.add_cli(sub)
    catenary_tool.add_catenary_cli(sub)
    args = parser.parse_args(argv)
    return args.func(args)


def test_flying_space_is_the_papers_14400_positions_plus_the_vertical_hang() -> None:
    dx, dy = analysis.flying_space(0.5, 60.0)
    assert dx.shape == (120, 121)
    assert np.sum(dx > 0) == 14_400
    assert dy.min() == 0.5 and dx.min() == 0.0 and dx.max() == dy.max() == 60.0
    with pytest.raises(ValueError, match="whole number"):
        analysis.flying_space(0.7, 60.0)


@pytest.mark.parametrize("name", ["T_min", "L_min", "alpha_taut"])
def test_refit_reproduces_published_digits(paper_sweep: Sweep, name: str) -> None:
    # One sample per position with dx > 0 and r <= 1.1, continuous optima: every printed
    # digit (error <= half a unit of the last printed digit).
    paper = poly.PAPER_FITS[name].coefficients
    assert analysis.coefficient_error_ulp(paper_sweep.fits[name], paper) <= 0.5


@pytest.mark.parametrize("r_max", [1.09, 1.11])
def test_published_range_is_sharply_r_le_1p1(paper_sweep: Sweep, r_max: float) -> None:
    fit = poly.PAPER_FITS["T_min"]
    r, y = analysis.fit_data(paper_sweep.dx, paper_sweep.dy, paper_sweep.optima, fit, r_max)
    assert analysis.coefficient_error_ulp(poly.refit(r, y, 3), fit.coefficients) > 5.0


# The other rows are NOT reproducible to print from any subset, weighting or the grid method
# (docs/analysis.md); we assert the largest difference between our curve and the paper's over
# r in [1/120, 1.1], in the fit's units (L/dy, T/(lam dy) in m/s^2, degrees), measured + ~20 %.
CURVE_TOLERANCE = {
    "T_slack": 0.0085,
    "T_rob5": 0.017,
    "T_rob10": 0.025,
    "T_rob20": 0.030,
    "L_slack": 1.5e-4,
    "L_rob5": 4.2e-4,
    "L_rob10": 5.3e-4,
    "L_rob20": 5.0e-4,
    "alpha_min": 0.0045,
    "alpha_rob5": 0.55,
    "alpha_rob10": 0.59,
    "alpha_rob20": 0.61,
}


@pytest.mark.parametrize("name", list(CURVE_TOLERANCE))
def test_refit_other_rows_within_stated_tolerance(paper_sweep: Sweep, name: str) -> None:
    fit = poly.PAPER_FITS[name]
    r, y = analysis.fit_data(paper_sweep.dx, paper_sweep.dy, paper_sweep.optima, fit)
    result = analysis.compare_fit(fit, paper_sweep.fits[name], r, y)
    assert result["curve_max"] <= CURVE_TOLERANCE[name]
    assert result["r2_ours"] > 0.997


def test_tension_fits_have_g_folded_in(paper_sweep: Sweep) -> None:
    c1 = paper_sweep.fits["T_min"][0]
    assert c1 == pytest.approx(9.7864, abs=5e-5)  # T_B / (lam dy), g = 9.81 inside
    assert c1 / catenary.G == pytest.approx(0.99759, abs=1e-5)  # T_B / (lam g dy)


def test_optimum_ratio_for_5_percent_is_near_the_papers_046() -> None:
    opt = analysis.optimum_ratio(0.05)
    # Ours is 0.479; the peak is flat, so 0.46 keeps 99.9 % of the best tolerance.
    assert abs(opt["r"] - analysis.PAPER_R_OPT) <= 0.03
    lo, hi = opt["flat_0p1pct_r"]
    assert lo <= analysis.PAPER_R_OPT <= hi
    assert opt["tolerance_per_dy"] == pytest.approx(0.012511, abs=2e-6)
    assert analysis.optimum_ratio(0.10)["r"] > opt["r"]


def test_heave_at_dx20_dy55_is_below_the_papers_075m() -> None:
    dx, dy = np.array([20.0]), np.array([55.0])
    heave = analysis.heave_at_robust(dx, dy, analysis.continuous_optima(dx, dy))
    up, down = heave["rob5"]
    assert up[0] == pytest.approx(down[0], abs=1e-9)
    assert up[0] == pytest.approx(0.6721, abs=1e-3)  # the paper's ~0.75 m is 12 % more
    assert heave["rob10"][0][0] == pytest.approx(0.9553, abs=1e-3)


def test_grid_method_against_continuous_optima() -> None:
    dx = np.array([0.0, 5.0, 20.0, 30.0, 44.0, 55.0, 0.5])
    dy = np.array([55.0, 55.0, 55.0, 55.0, 55.0, 55.0, 60.0])
    cont = analysis.continuous_optima(dx, dy)
    grid = analysis.grid_method(dx, dy, cont.length["min"])
    taut = catenary.taut_length(dx, dy)
    step = (grid.l_max - taut) / (analysis.GRID_LENGTHS - 1)
    assert grid.l_max[4] == pytest.approx(92.5, abs=0.05)  # Fig. 4
    assert not grid.unresolved.any()
    for key in analysis.CONDITIONS:
        assert grid.optima.length[key][0] == 55.0  # vertical hang: everything is dy
        moved = np.abs(grid.optima.length[key] - cont.length[key])[1:]
        assert np.all(moved <= step[1:] + 1e-9), key
    # The grid minimum is a node, and no node beats it.
    lengths = np.linspace(taut[3], grid.l_max[3], analysis.GRID_LENGTHS)
    t_nodes = catenary.solve(30.0, 55.0, lengths).tension_b
    assert grid.optima.length["min"][3] == pytest.approx(lengths[np.argmin(t_nodes)])


def test_analyze_cli_end_to_end(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out, js = tmp_path / "out", tmp_path / "results.json"
    assert run_cli(["analyze", "--out", str(out), "--json", str(js), "--step", "2"]) == 0
    for name in analysis.FIGURES:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    report = (out / "report.md").read_text()
    assert "continuous optima" in report and "| T_min |" in report
    summary = json.loads(js.read_text())
    assert summary["sweep"]["positions_dx_gt_0"] == 900
    assert set(summary["fits"]) == set(poly.PAPER_FITS)
    assert summary["heave"]["max_up_minus_down_m"] < 1e-9
    assert abs(summary["heave"]["optimum"]["rob5"]["r"] - 0.479) < 0.002
    assert len(summary["figures"]) == len(analysis.FIGURES)
    printed = capsys.readouterr().out
    assert "Polynomial fits: coefficients" in printed and "The paper's claims" in printed


def test_analyze_cli_rejects_a_step_that_does_not_divide_max(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert run_cli(["analyze", "--out", str(tmp_path), "--step", "0.7", "--quiet"]) == 2
    assert "whole number" in capsys.readouterr().err


def test_catenary_cli_prints_the_solver_numbers(capsys: pytest.CaptureFixture[str]) -> None:
    assert run_cli(["catenary", "--dx", "44", "--dy", "55", "--length", "80"]) == 0
    text = capsys.readouterr().out
    s = catenary.solve(44.0, 55.0, 80.0)
    for value in (s.a, s.x0, s.tension_a, s.tension_b, s.horizontal_tension, s.vertical_b):
        assert f"{float(value):.6f}" in text
    assert f"{np.degrees(float(s.alpha)):.6f}" in text and f"{float(s.beta):.6f}" in text
    for value in (
        catenary.slack_length(44.0, 55.0),
        catenary.min_tension_length(44.0, 55.0),
        catenary.robust_length(44.0, 55.0, 0.05),
        *catenary.heave_tolerance(44.0, 55.0, 80.0, 0.05),
    ):
        assert f"{float(value):.6f}" in text
    assert "slack (dips below the winch" in text


def test_catenary_cli_json(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["catenary", "--dx", "44", "--dy", "55", "--length", "80", "--limit", "0.1", "--json"]
    assert run_cli(argv) == 0
    d = json.loads(capsys.readouterr().out)
    s = catenary.solve(44.0, 55.0, 80.0)
    assert d["tension_b"] == pytest.approx(float(s.tension_b), rel=1e-15)
    assert d["alpha_rad"] == pytest.approx(float(s.alpha), rel=1e-15)
    assert d["lengths"]["robust"] == pytest.approx(float(catenary.robust_length(44, 55, 0.1)))
    assert d["regime"].startswith("slack")
    # At the taut length the infinite tensions are JSON null, the regime "taut".
    taut = repr(float(catenary.taut_length(44.0, 55.0)))
    assert run_cli(["catenary", "--dx", "44", "--dy", "55", "--length", taut, "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["regime"] == "taut" and d["tension_b"] is None


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--dx", "44", "--dy", "55", "--length", "60"], "length must be >= the taut length"),
        (["--dx", "-1", "--dy", "55", "--length", "80"], "dx must be >= 0"),
        (["--dx", "nan", "--dy", "55", "--length", "80"], "dx must be finite"),
        (["--dx", "44", "--dy", "55", "--length", "80", "--limit", "0"], "limit must be > 0"),
    ],
)
def test_catenary_cli_bad_input_exits_2(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert run_cli(["catenary", *argv]) == 2
    captured = capsys.readouterr()
    assert message in captured.err and "Traceback" not in captured.err
    assert captured.out == ""
