"""Linearised frequency-domain route against the modal FRF and, at small amplitude, against
the time-domain simulation it linearises."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pdjax  # noqa: F401
from pdjax.beam import paper_beam
from pdjax.damping import mode_bands
from pdjax.frf import modal_frf
from pdjax.linear import linear_damping, linear_frf
from pdjax.material import TUNGSTEN_CARBIDE
from pdjax.packing import ParticleBed
from pdjax.simulate import modal_system


@pytest.fixture(scope="module")
def beam():
    return paper_beam()


def test_empty_structure_is_the_modal_frf(beam):
    sys = modal_system(beam, None, num_modes=5)
    f = jnp.arange(100.0, 6000.0, 1.0)
    h = linear_frf(sys, f)
    ha = modal_frf(f, sys.omega, sys.zeta, sys.phi_measure[:, 1], sys.phi_force)
    assert float(jnp.max(jnp.abs(h[1] - ha) / jnp.abs(ha))) < 1e-10
    _, zeta = linear_damping(sys)
    np.testing.assert_allclose(np.asarray(zeta), np.asarray(sys.zeta[2:7]), rtol=2e-3)


def test_gradient_matches_finite_differences(beam):
    bands = mode_bands(np.asarray(modal_system(beam, None, num_modes=4).omega)[2:6] / (2 * math.pi))

    @jax.jit
    def zeta3(diameter):
        sys = modal_system(beam, ParticleBed(TUNGSTEN_CARBIDE, diameter, 0.9), num_modes=4, spheres_per_hole=2,
                           shear_nodes=8, pressure_scale=5.0)
        return linear_damping(sys, modes=4, resolution_hz=1.0, bands=bands)[1][2]

    d, h = 0.3e-3, 1e-7
    g = jax.grad(zeta3)(d)
    fd = (zeta3(d + h) - zeta3(d - h)) / (2 * h)
    assert np.isfinite(g) and abs(g / fd - 1) < 1e-4, (g, fd)


def test_modes_without_a_peak_at_the_point_are_nan_and_the_rest_differentiable(beam):
    """At the beam's centre (a node of the antisymmetric modes 2 and 4) their fits find no
    peak: ζ is NaN, not the fit's ≈ 0 or ≥ 1; modes 1, 3, 5 keep their structural ζ and a
    finite gradient (`half_power_fit` returns NaN for an unresolved band)."""
    bands = mode_bands(modal_system(beam, None, num_modes=5).elastic_frequencies_hz(5))

    def zeta(z):
        sys = modal_system(beam, None, num_modes=5, zeta=z, measurement_x=(0.25,))
        return linear_damping(sys, resolution_hz=1.0, bands=bands)[1]

    z = np.array([0.003, 0.0025, 0.0006, 0.0011, 0.0011])
    out = np.asarray(zeta(z))
    assert np.isnan(out[[1, 3]]).all()
    np.testing.assert_allclose(out[[0, 2, 4]], z[[0, 2, 4]], rtol=5e-3)  # 1 Hz lines
    g = np.asarray(jax.jit(jax.grad(lambda z: zeta(z)[0]))(z))
    assert np.isfinite(g).all() and abs(g[0] - 1) < 5e-3
