"""Plain helpers and constants shared by the test-suite (fixtures live in ``conftest.py``).

Importable from every test folder as ``from helpers import ...`` (``pythonpath = ["tests"]``
in pyproject's ``[tool.pytest.ini_options]``). Importing pdjax first switches JAX to float64,
which every tolerance in the suite relies on.
"""

import json
import pathlib

import pdjax  # noqa: F401  (enables jax_enable_x64 before any array is created)

#: The repository's root (``tests/..``): data, notebooks and validation files are found from it.
ROOT = pathlib.Path(__file__).resolve().parents[1]

#: The paper's beam hole: 6 mm diameter, 500 mm long (Section 7).
HOLE_DIAMETER = 6e-3
HOLE_RADIUS = 0.5 * HOLE_DIAMETER
BEAM_LENGTH = 0.5


def central_difference(f, x, step):
    """(f(x + h) - f(x - h)) / 2h with a float step, evaluated in float64."""
    return (float(f(x + step)) - float(f(x - step))) / (2.0 * step)


def run_study(config_text, tmp_path, capsys):
    """``pdjax optimise`` on ``config_text`` in ``tmp_path``, quietly: checks it exits 0,
    reports its improvement factor and writes every output file; **returns** (out folder,
    result.json record)."""
    from pdjax.app.cli import main

    config = tmp_path / "tiny.toml"
    config.write_text(config_text)
    out = tmp_path / "out"
    assert main(["optimise", "--config", str(config), "--out", str(out), "--quiet"]) == 0
    assert "improvement factor" in capsys.readouterr().out
    for name in ("result.json", "result.csv", "convergence.png", "design.png", "checkpoint.npz"):
        assert (out / name).stat().st_size > 0
    return out, json.loads((out / "result.json").read_text())
