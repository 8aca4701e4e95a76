"""pdjax: differentiable particle-damping models for beams and plates.

Importing pdjax switches JAX to float64 (``jax_enable_x64``): every physical quantity in
pdjax is SI and double precision. Set it before creating any array if you use JAX directly.
"""

import jax

jax.config.update("jax_enable_x64", True)

from pdjax.material import (  # noqa: E402
    ALUMINIUM,
    STAINLESS_STEEL,
    STEEL,
    TUNGSTEN_CARBIDE,
    Material,
    internal_friction,
)
from pdjax.packing import Hole, ParticleBed  # noqa: E402

__version__ = "0.1.0"

__all__ = [
    "ALUMINIUM",
    "STAINLESS_STEEL",
    "STEEL",
    "TUNGSTEN_CARBIDE",
    "Hole",
    "Material",
    "ParticleBed",
    "internal_friction",
]
