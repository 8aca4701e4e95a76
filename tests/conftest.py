"""Shared fixtures of the pdjax test-suite; plain helpers and constants are in ``helpers.py``
(``from helpers import ...``; the names below stay importable ``from conftest import ...``).

Importing pdjax first switches JAX to float64, which every tolerance relies on.
"""

import os

import jax
import pytest

import pdjax  # noqa: F401  (enables jax_enable_x64 before any array is created)
from helpers import BEAM_LENGTH, HOLE_DIAMETER, HOLE_RADIUS, ROOT, central_difference, run_study  # noqa: F401

assert jax.config.jax_enable_x64, "importing pdjax must enable float64"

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
