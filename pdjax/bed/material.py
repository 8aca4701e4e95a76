"""Materials of particles and structures, and the particles' internal friction μ(φ).

Sources: density of tungsten carbide and the friction coefficients of Tables 1–2 are the
paper's; elastic constants are handbook values (see docs/MODEL.md, "Materials").
"""

import equinox as eqx
from jaxtyping import Array, Float

from pdjax._validate import check_range

#: Paper defaults (Section 3.2): particle–wall friction and pressure correlation coefficient.
WALL_FRICTION = 0.3
PRESSURE_COEFFICIENT = 0.7

#: Particle sizes over which μ(φ) is defined (paper, Section 3: 0.05–1 mm), in m.
DIAMETER_RANGE = (0.05e-3, 1.0e-3)


class Material(eqx.Module):
    """An isotropic material.

    **Fields** (all float64 arrays, SI): ``density`` kg/m³; ``youngs_modulus`` Pa;
    ``poisson_ratio``; ``friction_diameters`` (3,) m and ``friction_coefficients`` (3,):
    the internal friction coefficient of a bed of this material's particles measured at
    three diameters (Tables 1–2). ``name`` is a label only.
    """

    density: Float[Array, ""]
    youngs_modulus: Float[Array, ""]
    poisson_ratio: Float[Array, ""]
    friction_diameters: Float[Array, "3"]
    friction_coefficients: Float[Array, "3"]
    name: str = eqx.field(static=True, default="material")

    def __init__(self, density, youngs_modulus, poisson_ratio, friction_diameters=(0.1e-3, 0.3e-3, 0.5e-3),
                 friction_coefficients=(0.3, 0.3, 0.3), name="material"):
        self.density = check_range(density, "density", 0.0, lo_open=True, unit="kg/m^3")
        self.youngs_modulus = check_range(youngs_modulus, "youngs_modulus", 0.0, lo_open=True, unit="Pa")
        self.poisson_ratio = check_range(poisson_ratio, "poisson_ratio", -1.0, 0.5, lo_open=True, hi_open=True)
        self.friction_diameters = check_range(friction_diameters, "friction_diameters", 0.0, lo_open=True, unit="m")
        self.friction_coefficients = check_range(friction_coefficients, "friction_coefficients", 0.0, lo_open=True)
        self.name = name

    @property
    def contact_modulus(self):
        """``E / (1 - ν²)``, this body's share of the Hertz contact modulus, Pa."""
        return self.youngs_modulus / (1.0 - self.poisson_ratio**2)


def internal_friction(material: Material, diameter) -> Float[Array, "..."]:
    """Internal friction coefficient μ of a particle bed, a smooth function of diameter.

    The quadratic (in φ) through the material's three measured points: it reproduces
    Tables 1–2 exactly there, is C∞ and monotone over the tabulated range.

    **Arguments:** ``material``; ``diameter`` particle diameter φ in m, within
    ``DIAMETER_RANGE`` (0.05–1 mm). **Returns** μ (dimensionless).
    """
    phi = check_range(diameter, "diameter", *DIAMETER_RANGE, unit="m")
    d = material.friction_diameters
    c = material.friction_coefficients
    mu = 0.0
    for i in range(3):
        basis = 1.0
        for j in range(3):
            if j != i:
                basis = basis * (phi - d[j]) / (d[i] - d[j])
        mu = mu + c[i] * basis
    return mu


_SIZES = (0.1e-3, 0.3e-3, 0.5e-3)

#: Tungsten carbide (WC–Co): density from the paper, E and ν handbook values.
TUNGSTEN_CARBIDE = Material(16300.0, 600e9, 0.22, _SIZES, (0.35, 0.40, 0.47), name="tungsten_carbide")
#: Stainless steel (AISI 304 class): Tables 1–2 friction.
STAINLESS_STEEL = Material(7900.0, 193e9, 0.29, _SIZES, (0.27, 0.31, 0.36), name="stainless_steel")
#: Aluminium: Table 1 gives μ only at 0.1 mm; the size dependence is taken from stainless
#: steel, scaled by 0.21/0.27 (see docs/MODEL.md).
ALUMINIUM = Material(2700.0, 70e9, 0.33, _SIZES, tuple(0.21 / 0.27 * m for m in (0.27, 0.31, 0.36)),
                     name="aluminium")
#: The paper's beam and plate steel (Section 7).
STEEL = Material(7800.0, 2.0e11, 0.3, name="steel")

PARTICLE_MATERIALS = {m.name: m for m in (TUNGSTEN_CARBIDE, STAINLESS_STEEL, ALUMINIUM)}
