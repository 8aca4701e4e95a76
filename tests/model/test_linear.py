"""The linearised route on the beam: unresolved modes at a node, the spectral route against the LU
route with its gradient, and the spectral solve's fallback (the beam × plate checks of the
route, the empty structure's modal FRF, the gradient and the rigid null space, are in test_system.py)."""

import math

import jax
import jax.numpy as jnp
import numpy as np

import pdjax  # noqa: F401
from pdjax.model.bands import mode_bands
from pdjax.structures.base import TestSetup
from pdjax.model.response import linear_damping
from pdjax.model.linear import linear_frf
from pdjax.bed.material import TUNGSTEN_CARBIDE
from pdjax.bed.packing import ParticleBed
from pdjax.model.system import modal_system


def _small_bed_system(beam, diameter=0.5e-3):
    """Four modes, two spheres per hole, eight shear nodes: a bed small enough to compile fast."""
    return modal_system(beam, ParticleBed(TUNGSTEN_CARBIDE, diameter, 0.9), num_modes=4, spheres_per_hole=2,
                        shear_nodes=8, pressure_scale=5.0)


def test_modes_without_a_peak_at_the_point_come_from_their_own_coordinate(beam):
    """At the beam's centre (a node of the antisymmetric modes 2 and 4) the point's fits find no
    peak (``half_power_fit`` gives NaN there); the linear route hands those modes over to their
    own coordinates (weight 0), which recover the structural ζ of every mode, with a finite
    gradient d ζ̂/d ζ ≈ 1."""
    from pdjax.model.frf import half_power_fit

    bands = mode_bands(modal_system(beam, None, num_modes=5).elastic_frequencies_hz(5))

    def damping(z):
        sys = modal_system(beam, None, num_modes=5, zeta=z, setup=TestSetup(jnp.asarray(0.01), jnp.asarray([0.25])))
        return linear_damping(sys, resolution_hz=1.0, bands=bands)

    z = np.array([0.003, 0.0025, 0.0006, 0.0011, 0.0011])
    out = damping(z)
    point = np.array([float(half_power_fit(out.freqs, out.frf, a, b)[1]) for a, b in zip(*bands)])
    assert np.isnan(point[[1, 3]]).all() and np.isfinite(point[[0, 2, 4]]).all()
    np.testing.assert_array_equal(np.asarray(out.point_weight), [1.0, 0.0, 1.0, 0.0, 1.0])
    np.testing.assert_allclose(np.asarray(out.zeta), z, rtol=5e-3)  # 1 Hz lines
    g = np.asarray(jax.jit(jax.jacfwd(lambda z: damping(z).zeta))(z))
    assert np.isfinite(g).all()
    np.testing.assert_allclose(np.diag(g), 1.0, atol=5e-3)


def test_spectral_fallback_matrices_are_the_condensed_system(beam):
    """The fallback's matrices, formed from the matrix-free product ``condensed_product``
    column by column, equal the condensed dynamic stiffness with structural and shear damping."""
    from pdjax import _linalg
    from pdjax.model.linear import apparent_masses, condensed, condensed_product

    sys = _small_bed_system(beam)
    w = 2 * math.pi * jnp.arange(150.0, 3000.0, 50.0)
    shear = 1e-3 * jnp.outer(sys.omega + 1.0, sys.omega + 2.0)
    shear = shear + shear.T
    a = _linalg.product_matrices(condensed_product, (sys, apparent_masses(sys, w), shear), w, sys.num_modes)
    ref = condensed(sys, w) + 1j * w[:, None, None] * (jnp.diag(2 * sys.zeta * sys.omega) + shear)[None]
    assert float(jnp.max(jnp.abs(a - ref))) < 1e-12 * float(jnp.max(jnp.abs(ref)))


def test_spectral_route_equals_the_lu_route_with_its_gradient(beam):
    """One eigen-expansion per pass (``spectral=True``, ``_linalg.dynamic_solve``) gives the
    FRF of an LU per line, and the same damping ratios and gradient (checked against central
    differences)."""
    sys = _small_bed_system(beam)
    f = jnp.arange(150.0, 3000.0, 1.0)
    frf, frf_lu = linear_frf(sys, f, spectral=True), linear_frf(sys, f)
    assert float(jnp.max(jnp.abs(frf - frf_lu) / jnp.abs(frf_lu))) < 1e-10
    bands = mode_bands(np.asarray(modal_system(beam, None, num_modes=4).omega)[2:6] / (2 * math.pi))

    def zeta3(diameter, spectral):
        return linear_damping(_small_bed_system(beam, diameter), modes=4, resolution_hz=1.0, bands=bands,
                              spectral=spectral)[1][2]

    fn = jax.jit(zeta3, static_argnums=1)
    d, h = 0.3e-3, 1e-7
    np.testing.assert_allclose(float(fn(d, True)), float(fn(d, False)), rtol=1e-10)
    g, g_lu = (float(jax.jit(jax.grad(zeta3), static_argnums=1)(d, s)) for s in (True, False))
    fd = (fn(d + h, True) - fn(d - h, True)) / (2 * h)
    assert abs(g / g_lu - 1) < 1e-8 and abs(g / fd - 1) < 1e-4, (g, g_lu, fd)


def test_spectral_solve_falls_back_at_critical_damping():
    """A free mass joined to a second one by a critically damped spring–dashpot: the
    relative motion's eigenvalues coalesce (a Jordan block), the eigenvector condition
    estimate exceeds ``SPECTRAL_CONDITION_LIMIT`` and the expansion alone is inaccurate;
    ``dynamic_solve`` falls back to the LU there, and matches it off critical damping, with
    its gradient."""
    from pdjax import _linalg

    m1, m2, k = 2.0, 0.5, 4.0e6
    mass = jnp.diag(jnp.array([m1, m2]))
    unit = jnp.array([[1.0, -1.0], [-1.0, 1.0]])
    null = jnp.ones((2, 1))
    split = _linalg.rigid_split(mass, null)
    w = 2 * math.pi * jnp.linspace(10.0, 2000.0, 200)
    b = jnp.ones((w.shape[0], 1), complex)
    critical = 2.0 * math.sqrt(k * m1 * m2 / (m1 + m2))

    def condensed(c, w=w):  # the first mass's dynamic stiffness, the second condensed out
        g = k + 1j * w * c
        return (g - w**2 * m1 - g**2 / (g - w**2 * m2))[:, None, None]

    def exact(c):
        return _linalg.solve(condensed(c), b)

    def solve(c):
        return _linalg.dynamic_solve(lambda c: (mass, k * unit, c * unit, null, b[0]),
                                     lambda c, w, y: condensed(c, w)[..., 0] * y, c, w)

    for c, ill in ((critical, True), (0.3 * critical, False)):
        factor, kappa = _linalg.spectral_factor(split, k * unit, c * unit)
        assert (float(kappa) > _linalg.SPECTRAL_CONDITION_LIMIT) == ill, (c, kappa)
        for load in (b, b[0]):  # one load per line, and the same load on every line
            error = float(jnp.max(jnp.abs(_linalg.spectral_apply(factor, w, load) / exact(c) - 1)))
            assert (error > 1e-9) == ill, error  # the expansion alone: inaccurate only at the coalescence
        np.testing.assert_allclose(jax.jit(solve)(c), exact(c), rtol=1e-9)
        g = jax.grad(lambda c: jnp.sum(jnp.abs(solve(c)) ** 2))(c)
        g_exact = jax.grad(lambda c: jnp.sum(jnp.abs(exact(c)) ** 2))(c)
        np.testing.assert_allclose(float(g), float(g_exact), rtol=1e-7)
