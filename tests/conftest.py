"""Shared fixtures of the pdjax test-suite; plain helpers and constants are in ``helpers.py``
(``from helpers import ...``; the names below stay importable ``from conftest import ...``).

The suite runs in JAX's float64 mode, which every tolerance relies on: switched on here before
any array is created (``import pdjax`` switches nothing), and set in the environment
(``JAX_ENABLE_X64=1``) for the Python subprocesses tests start; the tests of that contract
itself (``tests/test_architecture.py``) run their subprocesses without it. One OpenBLAS
thread, as the command line sets it (``OPENBLAS_NUM_THREADS``, docs/MODEL.md §16).
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before NumPy loads OpenBLAS
os.environ["JAX_ENABLE_X64"] = "1"  # for subprocesses; this process: below

import jax  # noqa: E402
import pytest  # noqa: E402

jax.config.update("jax_enable_x64", True)

from helpers import BEAM_LENGTH, HOLE_DIAMETER, HOLE_RADIUS, ROOT, central_difference, run_study  # noqa: E402, F401

assert jax.config.jax_enable_x64, "the test-suite runs in float64"

# In-process CLI tests must not write to the user's compilation cache (pdjax.app.cache); the
# cache's own tests run the CLI in subprocesses with an explicit environment.
os.environ.setdefault("PDJAX_NO_CACHE", "1")

#: Ritz basis of the small plate fixture (64 functions): enough for its first modes, fast.
PLATE_BASIS = 8


@pytest.fixture(scope="session")
def beam():
    """The paper's beam (``paper.paper_beam``), built once per test process."""
    from pdjax.paper.specimens import paper_beam

    return paper_beam()


@pytest.fixture(scope="session")
def plate():
    """The paper's plate on a small Ritz basis (``paper.paper_plate(basis_size=PLATE_BASIS)``)."""
    from pdjax.paper.specimens import paper_plate

    return paper_plate(basis_size=PLATE_BASIS)
