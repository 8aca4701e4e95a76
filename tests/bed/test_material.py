"""Internal friction μ(φ) of the particle materials (paper Tables 1–2) and Material checks."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import central_difference

from pdjax._validate import PdjaxInputError
from pdjax.bed.material import (
    ALUMINIUM,
    DIAMETER_RANGE,
    PARTICLE_MATERIALS,
    STAINLESS_STEEL,
    TUNGSTEN_CARBIDE,
    Material,
    internal_friction,
)

# Paper Table 1 (φ = 0.1 mm) and Table 2 (φ = 0.1 / 0.3 / 0.5 mm), typed in from the paper.
TABLE_1 = [(ALUMINIUM, 0.21), (STAINLESS_STEEL, 0.27), (TUNGSTEN_CARBIDE, 0.35)]
TABLE_2 = {
    "tungsten_carbide": (TUNGSTEN_CARBIDE, (0.35, 0.40, 0.47)),
    "stainless_steel": (STAINLESS_STEEL, (0.27, 0.31, 0.36)),
}
SIZES_M = (0.1e-3, 0.3e-3, 0.5e-3)

_mu_grad = jax.jit(jax.grad(internal_friction, argnums=1))
_mu_grid = jax.jit(jax.vmap(internal_friction, in_axes=(None, 0)))


@pytest.mark.parametrize("material, expected", TABLE_1, ids=lambda v: getattr(v, "name", str(v)))
def test_table_1(material, expected):
    assert abs(float(internal_friction(material, 0.1e-3)) - expected) <= 1e-12


@pytest.mark.parametrize("name", sorted(TABLE_2))
def test_table_2(name):
    material, expected = TABLE_2[name]
    for diameter, mu in zip(SIZES_M, expected):
        assert abs(float(internal_friction(material, diameter)) - mu) <= 1e-12, (name, diameter)


def test_material_registry():
    assert set(PARTICLE_MATERIALS) == {"tungsten_carbide", "stainless_steel", "aluminium"}
    assert DIAMETER_RANGE == (0.05e-3, 1.0e-3)


@pytest.mark.parametrize("material", [ALUMINIUM, STAINLESS_STEEL, TUNGSTEN_CARBIDE], ids=lambda m: m.name)
def test_monotone_and_positive_over_range(material):
    phi = jnp.linspace(*DIAMETER_RANGE, 400)
    mu = np.asarray(_mu_grid(material, phi))
    assert np.all(np.isfinite(mu))
    assert np.all(mu > 0.0)
    assert np.all(np.diff(mu) > 0.0), "mu(phi) must increase with particle size over 0.05-1 mm"


@pytest.mark.parametrize("material", [ALUMINIUM, STAINLESS_STEEL, TUNGSTEN_CARBIDE], ids=lambda m: m.name)
@pytest.mark.parametrize("diameter", [0.06e-3, 0.2e-3, 0.45e-3, 0.9e-3])
def test_grad_matches_central_difference(material, diameter):
    step = 1e-7 * diameter
    fd = central_difference(lambda d: internal_friction(material, d), diameter, step)
    ad = float(_mu_grad(material, diameter))
    assert np.isfinite(ad)
    assert ad == pytest.approx(fd, rel=1e-5)


def test_grad_is_the_lagrange_slope():
    """Independent check: the quadratic through Table 2 (WC) has slope (in 1/m) from divided differences."""
    d, c = np.array(SIZES_M), np.array([0.35, 0.40, 0.47])
    f01 = (c[1] - c[0]) / (d[1] - d[0])
    f12 = (c[2] - c[1]) / (d[2] - d[1])
    f012 = (f12 - f01) / (d[2] - d[0])
    phi = 0.25e-3
    slope = f01 + f012 * ((phi - d[0]) + (phi - d[1]))
    assert float(_mu_grad(TUNGSTEN_CARBIDE, phi)) == pytest.approx(slope, rel=1e-10)


@pytest.mark.parametrize("diameter, shown", [(2e-3, "0.002"), (-1.0, "-1")])
def test_out_of_range_diameter_raises(diameter, shown):
    with pytest.raises(PdjaxInputError) as info:
        internal_friction(TUNGSTEN_CARBIDE, diameter)
    message = str(info.value)
    assert "diameter" in message
    assert shown in message
    assert "[5e-05, 0.001]" in message
    assert " m" in message


def test_negative_density_raises():
    with pytest.raises(PdjaxInputError) as info:
        Material(-7800.0, 2e11, 0.3)
    message = str(info.value)
    assert "density" in message
    assert "-7800" in message
    assert "(0, inf" in message
    assert "kg/m^3" in message


@pytest.mark.parametrize("kwargs, name", [
    (dict(density=7800.0, youngs_modulus=0.0, poisson_ratio=0.3), "youngs_modulus"),
    (dict(density=7800.0, youngs_modulus=2e11, poisson_ratio=0.5), "poisson_ratio"),
    (dict(density=7800.0, youngs_modulus=2e11, poisson_ratio=0.3, friction_coefficients=(0.3, -0.1, 0.3)),
     "friction_coefficients"),
])
def test_other_material_fields_validated(kwargs, name):
    with pytest.raises(PdjaxInputError, match=name):
        Material(**kwargs)
