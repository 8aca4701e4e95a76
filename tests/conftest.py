"""Shared constants and helpers for the pdjax test-suite.

Importing pdjax first switches JAX to float64, which every tolerance below relies on.
"""

import json
import os

import jax

import pdjax  # noqa: F401  (enables jax_enable_x64 before any array is created)

assert jax.config.jax_enable_x64, "importing pdjax must enable float64"

# In-process CLI tests must not write to the user's compilation cache (pdjax.app.cache); the
# cache's own tests run the CLI in subprocesses with an explicit environment.
os.environ.setdefault("PDJAX_NO_CACHE", "1")

#: The paper's beam hole: 6 mm diameter, 500 mm long (Section 7).
HOLE_DIAMETER = 6e-3
HOLE_RADIUS = 0.5 * HOLE_DIAMETER
BEAM_LENGTH = 0.5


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


def central_difference(f, x, step):
    """(f(x + h) - f(x - h)) / 2h with a float step, evaluated in float64."""
    return (float(f(x + step)) - float(f(x - step))) / (2.0 * step)

