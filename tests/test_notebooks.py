"""Every notebook in notebooks/ runs top to bottom (percent-format scripts, jupytext-style),
in its reduced form (PDJAX_NOTEBOOK_SMALL=1), in a fresh process; any error fails."""

import os
import pathlib
import subprocess
import sys

import pytest

NOTEBOOKS = sorted((pathlib.Path(__file__).parent.parent / "notebooks").glob("[0-9][0-9]_*.py"))


def test_there_are_four_notebooks():
    assert [p.name[:2] for p in NOTEBOOKS] == ["01", "02", "03", "04"]


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs(path, tmp_path):
    env = {**os.environ, "PDJAX_NOTEBOOK_SMALL": "1", "MPLBACKEND": "Agg"}
    proc = subprocess.run([sys.executable, str(path)], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    figures = list((tmp_path / "out" / "notebooks").glob("*.png"))
    assert figures, "the notebook wrote no figure"
