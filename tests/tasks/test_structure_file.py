"""Your own structure from a TOML file (``--config``): geometry, material, boundary, holes, beds."""

import json
import math

import numpy as np
import pytest

from pdjax.app.cli import main
from pdjax.bed.material import TUNGSTEN_CARBIDE
from pdjax.bed.packing import PSI_SETTLED

BRACKET = """
[structure]
kind = "beam"
length_mm = 400.0
width_mm = 40.0
height_mm = 20.0
boundary = "clamped-free"
structural_damping = 0.001
[structure.material]
density_kg_m3 = 7850.0
youngs_modulus_pa = 2.0e11
poisson_ratio = 0.3
[[holes]]
diameter_mm = 6.0
offset_mm = 0.0
lateral_mm = -10.0
[[holes]]
diameter_mm = 6.0
lateral_mm = 10.0
fill_start_mm = 100.0
fill_end_mm = 400.0
[bed]
material = "tungsten_carbide"
diameter_mm = 0.5
packing = 0.9
"""


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _file(tmp_path, text, name="part.toml"):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def test_a_cantilever_without_holes_has_the_classical_frequencies(capsys, tmp_path):
    text = BRACKET.split("[[holes]]")[0].replace('boundary = "clamped-free"', 'boundary = "clamped-free"\ntheory = '
                                                                              '"euler-bernoulli"')
    code, out, _ = run(capsys, "modes", "--config", _file(tmp_path, text), "--count", "3", "--json")
    assert code == 0
    f = json.loads(out)["frequencies_hz"]
    ei, mu = 2.0e11 * 0.04 * 0.02**3 / 12, 7850.0 * 0.04 * 0.02
    analytic = [bl**2 / (2 * math.pi * 0.4**2) * math.sqrt(ei / mu) for bl in (1.87510407, 4.69409113, 7.85475744)]
    np.testing.assert_allclose(f, analytic, rtol=1e-7)


@pytest.mark.slow
def test_a_user_beam_with_holes_and_a_bed_damps_above_its_host(capsys, tmp_path):
    """``damping --config``: the particle mass from the holes' filled volumes (ψ ρ Θ V), every
    ζ finite and above the host's 0.001, the file's tables in the provenance."""
    code, out, err = run(capsys, "damping", "--config", _file(tmp_path, BRACKET), "--json")
    assert code == 0, err
    data = json.loads(out)
    volume = math.pi * 0.003**2 * (0.4 + 0.3)
    assert data["particle_mass_kg"] == pytest.approx(PSI_SETTLED * float(TUNGSTEN_CARBIDE.density) * 0.9 * volume,
                                                     rel=1e-6)
    zeta = [m["zeta"] for m in data["modes"]]
    assert all(z is not None and 0.001 < z < 0.5 for z in zeta), zeta
    assert data["structure_file"].endswith("part.toml") and data["config"]["structure_file"]["structure"][
        "boundary"] == "clamped-free"
    code, out, _ = run(capsys, "damping", "--config", _file(tmp_path, BRACKET), "--packing", "0.5", "--json")
    assert code == 0 and json.loads(out)["particle_mass_kg"] == pytest.approx(data["particle_mass_kg"] * 0.5 / 0.9)


def test_a_beam_from_a_file_is_a_timoshenko_beam_by_default(capsys, tmp_path):
    """Shear and rotary inertia lower the 400 × 20 mm cantilever's modes the more the higher the
    mode, 0.2 % at mode 1 to 8 % at mode 5 (a simply supported beam's first-order estimate
    ½(βr)²(1 + E/κG), r² = h²/12, gives 0.15 % and 7.5 %; the exact Timoshenko solution is
    tested in tests/structures/test_beam.py)."""
    text = BRACKET.split("[[holes]]")[0]
    code, out, _ = run(capsys, "modes", "--config", _file(tmp_path, text), "--count", "5", "--json")
    timoshenko = np.array(json.loads(out)["frequencies_hz"])
    euler = text.replace('boundary = "clamped-free"', 'boundary = "clamped-free"\ntheory = "euler-bernoulli"')
    code, out, _ = run(capsys, "modes", "--config", _file(tmp_path, euler), "--count", "5", "--json")
    ratio = timoshenko / np.array(json.loads(out)["frequencies_hz"])
    assert code == 0 and np.all(np.diff(ratio) < 0)
    assert 0.001 < 1 - ratio[0] < 0.004 and 0.06 < 1 - ratio[-1] < 0.10


def test_a_clamped_plate_from_a_file_has_leissas_frequencies(capsys, tmp_path):
    text = """
[structure]
kind = "plate"
length_mm = 300.0
width_mm = 300.0
thickness_mm = 10.0
boundary = "clamped"
material = "steel"
theory = "kirchhoff"
"""
    code, out, _ = run(capsys, "modes", "--config", _file(tmp_path, text), "--count", "3", "--json")
    assert code == 0
    d = 2.0e11 * 0.01**3 / (12 * (1 - 0.3**2))
    lam = 2 * math.pi * np.array(json.loads(out)["frequencies_hz"]) * 0.3**2 * math.sqrt(7800.0 * 0.01 / d)
    np.testing.assert_allclose(lam, [35.992, 73.413, 73.413], rtol=5e-3)


@pytest.mark.parametrize("change, needle", [
    (("offset_mm = 0.0", "offset_mm = 8.0"), "holes[1].offset_mm = 8 mm is outside the allowed range [-6.5, 6.5] mm"),
    (("lateral_mm = 10.0", "lateral_mm = -8.0"), "holes[1] and holes[2] overlap: their wall is -4 mm, at least 0.5 mm"),
    (("fill_end_mm = 400.0", "fill_end_mm = 450.0"), "holes[2].fill_end_mm = 450 mm is outside the allowed range "
                                                     "[0, 400] mm"),
    (('boundary = "clamped-free"', 'boundary = "cantilever"'), "structure.boundary = 'cantilever' is not one of "
                                                               "'free-free', 'clamped-free'"),
    (("height_mm = 20.0", "height_mm = -2"), "structure.height_mm = -2 mm is outside the allowed range"),
    (("poisson_ratio = 0.3", "poisson_ratio = 0.7"), "structure.material.poisson_ratio = 0.7 is outside the allowed"),
    (("packing = 0.9", "packing = 1.2"), "bed.packing = 1.2 is outside the allowed range (0, 1]"),
    (("diameter_mm = 6.0\noffset_mm", "diameter_mm = 6.0\ndepth_mm = 1\noffset_mm"), "unknown key holes[1].depth_mm"),
])
def test_bad_structure_files_are_one_line_naming_the_key(capsys, tmp_path, change, needle):
    text = BRACKET.replace(*change, 1)
    assert text != BRACKET
    code, out, err = run(capsys, "damping", "--config", _file(tmp_path, text), "--json")
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "part.toml" in lines[0], err


def test_a_design_study_does_not_take_a_structure_file(capsys, tmp_path):
    code, _, err = run(capsys, "optimise", "--config", _file(tmp_path, BRACKET), "--out", str(tmp_path / "s"))
    assert code == 2 and len(err.strip().splitlines()) == 1 and "does not take a [structure] table" in err


def test_a_hole_with_its_own_bed_keeps_it(tmp_path):
    """[holes.bed] overrides [bed] for that hole only: the particle mass is each hole's own
    ψ ρ Θ V (0.3 mm at Θ = 0.5 in the second hole, the command's bed in the first); a hole of
    another material is one line (the beds share one material)."""
    from pdjax import io
    from pdjax._validate import PdjaxInputError
    from pdjax.bed.material import STAINLESS_STEEL
    from pdjax.bed.packing import ParticleBed
    from pdjax.tasks.structure_file import from_table

    text = BRACKET.replace("fill_end_mm = 400.0", "fill_end_mm = 400.0\n[holes.bed]\ndiameter_mm = 0.3\npacking = 0.5")
    specimen = from_table(io.read_toml(_file(tmp_path, text)))
    bed = ParticleBed(TUNGSTEN_CARBIDE, 0.5e-3, 0.9)
    beds = specimen.beds(bed)
    assert beds[0] is bed and float(beds[1].diameter) == 0.3e-3 and float(beds[1].packing) == 0.5
    system = specimen.system(bed, 2)
    expected = PSI_SETTLED * math.pi * 0.003**2 * float(TUNGSTEN_CARBIDE.density) * (0.9 * 0.4 + 0.5 * 0.3)
    assert float(system.particle_mass) == pytest.approx(expected, rel=1e-6)
    with pytest.raises(PdjaxInputError, match="must be one material"):
        specimen.beds(ParticleBed(STAINLESS_STEEL, 0.5e-3, 0.9))


@pytest.mark.slow
def test_a_design_study_of_your_own_beam(capsys, tmp_path):
    """``optimise`` with ``structure_file``: the study designs the file's two holes in the
    clamped bracket (its modes, ~100 Hz first, not the paper's beam's 330 Hz), within the
    budget, every constraint satisfied; the paper's fills are evaluated in its holes."""
    from helpers import run_study

    _file(tmp_path, BRACKET, "bracket.toml")
    text = ('structure_file = "bracket.toml"\nmaterials = ["tungsten_carbide"]\nsteps = 2\nstarts = 1\n'
            "time_domain = false\n")
    _, record = run_study(text, tmp_path, capsys)
    problem, optimum = record["problem"], record["optimum"]
    assert problem["holes"] == 2 and problem["hole_diameter_m"] == pytest.approx(6e-3)
    assert record["all_constraints_satisfied"] and optimum["particle_mass_kg"] <= problem["mass_budget_kg"] * (1 + 1e-9)
    assert 80.0 < optimum["frequency_hz_linear"][0] < 106.0
    assert record["config"]["structure_file"].endswith("bracket.toml") and len(record["paper_configurations"]) == 9


PLATE = """
[structure]
kind = "plate"
length_mm = 300.0
width_mm = 200.0
thickness_mm = 10.0
boundary = "clamped"
material = "steel"
[[holes]]
diameter_mm = 5.0
lateral_mm = 0.0
[bed]
material = "tungsten_carbide"
diameter_mm = 0.5
packing = 0.9
"""


def test_a_plate_of_your_own_is_simulated(capsys, tmp_path):
    """``simulate --config`` on a clamped plate with one filled hole: every test point's record,
    and the energy ledger balanced (work = stored + dissipated, to 1e-3 of the work)."""
    import pandas as pd

    out = tmp_path / "sim"
    code, _, err = run(capsys, "simulate", "--config", _file(tmp_path, PLATE), "--duration", "0.02", "--quiet",
                       "--num-modes", "4", "--out", str(out))
    assert code == 0, err
    table = pd.read_csv(out / "timeseries.csv")
    assert table["time_s"].iloc[-1] == pytest.approx(0.02, abs=2 / 25600) and len(table) > 100  # 25.6 kHz samples
    assert {f"acceleration_m_s2_point{k}" for k in range(1, 5)} <= set(table.columns)
    ledger = json.loads((out / "ledger.json").read_text())
    assert ledger["config"]["structure_file"]["structure"]["kind"] == "plate"
    assert ledger["energy_J"]["work"] > 0 and ledger["max_ledger_residual"] < 1e-3  # relative to the work done


@pytest.mark.slow
def test_a_design_study_of_your_own_plate(capsys, tmp_path):
    """``optimise`` with ``structure = "plate"`` and ``structure_file``: a clamped 300 × 200 mm
    plate with two x-holes and one y-hole (crossing at one depth) is designed on its own modes and
    test points; its one reference is every hole filled, the budget half of that, every
    constraint satisfied (a y-hole's fill within its 200 mm)."""
    from helpers import run_study

    text = PLATE.replace("lateral_mm = 0.0", "lateral_mm = -40.0\n[[holes]]\ndiameter_mm = 5.0\nlateral_mm = 40.0\n"
                                             "[[holes]]\ndiameter_mm = 5.0\ndirection = \"y\"\nlateral_mm = 30.0")
    _file(tmp_path, text, "panel.toml")
    study = ('structure = "plate"\nstructure_file = "panel.toml"\nmaterials = ["tungsten_carbide"]\nsteps = 2\n'
             "starts = 1\ntime_domain = false\nbasis_size = 6\nnum_modes = 8\nspheres_per_hole = 1\nshear_nodes = 2\n"
             "resolution_hz = 4.0\n")
    out, record = run_study(study, tmp_path, capsys)
    problem, optimum = record["problem"], record["optimum"]
    assert problem["x_holes"] == 2 and problem["hole_lengths_m"] == pytest.approx([0.3, 0.3, 0.2])
    assert set(record["paper_arrangements"]) == {"full"}
    full = record["paper_arrangements"]["full"]
    assert problem["mass_budget_kg"] == pytest.approx(0.5 * full["particle_mass_kg"], rel=1e-9)
    assert record["all_constraints_satisfied"] and optimum["particle_mass_kg"] <= problem["mass_budget_kg"] * (1 + 1e-9)
    assert optimum["physical"]["fill_end"][2] <= 0.2 + 1e-12 and len(optimum["zeta"]) == 8
    assert (out / "design.png").exists() and record["config"]["structure_file"].endswith("panel.toml")
