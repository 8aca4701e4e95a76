"""Vertical granular pressure in a horizontal circular hole (paper Section 4.1, eqs. 6-7)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import HOLE_RADIUS as R
from helpers import central_difference

from pdjax.bed.pressure import (
    GRAVITY,
    half_chord,
    integrate_pressure_ode,
    vertical_pressure,
    vertical_pressure_ode,
    vertical_pressure_paper,
)

RHO_B = 0.625 * 16300.0  # ψ ρ of settled tungsten carbide, kg/m³
MU_W = 0.3
K_A = 0.7
K = K_A * MU_W
SCALE = RHO_B * GRAVITY * R  # natural pressure scale, Pa

SURFACES = jnp.asarray([0.0, 0.3 * R, 1.0 * R])

# --------------------------------------------------------------------------- jitted once

_integrate = jax.jit(jax.vmap(lambda h0: integrate_pressure_ode(h0, R, RHO_B, MU_W, K_A)))
_ode = jax.jit(jax.vmap(vertical_pressure_ode, in_axes=(0, 0, None, None, None, None)))
_ode_slope = jax.jit(jax.vmap(jax.grad(vertical_pressure_ode), in_axes=(0, 0, None, None, None, None)))
_janssen = jax.jit(jax.vmap(vertical_pressure, in_axes=(0, 0, None, 0, 0, 0)))
_janssen_grads = jax.jit(jax.vmap(jax.grad(vertical_pressure, argnums=(0, 1, 3, 4, 5)),
                                  in_axes=(0, 0, None, 0, 0, 0)))
_paper = jax.jit(jax.vmap(vertical_pressure_paper, in_axes=(0, None, None, None, None)))


def janssen(h, h0=0.0, rho_b=RHO_B, mu_w=MU_W, k_a=K_A):
    """Vectorised eq. (7') evaluated through the jitted, vmapped library function."""
    h = np.atleast_1d(np.asarray(h, float))
    h, h0, rho_b, mu_w, k_a = (jnp.asarray(x) for x in np.broadcast_arrays(h, h0, rho_b, mu_w, k_a))
    return np.asarray(_janssen(h, h0, R, rho_b, mu_w, k_a))


def janssen_numpy(h, h0, rho_b=RHO_B, k=K, a=GRAVITY):
    """Independent numpy transcription of eq. (7')."""
    ell = np.sqrt(h * (2 * R - h))
    return rho_b * a * ell / k * (1.0 - np.exp(-k * (h - h0) / ell))


# --------------------------------------------------------------------------- eq. (6') ODE


def test_integrated_ode_matches_closed_form():
    depth, p = (np.asarray(a) for a in _integrate(SURFACES))
    assert depth.shape == p.shape == (3, 65)
    for i, h0 in enumerate(np.asarray(SURFACES)):
        assert depth[i, 0] == pytest.approx(h0, abs=1e-15)
        assert depth[i, -1] == pytest.approx(2 * R, rel=1e-14)
        closed = np.asarray(_ode(jnp.asarray(depth[i]), jnp.full(65, h0), R, RHO_B, MU_W, K_A))
        assert p[i, 0] == 0.0 and abs(closed[0]) < 1e-14 * SCALE
        np.testing.assert_allclose(p[i, 1:], closed[1:], rtol=1e-8)
        assert np.all(p[i, 1:] > 0)


def test_closed_form_satisfies_eq_6prime():
    h0 = np.array([0.0, 0.0, 0.0, 0.3 * R, 0.3 * R, R, R])
    h = np.array([0.05 * R, 0.7 * R, 1.8 * R, 0.5 * R, 1.5 * R, 1.2 * R, 1.95 * R])
    p = np.asarray(_ode(jnp.asarray(h), jnp.asarray(h0), R, RHO_B, MU_W, K_A))
    slope = np.asarray(_ode_slope(jnp.asarray(h), jnp.asarray(h0), R, RHO_B, MU_W, K_A))
    rhs = RHO_B * GRAVITY - K * p / np.sqrt(h * (2 * R - h))
    np.testing.assert_allclose(slope, rhs, rtol=1e-8, atol=1e-8 * RHO_B * GRAVITY)
    # boundary condition P(h0) = 0
    assert np.allclose(np.asarray(_ode(jnp.asarray(h0), jnp.asarray(h0), R, RHO_B, MU_W, K_A)), 0.0,
                       atol=1e-12 * SCALE)


def test_ode_solution_does_not_vanish_at_bottom():
    """Documents the departure from the paper's text: eq. (6) does not give P_v(2R) = 0."""
    bottom = np.asarray(_ode(jnp.full(3, 2 * R), SURFACES, R, RHO_B, MU_W, K_A))
    assert np.all(bottom > 0.5 * SCALE), bottom
    _, p = _integrate(SURFACES)
    assert np.all(np.asarray(p)[:, -1] > 0.5 * SCALE)
    # full hole: P(2R) = ρ_b g R (1 + e^{-kπ}) / (1 + k²)
    assert bottom[0] == pytest.approx(SCALE * (1 + math.exp(-K * math.pi)) / (1 + K**2), rel=1e-12)


# --------------------------------------------------------------------------- eq. (7') Janssen


def test_janssen_independent_transcription():
    h = np.linspace(0.05, 1.95, 20) * R
    for h0 in (0.0, 0.02 * R):
        np.testing.assert_allclose(janssen(h, h0), janssen_numpy(h, h0), rtol=1e-12)


@pytest.mark.parametrize("h0", [0.0, 0.3 * R, 1.0 * R])
def test_janssen_free_surface(h0):
    assert janssen(h0, h0)[0] == 0.0
    assert np.all(janssen(np.linspace(0.0, h0, 5), h0) == 0.0)  # nothing above the free surface
    dh = 1e-3 * R
    p = janssen(h0 + dh, h0)[0]
    assert p == pytest.approx(RHO_B * GRAVITY * dh, rel=0.01)  # hydrostatic just below


@pytest.mark.parametrize("h0", [0.0, 0.3 * R])
def test_janssen_increases_over_upper_half(h0):
    h = np.linspace(h0, R, 200)
    p = janssen(h, h0)
    assert np.all(np.diff(p) > 0)
    assert np.all(p <= RHO_B * GRAVITY * (h - h0) * (1 + 1e-12))  # never above hydrostatic


def test_janssen_vanishes_at_bottom():
    for h0 in (0.0, 0.3 * R, R):
        assert abs(janssen(2 * R, h0)[0]) < 1e-12 * SCALE


def test_janssen_linear_in_density_and_decreasing_in_wall_friction():
    h = np.array([0.3 * R, R, 1.7 * R])
    base = janssen(h)
    np.testing.assert_allclose(janssen(h, rho_b=2.5 * RHO_B), 2.5 * base, rtol=1e-13)
    for hi in h:
        mus = np.linspace(0.05, 0.9, 30)
        p = janssen(np.full_like(mus, hi), mu_w=mus)
        assert np.all(np.diff(p) < 0)


def test_janssen_finite_values_and_grads_at_singular_points():
    #         h=0 full   h=2R full   h=2R partial   free surface 0.3R   free surface R
    h = jnp.asarray([0.0, 2 * R, 2 * R, 0.3 * R, 1.0 * R])
    h0 = jnp.asarray([0.0, 0.0, 0.3 * R, 0.3 * R, 1.0 * R])
    ones = jnp.ones(5)
    vals = np.asarray(_janssen(h, h0, R, RHO_B * ones, MU_W * ones, K_A * ones))
    assert np.all(np.isfinite(vals))
    grads = _janssen_grads(h, h0, R, RHO_B * ones, MU_W * ones, K_A * ones)
    for name, g in zip(("depth", "surface_depth", "bulk_density", "wall_friction", "K_a"), grads):
        assert np.all(np.isfinite(np.asarray(g))), (name, g)


@pytest.mark.parametrize("h, h0", [(0.5 * R, 0.0), (1.3 * R, 0.0), (1.9 * R, 0.2 * R), (1.5 * R, R)])
def test_janssen_grad_vs_fd(h, h0):
    g_h, g_h0, g_rho, g_mu, g_k = (float(np.asarray(g)[0]) for g in _janssen_grads(
        jnp.asarray([h]), jnp.asarray([h0]), R, jnp.asarray([RHO_B]), jnp.asarray([MU_W]), jnp.asarray([K_A])))
    fd_mu = central_difference(lambda m: janssen(h, h0, mu_w=m)[0], MU_W, 1e-7 * MU_W)
    fd_h = central_difference(lambda x: janssen(x, h0)[0], h, 1e-7 * h)
    assert g_mu == pytest.approx(fd_mu, rel=1e-5)
    assert g_h == pytest.approx(fd_h, rel=1e-5)
    assert g_rho == pytest.approx(janssen(h, h0)[0] / RHO_B, rel=1e-12)
    assert g_k * K_A == pytest.approx(g_mu * MU_W, rel=1e-10)  # depends on K_a μ_w only


# --------------------------------------------------------------------------- eq. (7) as printed


def test_paper_formula_vanishes_at_ends():
    p = np.asarray(_paper(jnp.asarray([0.0, 2 * R]), R, 16300.0, MU_W, K_A))
    assert np.all(p == 0.0)
    mid = float(_paper(jnp.asarray([R]), R, 16300.0, MU_W, K_A)[0])
    assert mid == pytest.approx(R / K * (16300.0 - math.exp(-K)), rel=1e-12)


def test_half_chord():
    assert float(half_chord(R, R)) == pytest.approx(R, rel=1e-15)
    assert float(half_chord(0.0, R)) == 0.0 and float(half_chord(2 * R, R)) == 0.0
