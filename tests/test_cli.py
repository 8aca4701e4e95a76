"""The ``pdjax`` command line: JSON contracts, files written, one-line errors."""

import json
import math
import subprocess
import sys

import pytest

from pdjax.structures.beam import paper_beam
from pdjax.app.cli import main


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_help_lists_subcommands(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    for name in ("audit", "damping", "simulate", "modes"):
        assert name in out


def test_modes_json_contract(capsys):
    code, out, _ = run(capsys, "modes", "--structure", "beam", "--count", "5", "--json")
    assert code == 0
    data = json.loads(out)
    assert data["structure"] == "beam" and len(data["frequencies_hz"]) == 5
    # Empty drilled beam, calibrated modulus: independent check from the closed-form
    # Euler-Bernoulli value f = (βL)² √(EI/ρA) / (2π L²) with βL = 4.7300.
    beam = paper_beam()
    f1 = 4.730040745**2 * math.sqrt(float(beam.bending_stiffness) / float(beam.mass_per_length)) / (
        2 * math.pi * 0.5**2)
    assert abs(data["frequencies_hz"][0] / f1 - 1) < 1e-6


@pytest.mark.parametrize("argv, needle", [
    (["damping", "--packing", "1.5", "--json"], "packing ratio Theta = 1.5"),
    (["damping", "--diameter-mm", "3", "--json"], "particle diameter = 0.003 m"),
    (["damping", "--material", "lead", "--json"], "material = 'lead'"),
    (["damping", "--structure", "disk", "--json"], "structure = 'disk'"),
    (["damping", "--arrangement", "full", "--json"], "--partial-fraction and --point apply to --structure plate"),
    (["modes", "--count", "0"], "count = 0"),
    (["simulate", "--duration", "-1", "--out", "/tmp/pdjax-never"], "duration = -1 s"),
])
def test_bad_input_is_one_line_and_nonzero(capsys, argv, needle):
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in err, err


def test_argparse_errors_are_one_line():
    proc = subprocess.run([sys.executable, "-m", "pdjax.app.cli", "damping", "--packing", "x"], capture_output=True,
                          text=True)
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and "invalid float value" in proc.stderr


def test_simulate_writes_files(capsys, tmp_path):
    out = tmp_path / "run"
    code, stdout, _ = run(capsys, "simulate", "--empty", "--excitation", "impulse", "--amplitude", "50",
                          "--duration", "0.05", "--num-modes", "3", "--quiet", "--out", str(out))
    assert code == 0
    for name in ("timeseries.csv", "frf.csv", "ledger.json", "frf.png"):
        assert (out / name).stat().st_size > 0
    ledger = json.loads((out / "ledger.json").read_text())
    assert ledger["config"]["excitation"] == "impulse" and len(ledger["config_hash"]) == 16
    assert abs(ledger["max_ledger_residual"]) < 5e-3
    assert not list(out.glob(".tmp-*")), "temporary files left behind"
    for name in ("timeseries.csv", "frf.csv"):  # every result file carries the provenance
        first = (out / name).read_text().splitlines()[0]
        assert first.startswith("# ") and json.loads(first[2:])["config_hash"] == ledger["config_hash"]


@pytest.mark.slow
def test_damping_json_contract(capsys):
    code, out, _ = run(capsys, "damping", "--structure", "beam", "--diameter-mm", "0.5", "--packing", "0.9",
                       "--num-modes", "5", "--resolution-hz", "2", "--averages", "1", "--json")
    assert code == 0
    data = json.loads(out)
    assert {"structure", "diameter_mm", "packing", "particle_mass_kg", "modes"} <= set(data)
    assert data["diameter_mm"] == 0.5 and data["packing"] == 0.9
    assert abs(data["particle_mass_kg"] - 0.9 * 0.4321) < 1e-3
    assert [m["mode"] for m in data["modes"]] == [1, 2, 3, 4, 5]
    assert data["pdjax_version"] and data["config"]["packing"] == 0.9 and len(data["config_hash"]) == 16
    for m in data["modes"]:
        assert set(m) == {"mode", "frequency_hz", "zeta"} and 0.0 < m["zeta"] < 1.0


def test_modes_plate_json(capsys):
    code, out, _ = run(capsys, "modes", "--structure", "plate", "--count", "8", "--json")
    assert code == 0
    data = json.loads(out)
    f = data["frequencies_hz"]
    assert data["structure"] == "plate" and len(f) == 8 and f == sorted(f)
    # plain square plate: λ1 = 13.47 (Leissa, ν = 0.3); the drilled plate's holes shift it ~2 %
    d = 2e11 * 0.013**3 / (12 * (1 - 0.3**2))
    f1 = 13.47 / (2 * math.pi * 0.3**2) * math.sqrt(d / (7800 * 0.013))
    assert abs(f[0] / f1 - 1) < 0.05
    assert abs(f[3] / f[4] - 1) < 1e-9  # the square plate's repeated pair survives the symmetric holes


@pytest.mark.parametrize("text, needle", [
    ("diameter_mm = 0.3\npakcing = 0.9\n", "unknown key 'pakcing'"),
    ('diameter_mm = "big"\n', "key 'diameter_mm' must be float"),
    ("diameter_mm = \npacking = 1\n", "malformed TOML: Invalid value (at line 1"),
    ('method = "chirp"\n', "key 'method' = 'chirp' is not one of"),
])
def test_bad_config_names_key_or_line(capsys, tmp_path, text, needle):
    path = tmp_path / "run.toml"
    path.write_text(text)
    code, out, err = run(capsys, "damping", "--config", str(path), "--json")
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1
    assert needle in err and str(path) in err


def test_config_sets_defaults_and_flags_override(capsys, tmp_path):
    path = tmp_path / "run.toml"
    out = tmp_path / "run"
    path.write_text(f'empty = true\nnum_modes = 2\nexcitation = "impulse"\nduration = 0.5\nquiet = true\n'
                    f'out = "{out}"\n')
    code, _, _ = run(capsys, "simulate", "--config", str(path), "--duration", "0.02")
    assert code == 0
    config = json.loads((out / "ledger.json").read_text())["config"]
    assert config["excitation"] == "impulse" and config["num_modes"] == 2 and config["empty"] is True
    assert config["duration_s"] == 0.02  # the flag wins over the file


def test_solver_failure_is_one_line_naming_the_configuration(capsys, tmp_path):
    code, _, err = run(capsys, "simulate", "--diameter-mm", "0.5", "--packing", "0.9", "--num-modes", "2",
                       "--duration", "0.01", "--max-steps", "20", "--quiet", "--out", str(tmp_path / "x"))
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "max_steps=20" in err and "pass a larger max_steps" in err
    assert "diameter_mm=0.5, packing=0.9" in err
    assert not (tmp_path / "x").exists() or not any((tmp_path / "x").iterdir())  # nothing half-written


def test_damping_linear_route_json(capsys):
    code, out, _ = run(capsys, "damping", "--route", "linear", "--diameter-mm", "0.3", "--packing", "0.5", "--json")
    assert code == 0
    data = json.loads(out)
    assert data["route"] == "linear" and [m["mode"] for m in data["modes"]] == [1, 2, 3, 4, 5]
    assert all(0.0 < m["zeta"] < 1.0 for m in data["modes"])
