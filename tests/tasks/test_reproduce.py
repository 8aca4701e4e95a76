"""`pdjax reproduce`, the main job: the Table-4 comparison, its files and its numbers."""

import json

import numpy as np
import pytest
from helpers import read_tidy_csv

from pdjax import paper
from pdjax.app.cli import main
from pdjax.tasks import calibration, reproduce


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    assert main(["reproduce", "--out", str(out), "--quiet"]) == 0
    return out


def test_writes_the_table_the_summary_and_the_figures(run):
    table = read_tidy_csv(run / "table4.csv")
    rows = [dict(zip(table, values)) for values in zip(*table.values())]
    assert json.loads((run / "provenance.json").read_text())["config"]["closure"]
    assert len(rows) == 45  # 3 sizes x 3 packings x 5 modes
    withheld = [r for r in rows if float(r["diameter_mm"]) == 0.3]
    assert withheld and all(np.isnan(float(r["zeta_experiment"])) for r in withheld)  # never filled in
    measured = paper.table4("experiment")
    for r in rows:
        key = (float(r["diameter_mm"]), float(r["packing"]))
        if key in measured:
            assert float(r["zeta_experiment"]) == measured[key][int(r["mode"]) - 1]
        assert 0.0 < float(r["zeta_pdjax"]) < 1.0
        assert 0.0 < float(r["zeta_pdjax_std"]) < float(r["zeta_pdjax"])  # the calibration's 1-sigma
    names = {p.name for p in run.glob("*.png")}
    assert names == {"fig17_empty_vs_filled.png", "fig18_20_frf_by_size.png", "damping_per_mode.png", "parity.png"}
    assert not list(run.glob(".tmp-*"))


def test_summary_scores_are_the_shipped_ones_and_the_trends_are_measured(run):
    summary = json.loads((run / "summary.json").read_text())
    record = calibration.record()
    assert summary["score"]["overall"] == pytest.approx(record["score"]["overall"], abs=2e-3)
    assert summary["paper_score"]["by_diameter"]["0.5"] == pytest.approx(0.095, abs=1e-3)
    assert summary["leave_one_out_score"]["overall"] == pytest.approx(record["leave_one_out"]["score"]["overall"])
    trends = summary["trends"]
    assert trends["grows_with_size"] and trends["mode5_max"] == 1.0
    shear = trends["shear_fraction"]
    assert all(shear[f"{d} mm, 100%"] > shear[f"{d} mm, 50%"] for d in (0.1, 0.3, 0.5))  # grows with packing


def test_leave_one_out_needs_recalibrate(capsys):
    assert main(["reproduce", "--leave-one-out", "--out", "unused"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "--recalibrate" in err


def synthetic_predictions(factor=1.1):
    """Predictions ``factor`` × the measurements (the paper's model where withheld), 10 % std."""
    measured, theory = paper.table4("experiment"), paper.table4("theory")
    pred = {k: {"zeta": factor * np.array(measured.get(k, theory[k])), "zeta_std": 0.1 * np.array(theory[k])}
            for k in reproduce.KEYS}
    return pred, measured, theory


def test_parity_figure_has_error_bars_leave_one_out_and_the_metric():
    from matplotlib.container import ErrorbarContainer

    pred, measured, theory = synthetic_predictions()
    loo = {k: list(1.2 * np.array(measured[k])) for k in list(measured)[:2]}
    fig = reproduce.parity_figure(pred, measured, theory, loo)
    (ax,) = fig.axes
    bars = [c for c in ax.containers if isinstance(c, ErrorbarContainer)]
    assert len(bars) == 2 * 5  # one per (visible size, mode): colour by mode, marker by size
    assert {c.lines[0].get_marker() for c in bars} == {"o", "s"}
    assert len({c.lines[0].get_color() for c in bars}) == 5
    text = "\n".join(t.get_text() for t in ax.texts)
    assert "mean |log10(ζ/ζ_exp)|" in text
    assert f"pdjax {np.log10(1.1):.3f}" in text and f"leave-one-out {np.log10(1.2):.3f}" in text
    assert f"paper's model {paper.score(theory)['overall']:.3f}" in text
    fig.draw_without_rendering()
    assert not fig.legends[0].get_window_extent().overlaps(ax.get_window_extent())


def test_damping_figure_draws_the_uncertainty_in_every_panel():
    from matplotlib.container import ErrorbarContainer

    fig = reproduce.damping_figure(*synthetic_predictions())
    assert len(fig.axes) == 9
    assert all(any(isinstance(c, ErrorbarContainer) for c in ax.containers) for ax in fig.axes)
    assert "0.5 N RMS" in fig.get_suptitle()
