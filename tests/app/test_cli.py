"""The ``pdjax`` command line: JSON contracts, files written, one-line errors."""

import json
import math
import subprocess
import sys

import pytest
from helpers import read_tidy_csv

from pdjax.app.cli import main
from pdjax.paper.specimens import paper_beam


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
    (["damping", "--packing", "1.5", "--json"], "--packing = 1.5"),
    (["damping", "--diameter-mm", "3", "--json"], "--diameter-mm = 3 mm"),
    (["damping", "--material", "lead", "--json"], "--material = 'lead'"),
    (["damping", "--structure", "disk", "--json"], "--structure = 'disk'"),
    (["damping", "--arrangement", "full", "--json"], "--partial-fraction and --point apply to --structure plate"),
    (["modes", "--count", "0"], "--count = 0"),
    (["simulate", "--duration", "-1", "--out", "/tmp/pdjax-never"], "--duration = -1 s"),
    (["damping", "--out", "/dev/null"], "--out = '/dev/null' is a file, not a folder"),
    (["calibrate", "--measured", "x.uff"], "--measured FILE.uff and --cases CASES.toml go together"),
    (["calibrate", "--measured", "x.uff", "--cases", "c.toml", "--without", "0.5,1"],
     "--without, --leave-one-out and --start apply to the Table-4 calibration"),
    (["calibrate", "--measured", "/tmp/pdjax-no-such.uff", "--cases", "c.toml", "--out", "/tmp/pdjax-never"],
     "--measured = '/tmp/pdjax-no-such.uff': no such file"),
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
    for name in ("timeseries.csv", "frf.csv", "provenance.json", "ledger.json", "frf.png"):
        assert (out / name).stat().st_size > 0
    ledger = json.loads((out / "ledger.json").read_text())
    assert ledger["config"]["excitation"] == "impulse" and len(ledger["config_hash"]) == 16
    assert abs(ledger["max_ledger_residual"]) < 5e-3
    assert not list(out.glob(".tmp-*")), "temporary files left behind"
    # tidy tables, units in the column names; the provenance beside them
    series, frf = read_tidy_csv(out / "timeseries.csv"), read_tidy_csv(out / "frf.csv")
    assert list(series)[:5] == ["time_s", "force_n", "displacement_m_point1", "velocity_m_s_point1",
                                "acceleration_m_s2_point1"]
    assert list(frf)[:4] == ["frequency_hz", "accelerance_re_m_s2_per_n_point1", "accelerance_im_m_s2_per_n_point1",
                             "coherence_point1"]
    assert all(isinstance(v, float) for column in (*series.values(), *frf.values()) for v in column)
    provenance = json.loads((out / "provenance.json").read_text())
    assert provenance["config_hash"] == ledger["config_hash"] and provenance["config"] == ledger["config"]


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
        assert set(m) == {"mode", "frequency_hz", "zeta", "zeta_std", "point_weight"} and 0.0 < m["zeta"] < 1.0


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


def test_damping_linear_route_json(capsys, tmp_path):
    """ζ per mode with its uncertainty (the calibrated closure's, delta method): positive, below
    ζ itself, and absent (null) for the uncalibrated physical closure, which has none. With
    --out, the files for a test lab: the universal file's FRF at point #1, read back and fitted
    as a measurement (``calibrate --measured``), gives the reported ζ; the CSVs read bare."""
    import numpy as np
    import pandas as pd

    from pdjax import paper, uff
    from pdjax.model.bands import as_static
    from pdjax.tasks import calibration, measured

    out_dir = tmp_path / "d"
    code, out, _ = run(capsys, "damping", "--route", "linear", "--diameter-mm", "0.3", "--packing", "0.5", "--json",
                       "--out", str(out_dir))
    assert code == 0
    data = json.loads(out)
    assert data["route"] == "linear" and [m["mode"] for m in data["modes"]] == [1, 2, 3, 4, 5]
    assert all(0.0 < m["zeta"] < 1.0 for m in data["modes"])
    assert all(m["point_weight"] == 1.0 for m in data["modes"])
    assert all(0.0 < m["zeta_std"] < m["zeta"] for m in data["modes"])
    assert sorted(p.name for p in out_dir.iterdir()) == ["damping.csv", "frf.csv", "frf.png", "frf.uff",
                                                         "provenance.json"]
    table = pd.read_csv(out_dir / "damping.csv")
    np.testing.assert_allclose(table.zeta, [m["zeta"] for m in data["modes"]], rtol=1e-9)
    np.testing.assert_allclose(table.zeta_std, [m["zeta_std"] for m in data["modes"]], rtol=1e-9)
    sets = uff.read_frf(str(out_dir / "frf.uff"))
    assert [s.response_node for s in sets] == [1, 2, 3]  # one set per measurement point
    frf = pd.read_csv(out_dir / "frf.csv")
    np.testing.assert_allclose(frf.accelerance_im_m_s2_per_n_point3, sets[2].accelerance.imag, rtol=1e-8,
                               atol=1e-9 * np.abs(sets[2].accelerance).max())
    bands = calibration.beam_bands(paper.paper_beam())
    _, zeta = measured.measured_damping(sets[0], as_static(bands))
    np.testing.assert_allclose(zeta, table.zeta, rtol=1e-5)
    assert json.loads((out_dir / "provenance.json").read_text())["config_hash"] == data["config_hash"]
    code, out, _ = run(capsys, "damping", "--diameter-mm", "0.3", "--packing", "0.5", "--uncalibrated", "--json")
    assert code == 0 and all(m["zeta_std"] is None for m in json.loads(out)["modes"])


def test_a_mode_damped_into_a_flank_comes_from_its_own_coordinate(capsys):
    """0.2274 mm at Θ = 0.9604: mode 5 has no half-power peak at the point (it used to be null);
    its ζ comes from its own coordinate, said in the JSON (point_weight 0) and under the table."""
    code, out, _ = run(capsys, "damping", "--diameter-mm", "0.2274", "--packing", "0.9604", "--json")
    assert code == 0
    modes = json.loads(out)["modes"]
    assert [m["point_weight"] for m in modes] == [1.0, 1.0, 1.0, 1.0, 0.0]
    assert 0.05 < modes[4]["zeta"] < 0.5
    code, out, _ = run(capsys, "damping", "--diameter-mm", "0.2274", "--packing", "0.9604")
    assert code == 0 and "* no clear peak at the measurement point" in out


# --------------------------------------------------------------------------- --config, help, version, calibrate


def _code(argv):
    try:
        return main(list(argv))
    except SystemExit as stop:  # argparse errors and --help/--version leave through SystemExit
        return stop.code


@pytest.mark.parametrize("spelling", [["--config={}"], ["--config", "{}"]])
def test_config_is_applied_whatever_the_spelling(capsys, tmp_path, spelling):
    """``--config=F`` is ``--config F``: a packing out of range in the file is reported, not ignored."""
    path = tmp_path / "run.toml"
    path.write_text("packing = 1.5\n")
    argv = ["damping", *(a.format(path) for a in spelling), "--json"]
    code = _code(argv)
    out, err = capsys.readouterr()
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1, err
    assert "--packing = 1.5" in err


@pytest.mark.parametrize("option", ["--conf", "--confi", "--diameter", "--num-mode"])
def test_abbreviated_options_are_rejected(capsys, tmp_path, option):
    path = tmp_path / "run.toml"
    path.write_text("packing = 1.5\n")
    code = _code(["damping", option, str(path), "--json"])
    out, err = capsys.readouterr()
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1, err
    assert "unrecognized arguments" in err and option in err


@pytest.mark.parametrize("text", ["a = " + "[" * 5000 + "]" * 5000 + "\n", "a = " + "{b = " * 5000 + "1" + "}" * 5000])
@pytest.mark.parametrize("command", [["damping"], ["simulate", "--quiet", "--out", "/tmp/pdjax-never-written"]])
def test_deeply_nested_config_is_one_line(tmp_path, text, command):
    path = tmp_path / "deep.toml"
    path.write_text(text)
    proc = subprocess.run([sys.executable, "-m", "pdjax.app.cli", *command, f"--config={path}"], capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 2 and proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr[-2000:]
    assert str(path) in lines[0] and "nested too deeply" in lines[0]


@pytest.mark.parametrize("text, needle", [
    ("frobnicate = 1\n", "unknown key 'frobnicate'"),
    ("config = 'other.toml'\n", "unknown key 'config'"),
    ("num_modes = 2.5\n", "key 'num_modes' must be int"),
    ("empty = 1\n", "key 'empty' must be bool"),
    ("duration = true\n", "key 'duration' must be float"),
    ('excitation = "chirp"\n', "key 'excitation' = 'chirp' is not one of"),
    ("duration = [\n", "malformed TOML"),
])
def test_simulate_bad_config_names_file_and_key(capsys, tmp_path, text, needle):
    path = tmp_path / "sim.toml"
    path.write_text(text)
    code = _code(["simulate", "--config", str(path), "--quiet", "--out", str(tmp_path / "never")])
    out, err = capsys.readouterr()
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1, err
    assert needle in err and str(path) in err
    assert not (tmp_path / "never").exists()


def test_config_options_come_from_the_parser():
    from pdjax.app.cli import build_parser, config_options

    parser = build_parser()
    table = config_options(parser.commands["simulate"])
    assert table["duration"] == (float, None) and table["num_modes"] == (int, None)
    assert table["empty"][0] is bool and table["out"] == (str, None)
    assert table["excitation"] == (str, ("random", "harmonic", "sweep", "impulse"))
    assert "config" not in table and "help" not in table


def test_segment_required_options_from_config_or_flags(capsys, tmp_path, monkeypatch):
    import pdjax.tasks.segment

    seen = {}

    def fake(bed, frequency, gamma, **kwargs):
        seen.update(frequency=frequency, gamma=gamma)
        raise RuntimeError("stop here")

    monkeypatch.setattr(pdjax.tasks.segment, "segment_dissipation", fake)
    assert _code(["segment", "--gamma", "2"]) == 2
    assert "required: --frequency-hz" in capsys.readouterr().err
    path = tmp_path / "seg.toml"
    path.write_text("frequency_hz = 100.0\ngamma = 3\n")
    assert _code(["segment", f"--config={path}", "--gamma", "2", "--json"]) == 2
    assert "stop here" in capsys.readouterr().err
    assert seen == {"frequency": 100.0, "gamma": 2.0}  # the file's frequency, the flag's gamma


def test_version_is_the_installed_distributions(capsys):
    import importlib.metadata

    import pdjax
    from pdjax import io

    assert _code(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"pdjax {importlib.metadata.version('pdjax')}"
    assert pdjax.__version__ == importlib.metadata.version("pdjax") == io.provenance({})["pdjax_version"]


def test_every_subcommand_and_option_has_help(capsys):
    from pdjax.app.cli import build_parser

    parser = build_parser()
    assert set(parser.commands) >= {"audit", "reproduce", "calibrate", "bench", "damping", "simulate", "segment",
                                    "optimise", "modes"}
    for name, command in parser.commands.items():
        assert command.description, name
        for action in command.options:
            assert action.help, (name, action.option_strings)
        assert _code([name, "--help"]) == 0
        out = capsys.readouterr().out
        assert " ".join(command.description.split()[:4]) in " ".join(out.split()), name


def test_calibrate_is_a_subcommand_calling_calibration_run(capsys, tmp_path, monkeypatch):
    from pdjax.tasks import calibration

    calls = []

    def fake_run(out, **kwargs):
        calls.append((out, kwargs))
        return {"without": [0.5, 1.0], "closure": {}, "prediction": [0.01] * 5}

    monkeypatch.setattr(calibration, "run", fake_run)
    assert not hasattr(calibration, "main")
    start = '{"contact_modulus": 2e8, "restitution": 0.4, "pressure_scale": 1.5}'
    assert _code(["calibrate", "--without", "0.5,1.0", "--start", start, "--max-steps", "3", "--tol", "1e-5",
                  "--quiet"]) == 0
    out = capsys.readouterr().out
    assert json.loads(out.strip().splitlines()[-1])["prediction"] == [0.01] * 5  # what leave_one_out reads
    assert calls[-1] == ("pdjax/data/calibration.json",
                         {"leave_one_out_refits": False, "max_steps": 3, "tol": 1e-5, "without": (0.5, 1.0),
                          "start": {"contact_modulus": 2e8, "restitution": 0.4, "pressure_scale": 1.5},
                          "progress": calls[-1][1]["progress"]})
    assert _code(["calibrate", "--leave-one-out", "--out", str(tmp_path / "c.json")]) == 0
    assert calls[-1][0] == str(tmp_path / "c.json") and calls[-1][1]["leave_one_out_refits"] is True
    assert calls[-1][1]["without"] is None and calls[-1][1]["max_steps"] == 40
    for argv, needle in ((["--without", "0.5"], "D_MM,THETA"), (["--start", "[1]"], "JSON object"),
                         (["--max-steps", "x"], "invalid int")):
        assert _code(["calibrate", *argv]) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and needle in err, err


def test_calibration_refits_spawn_the_calibrate_subcommand(monkeypatch):
    """leave_one_out's refits run ``pdjax calibrate --without`` in fresh processes (no module main)."""
    import types

    from pdjax.tasks import calibration

    commands = []

    def fake_run(command, **kwargs):
        commands.append(command)
        return types.SimpleNamespace(returncode=0, stdout=json.dumps({"prediction": [0.02] * 5}) + "\n", stderr="")

    monkeypatch.setattr(subprocess, "run", fake_run)
    fit = types.SimpleNamespace(closure=calibration.default_start(), keys=((0.5, 1.0),))
    assert calibration.leave_one_out(fit) == {(0.5, 1.0): [0.02] * 5}
    assert commands[0][1:6] == ["-m", "pdjax.app.cli", "--no-cache", "calibrate", "--without"]
    assert commands[0][6] == "0.5,1.0"
    from pdjax.app.cli import build_parser  # the spawned command line parses

    args = build_parser().parse_args(commands[0][3:])
    assert args.func.__name__ == "_calibrate" and args.without == (0.5, 1.0)


def test_cli_runs_with_traced_checks_nan_only_while_the_cache_is_on(capsys, monkeypatch, tmp_path):
    from pdjax._validate import traced_checks
    from pdjax.app import cli

    seen = []
    monkeypatch.setattr(cli, "_modes", lambda args: seen.append(traced_checks()))
    monkeypatch.delenv("PDJAX_NO_CACHE", raising=False)
    monkeypatch.setenv("PDJAX_CACHE_DIR", str(tmp_path / "cache"))
    import jax

    before = jax.config.jax_enable_compilation_cache
    try:
        assert main(["modes"]) == 0 and main(["--no-cache", "modes"]) == 0
    finally:
        jax.config.update("jax_enable_compilation_cache", before)
    assert seen == ["nan", "default"] and traced_checks() == "default"


@pytest.mark.parametrize("jit", ["jax", "equinox"])
def test_a_traced_check_fails_with_its_own_one_line_message(jit):
    """A traced check that fails in a host callback (``--no-cache``: equinox's ``error_if``) comes
    out as its own message, not as XLA's "INTERNAL: CpuCallback error" wrapper, under ``jax.jit``
    and ``equinox.filter_jit`` alike."""
    import equinox as eqx
    import jax

    from pdjax.app.cli import _first_meaningful_line

    wrap = jax.jit if jit == "jax" else eqx.filter_jit
    check = wrap(lambda x: eqx.error_if(x, x > 0, "the fixed point did not converge"))
    with pytest.raises(Exception) as info:
        jax.block_until_ready(check(1.0))
    assert _first_meaningful_line(str(info.value)) == "the fixed point did not converge"


# --------------------------------------------------------------------------- reliability of the front door


@pytest.mark.parametrize("make, needle", [
    (lambda p: p.write_text("diameter_mm = [" + ",".join(["1"] * 200_000) + "]\n"), "... ("),
    (lambda p: p.write_bytes(bytes(range(128, 256)) * 8), "not UTF-8 text"),
    (lambda p: p.write_text("# " + "x" * (2 << 20) + "\n"), "larger than the allowed 1048576 bytes"),
])
def test_bad_config_files_are_one_short_line_naming_the_file(capsys, tmp_path, make, needle):
    path = tmp_path / "cfg.toml"
    make(path)
    code = _code(["damping", "--config", str(path), "--json"])
    out, err = capsys.readouterr()
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1, err[:500]
    assert str(path) in err and needle in err and len(err) < 400, err[:500]


def test_an_endless_config_stream_is_refused():
    """``--config /dev/zero`` reads a bounded prefix and stops (it used to exhaust memory)."""
    proc = subprocess.run([sys.executable, "-m", "pdjax.app.cli", "damping", "--config", "/dev/zero"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "/dev/zero" in proc.stderr and "larger than the allowed" in proc.stderr


def _no_work(*args, **kwargs):
    raise AssertionError("computed before checking --out")


@pytest.mark.parametrize("command, target", [
    (["simulate", "--quiet"], "pdjax.model.simulate.simulate"),
    (["optimise", "--quiet"], "pdjax.app.study.run_study"),
    (["amplitude", "--quiet"], "pdjax.tasks.amplitude.curves"),
    (["reproduce", "--quiet"], "pdjax.tasks.reproduce.reproduce"),
])
@pytest.mark.parametrize("kind", ["file", "empty", "under a file"])
def test_out_is_checked_before_any_work(capsys, monkeypatch, tmp_path, command, target, kind):
    module, name = target.rsplit(".", 1)
    monkeypatch.setattr(__import__(module, fromlist=[name]), name, _no_work)
    afile = tmp_path / "afile"
    afile.write_text("x")
    out = {"file": str(afile), "empty": "", "under a file": str(afile / "sub")}[kind]
    code = _code([*command, "--out", out])
    _, err = capsys.readouterr()
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert "--out = " in err and "computed before" not in err, err


def test_a_full_disk_leaves_no_partial_simulate_set(capsys, monkeypatch, tmp_path):
    """The figure, written last, fails: none of the four files appears, no staging is left."""
    from pdjax import io

    def full(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(io, "save_figure", full)
    out = tmp_path / "run"
    code, _, err = run(capsys, "simulate", "--empty", "--excitation", "impulse", "--amplitude", "50",
                       "--duration", "0.05", "--num-modes", "3", "--quiet", "--out", str(out))
    assert code == 2 and "No space left" in err
    assert list(out.iterdir()) == [], list(out.iterdir())


def test_simulate_hash_covers_every_option(capsys, tmp_path):
    """Every option that changes the run is in the recorded configuration and its hash."""
    common = ["simulate", "--empty", "--excitation", "impulse", "--amplitude", "50", "--duration", "0.05",
              "--num-modes", "3", "--quiet"]
    hashes = set()
    for extra in ([], ["--resolution-hz", "20"], ["--band-hz", "5000"], ["--frequency-hz", "900"],
                  ["--f1-hz", "5000"], ["--max-steps", "200000"]):
        out = tmp_path / f"run{len(hashes)}"
        assert run(capsys, *common, *extra, "--out", str(out))[0] == 0
        ledger = json.loads((out / "ledger.json").read_text())
        assert {"band_hz", "frequency_hz", "f1_hz", "resolution_hz", "max_steps"} <= set(ledger["config"])
        hashes.add(ledger["config_hash"])
    assert len(hashes) == 6


def test_ctrl_c_is_one_line_naming_resume(capsys, monkeypatch, tmp_path):
    import pdjax.app.study

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(pdjax.app.study, "run_study", interrupted)
    code = _code(["optimise", "--quiet", "--out", str(tmp_path / "o")])
    _, err = capsys.readouterr()
    assert code == 130 and err.strip() == "pdjax optimise: interrupted (continue with --resume)", err


def test_a_second_optimise_on_the_same_folder_refuses(tmp_path):
    from pdjax import io

    out, config = tmp_path / "o", tmp_path / "study.toml"
    config.write_text("frobnicate = 1\n")  # a study that got past the lock would stop here, on its config
    with io.folder_lock(str(out)):  # another process's study
        holder = subprocess.run([sys.executable, "-m", "pdjax.app.cli", "optimise", "--quiet", "--config", str(config),
                                 "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert holder.returncode == 2 and "is in use by another pdjax optimise" in holder.stderr, holder.stderr
    assert len(holder.stderr.strip().splitlines()) == 1


def test_the_top_level_help_says_what_pdjax_and_each_command_do(capsys):
    """``pdjax --help``: a description, a help text on every top-level option, and every
    command listed with its one-line summary (the per-command pages: the test above)."""
    from pdjax.app.cli import build_parser

    parser = build_parser()
    assert parser.description and len(parser.description.split()) >= 8
    for action in parser.options:
        assert action.help, action.option_strings
    with pytest.raises(SystemExit) as stop:
        parser.parse_args(["--help"])
    assert stop.value.code == 0
    out = capsys.readouterr().out
    for name in parser.commands:
        line = next((row for row in out.splitlines() if row.split()[:1] == [name]), None)
        assert line is not None, name
        following = out.splitlines()[out.splitlines().index(line) + 1].strip()
        assert len(line.split()) > 1 or following, f"{name} has no summary in pdjax --help"


@pytest.mark.slow
def test_damping_frf_route_writes_coherence_beside_each_frf(capsys, tmp_path):
    """The simulated test's files: per point an accelerance and a coherence set (γ² in [0, 1]);
    point #1's set, read back and fitted as a measurement, gives the reported ζ."""
    import numpy as np
    import pyuff

    from pdjax import paper, uff
    from pdjax.model.bands import as_static
    from pdjax.tasks import calibration, measured

    out_dir = tmp_path / "frf"
    code, out, _ = run(capsys, "damping", "--route", "frf", "--averages", "1", "--resolution-hz", "2", "--json",
                       "--out", str(out_dir))
    assert code == 0
    data = json.loads(out)
    raw = pyuff.UFF(str(out_dir / "frf.uff")).read_sets()
    assert [(r["type"], r.get("func_type"), r.get("rsp_node")) for r in raw[1:]] == [
        (58, 4, 1), (58, 6, 1), (58, 4, 2), (58, 6, 2), (58, 4, 3), (58, 6, 3)]
    coherence = np.concatenate([np.asarray(r["data"]) for r in raw[2::2]])
    assert np.all((coherence >= -1e-12) & (coherence <= 1 + 1e-9))
    bands = calibration.beam_bands(paper.paper_beam())
    _, zeta = measured.measured_damping(uff.read_frf(str(out_dir / "frf.uff"))[0],
                                        as_static(bands))
    np.testing.assert_allclose(zeta, [m["zeta"] for m in data["modes"]], rtol=1e-4)
