"""Every notebook in notebooks/ runs top to bottom (percent-format scripts with a jupytext
header), in its reduced form (PDJAX_NOTEBOOK_SMALL=1), each in a fresh process, headless
(MPLBACKEND=Agg: the notebooks choose no backend, so Jupyter shows their figures inline);
any error fails."""

import os
import pathlib
import subprocess
import sys

import pytest

NOTEBOOKS = sorted((pathlib.Path(__file__).parent.parent / "notebooks").glob("[0-9][0-9]_*.py"))


def test_there_are_four_notebooks():
    assert [p.name[:2] for p in NOTEBOOKS] == ["01", "02", "03", "04"]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebooks_open_as_jupytext_percent_notebooks(path):
    """The jupytext header (a comment block) that makes Jupyter open the file as a notebook,
    ``# %%`` cells, and no backend forced on the notebook's figures."""
    text = path.read_text()
    head = text.split("\n# ---\n", 1)[0] + "\n# ---\n"
    assert text.startswith("# ---\n# jupyter:\n#   jupytext:\n")
    assert "format_name: percent" in head and "formats: py:percent" in head and "kernelspec:" in head
    assert text.count("\n# %%") >= 3
    assert "matplotlib.use(" not in text


@pytest.mark.slow
def test_notebooks_run(tmp_path):
    """All four, two at a time (each is mostly single-threaded compilation)."""
    root = str(pathlib.Path(__file__).resolve().parent.parent)  # importable also without an install
    env = {**os.environ, "PDJAX_NOTEBOOK_SMALL": "1", "MPLBACKEND": "Agg",
           "PYTHONPATH": os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH", "")) if p)}
    pending, running, failures = list(NOTEBOOKS), [], []
    while pending or running:
        while pending and len(running) < 2:
            path = pending.pop(0)
            cwd = tmp_path / path.stem
            cwd.mkdir()
            running.append((path, cwd, subprocess.Popen([sys.executable, str(path)], cwd=cwd, env=env,
                                                        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                                        text=True)))
        path, cwd, proc = running.pop(0)
        _, err = proc.communicate(timeout=600)
        if proc.returncode != 0:
            failures.append(f"{path.name}: {err[-2000:]}")
        elif not list((cwd / "out" / "notebooks").glob("*.png")):
            failures.append(f"{path.name}: wrote no figure")
    assert not failures, "\n".join(failures)
