"""pdjax: differentiable particle-damping models for beams and plates.

Importing pdjax switches JAX to float64 (``jax_enable_x64``): every physical quantity in
pdjax is SI and double precision. Set it before creating any array if you use JAX directly.

It also sets ``OPENBLAS_NUM_THREADS=1`` unless it is set already (read when OpenBLAS loads:
import pdjax before NumPy or SciPy for it to apply). JAX's CPU eigen-decompositions and
small inverses call SciPy's OpenBLAS, whose threads fight XLA's own for the cores: one
prediction took 34–88 ms instead of 10–11 ms with another job running on a 2-core
machine (docs/MODEL.md §16). Set the variable yourself to keep OpenBLAS threaded.
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

from pdjax._validate import PdjaxInputError  # noqa: E402
from pdjax.bed.material import (  # noqa: E402
    ALUMINIUM,
    STAINLESS_STEEL,
    STEEL,
    TUNGSTEN_CARBIDE,
    Material,
    internal_friction,
)
from pdjax.bed.packing import Hole, ParticleBed  # noqa: E402
from pdjax.io import version as _version  # noqa: E402

__version__ = _version()  # pyproject.toml's, read from the installed distribution

__all__ = [
    "PdjaxInputError",
    "ALUMINIUM",
    "STAINLESS_STEEL",
    "STEEL",
    "TUNGSTEN_CARBIDE",
    "Hole",
    "Material",
    "ParticleBed",
    "internal_friction",
]
