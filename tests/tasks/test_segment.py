"""Reduced hole-segment model (pdjax.tasks.segment): physics checks and the DEM reference band."""

import json
import math
import os
import shutil
import subprocess

import numpy as np
import pytest
from helpers import ROOT

from pdjax.model.results import RESULTS
from pdjax.app.cli import main
from pdjax.bed.material import TUNGSTEN_CARBIDE
from pdjax.bed.packing import ParticleBed
from pdjax.tasks.segment import segment_dissipation, segment_response

DATA = str(ROOT / "pdjax" / "data" / "dem_segment.json")
DEM_DIR = str(ROOT / "validation" / "dem")
#: Factor within which the reduced model is claimed to match the DEM (issue 10).
BAND = 1.5


def bed(packing, diameter=0.5e-3):
    return ParticleBed(TUNGSTEN_CARBIDE, diameter, packing)


def test_ledger_closes_with_bouncing():
    _, r, _ = segment_response(bed(0.9), 1792.0, 10.0)
    assert bool(r.status == RESULTS.successful)
    assert float(r.dissipated[-1]) > 0.5 * float(r.work[-1]) > 0  # it bounces and dissipates
    assert float(np.max(np.abs(r.ledger_residual()))) < 1e-6


def test_below_one_g_with_a_gap_dissipates_almost_nothing():
    # Γ < 1, Θ < 1, well below the contact resonance (~2 kHz): the sphere rides on its contact
    # and never reaches the top; only the contact's small elastic oscillation is damped, a
    # linear viscous loss ∝ A² ∝ Γ², and the sphere's in-phase mass is its own (slightly
    # amplified below resonance, 1/(1 − (f/f_c)²)).
    low = segment_dissipation(bed(0.5), 332.0, 0.3)
    mid = segment_dissipation(bed(0.5), 332.0, 0.5)
    bouncing = segment_dissipation(bed(0.5), 332.0, 3.0)
    assert 0 < mid["mechanisms"]["impact"] < 1e-3 * bouncing["mechanisms"]["impact"]
    assert mid["mechanisms"]["impact"] / low["mechanisms"]["impact"] == pytest.approx((0.5 / 0.3) ** 2, rel=0.05)
    assert 1.0 < low["effective_mass_per_m"] / low["bed_mass_per_m"] < 1.05


def test_elastic_contacts_dissipate_nothing():
    r = segment_dissipation(bed(0.9), 1792.0, 10.0, restitution=1.0)
    assert abs(r["mechanisms"]["impact"]) < 1e-8 * r["bed_mass_per_m"] * (10 * 9.81 / (2 * math.pi * 1792)) ** 2


def test_rigid_translation_does_not_shear():
    r = segment_dissipation(bed(1.0), 4425.0, 3.0)
    assert r["mechanisms"]["shear"] == 0.0
    assert r["dissipation_per_cycle_per_m"] == r["mechanisms"]["impact"] > 0


def _dem():
    with open(DATA) as f:
        return json.load(f)


def test_dem_routes_agree():
    for p in _dem()["points"]:
        a, b = p["dissipation_wall_force"], p["dissipation_momentum"]
        assert abs(a - b) <= max(0.05 * abs(a), 3 * p["stderr_wall_force"]), p


def test_model_within_band_of_dem_where_claimed():
    data = _dem()
    claimed = [p for p in data["points"] if p.get("agreement_claimed")]
    assert claimed, "the shipped DEM data claims agreement nowhere"
    for p in claimed:
        m = segment_dissipation(bed(p["theta"], p["diameter_mm"] * 1e-3), p["frequency_hz"], p["gamma"])
        ratio = m["dissipation_per_cycle_per_m"] / p["dissipation_wall_force"]
        assert 1 / BAND <= ratio <= BAND, (p["frequency_hz"], p["gamma"], p["theta"], ratio)


def test_cli_json_contract(capsys):
    code = main(["segment", "--diameter-mm", "0.5", "--packing", "0.9", "--frequency-hz", "1792", "--gamma", "3",
                 "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    assert set(out["mechanisms"]) == {"impact", "shear"}
    assert out["dissipation_per_cycle_per_m"] == pytest.approx(sum(out["mechanisms"].values()))


@pytest.mark.parametrize("argv, needle", [
    (["--frequency-hz", "0", "--gamma", "3"], "--frequency-hz = 0 Hz"),
    (["--frequency-hz", "1792", "--gamma", "-1"], "gamma (peak wall acceleration / g) = -1"),
    (["--frequency-hz", "1792", "--gamma", "3", "--packing", "1.2"], "--packing = 1.2"),
    (["--frequency-hz", "1792", "--gamma", "3", "--restitution", "1.5"], "--restitution = 1.5"),
    (["--frequency-hz", "1792", "--gamma", "3", "--contact-modulus", "-1"], "--contact-modulus = -1 Pa"),
])
def test_cli_bad_input_one_line(capsys, argv, needle):
    code = main(["segment", "--json", *argv])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], err


@pytest.mark.skipif(shutil.which("liggghts") is None, reason="LIGGGHTS not installed (CI does not install it)")
def test_dem_deck_smoke(tmp_path):
    """The settling deck runs: a handful of spheres dropped into a short periodic hole."""
    import sys

    sys.path.insert(0, DEM_DIR)
    from cylinder_stl import cylinder_stl

    stl = tmp_path / "hole.stl"
    stl.write_text(cylinder_stl(3e-3, 3e-3, 64))
    variables = {"L": 3e-3, "R": 3e-3, "d": 5e-4, "N": 40, "E": 5e9, "nu": 0.25, "e": 0.6, "mu": 0.4, "dt": 2e-7,
                 "stl": stl, "gfill": 196.2, "seed": 49979687, "every": 1000, "fillsteps": 2000, "settlesteps": 500,
                 "rfile": tmp_path / "s.restart", "ofile": tmp_path / "s.dump"}
    cmd = ["liggghts", "-echo", "none", "-log", str(tmp_path / "log")]
    for k, v in variables.items():
        cmd += ["-var", k, str(v)]
    proc = subprocess.run(cmd + ["-in", "in.settle"], cwd=DEM_DIR, check=False, capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0, proc.stdout[-500:]
    rows = np.loadtxt(tmp_path / "s.dump", skiprows=9)
    assert rows.shape == (40, 6)
    assert np.all(np.hypot(rows[:, 2], rows[:, 3]) < 3e-3)  # inside the hole
