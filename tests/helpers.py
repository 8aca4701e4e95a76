"""Plain helpers and constants shared by the test-suite (fixtures live in ``conftest.py``).

Importable from every test folder as ``from helpers import ...`` (``pythonpath = ["tests"]``
in pyproject's ``[tool.pytest.ini_options]``). Importing pdjax first switches JAX to float64,
which every tolerance in the suite relies on.
"""

import csv
import json
import math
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
    for name in ("result.json", "result.csv", "provenance.json", "convergence.png", "design.png", "checkpoint.eqx"):
        assert (out / name).stat().st_size > 0
    return out, json.loads((out / "result.json").read_text())


def read_tidy_csv(path):
    """The columns of a CSV file as a bare ``pandas.read_csv(path)`` would read them, checking
    what makes that right: the first line is the header (no comment line), every row has its
    length, and each column is all numbers (floats, NaN where empty) or all text. **Returns**
    ``{name: list}``."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    assert not header[0].startswith("#"), f"{path}: a comment line before the header"
    assert len(set(header)) == len(header), f"{path}: repeated column names"
    assert all(len(r) == len(header) for r in body), f"{path}: a row of another length than the header"
    columns = {}
    for i, name in enumerate(header):
        cells = [r[i] for r in body]
        try:
            columns[name] = [math.nan if c == "" else float(c) for c in cells]
        except ValueError:
            assert not any(_is_number(c) for c in cells if c), f"{path}: column {name!r} mixes numbers and text"
            columns[name] = cells
    return columns


def _is_number(text):
    try:
        float(text)
    except ValueError:
        return False
    return True
