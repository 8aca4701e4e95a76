"""Frictional shear between particle layers (paper Section 4.2, eqs. 8-9)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import BEAM_LENGTH as L
from helpers import HOLE_DIAMETER, central_difference
from helpers import HOLE_RADIUS as R
from hypothesis import given, settings
from hypothesis import strategies as st

from pdjax.bed.material import TUNGSTEN_CARBIDE, internal_friction
from pdjax.bed.packing import Hole, ParticleBed, fill_height, layer_spacing
from pdjax.bed.pressure import GRAVITY
from pdjax.bed.shear import loss_factor, shear_energy_per_cycle, shear_force_per_length

CURVATURE = 1e-3  # rad/m: slope amplitude A (x - L/2), |θ_a| ≤ 2.5e-4 rad, slips ~ 1e-7 m
BASE = dict(diameter=0.3e-3, packing=0.9, psi=0.625, mu_scale=1.0, wall_friction=0.3, offset=0.0,
            curvature=CURVATURE, stick=0.0, fill_start=0.0, fill_end=L, centre=0.5 * L)
ARGS = tuple(BASE)


def _build(diameter, packing, psi, mu_scale, wall_friction, fill_start, fill_end):
    bed = ParticleBed(TUNGSTEN_CARBIDE, diameter, packing, filling_ratio=psi,
                      friction=mu_scale * internal_friction(TUNGSTEN_CARBIDE, diameter), wall_friction=wall_friction)
    return bed, Hole(HOLE_DIAMETER, L, fill_start=fill_start, fill_end=fill_end)


def _energy(num):
    def energy(diameter, packing, psi, mu_scale, wall_friction, offset, curvature, stick, fill_start, fill_end,
               centre):
        bed, hole = _build(diameter, packing, psi, mu_scale, wall_friction, fill_start, fill_end)
        return shear_energy_per_cycle(bed, hole, lambda x: offset + curvature * (x - centre), num=num,
                                      stick_length=stick)
    return energy


def _force(diameter, packing, psi, mu_scale, wall_friction):
    bed, hole = _build(diameter, packing, psi, mu_scale, wall_friction, 0.0, L)
    return shear_force_per_length(bed, hole)


_E64 = jax.jit(_energy(64))
_E200 = jax.jit(_energy(200))
_E64_grid = jax.jit(jax.vmap(_energy(64)))
_E64_grad = jax.jit(jax.grad(_energy(64), argnums=tuple(range(len(ARGS)))))
_T = jax.jit(_force)


def energy(num=64, **changes):
    kw = {**BASE, **changes}
    return float((_E64 if num == 64 else _E200)(*(kw[a] for a in ARGS)))


def grads(**changes):
    kw = {**BASE, **changes}
    return dict(zip(ARGS, (float(g) for g in _E64_grad(*(kw[a] for a in ARGS)))))


def force(**changes):
    kw = {**BASE, **changes}
    return float(_T(*(kw[a] for a in ARGS[:5])))


def spacing(diameter=BASE["diameter"], psi=BASE["psi"]):
    return float(layer_spacing(psi, 0.5 * diameter))


# --------------------------------------------------------------------------- independent T


def _smoothstep(t):
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3 - 2 * t)


def test_force_per_length_independent_sum():
    """T = Σ w_i μ P_v(y_i) b(y_i), rebuilt in numpy from eq. (7') and the layer geometry."""
    d, theta = BASE["diameter"], BASE["packing"]
    s = spacing()
    h = float(fill_height(theta, R))
    y = s * np.arange(1, 257)
    y = y[y < h]
    w = _smoothstep((h - y) / s)
    depth, h0, k = 2 * R - y, 2 * R - h, 0.7 * 0.3
    ell = np.sqrt(depth * (2 * R - depth))
    p = 0.625 * 16300.0 * GRAVITY * ell / k * (1 - np.exp(-k * (depth - h0) / ell))
    mu = float(internal_friction(TUNGSTEN_CARBIDE, d))
    expected = np.sum(w * mu * p * 2 * np.sqrt(y * (2 * R - y)))
    assert force() == pytest.approx(expected, rel=1e-10)


# --------------------------------------------------------------------------- kinematics


def test_rigid_rotation_shears_nothing():
    size = CURVATURE * 0.5 * L  # same magnitude as the end slope of the linear field
    rigid = energy(offset=size, curvature=0.0)
    bending = energy()
    assert bending > 0
    assert abs(rigid) < 1e-6 * bending
    # adding a rigid rotation to a bending field changes nothing
    assert energy(offset=size) == pytest.approx(bending, rel=1e-9)


def test_uniform_curvature_matches_analytic():
    """θ_a = A (x - L/2): E = 4 T s ∫|γ| dx = 4 T s A L²/4."""
    analytic = 4.0 * force() * spacing() * CURVATURE * L**2 / 4.0
    assert energy(num=200) == pytest.approx(analytic, rel=1e-3)
    assert energy(num=64) == pytest.approx(analytic, rel=1e-3)


def test_partial_extent_uses_its_own_mean():
    """Filled over [0.1, 0.35] m with θ_a = A (x - 0.3): the mean (0.225) is removed, so γ = A (x - 0.225)."""
    a, b = 0.1, 0.35
    fill_len = b - a
    analytic = 4.0 * force() * spacing() * CURVATURE * fill_len**2 / 4.0
    e = energy(num=200, fill_start=a, fill_end=b, centre=0.3)
    assert e == pytest.approx(analytic, rel=1e-3)


_BED, _HOLE = _build(BASE["diameter"], BASE["packing"], 0.625, 1.0, 0.3, 0.0, L)
_E_quadratic = jax.jit(lambda b: shear_energy_per_cycle(_BED, _HOLE, lambda x: b * (x / L) ** 2, num=200))


def test_quadratic_slope_removes_weighted_mean():
    """θ_a = B (x/L)²: θ̄ = B/3, ∫|γ| dx = B L ∫₀¹ |u² - 1/3| du = B L · 4/(9√3)."""
    b = 1e-4
    analytic = 4.0 * force() * spacing() * b * L * 4.0 / (9.0 * math.sqrt(3.0))
    assert float(_E_quadratic(b)) == pytest.approx(analytic, rel=1e-3)


def test_coulomb_linear_in_amplitude_and_friction():
    e = energy()
    assert energy(curvature=3 * CURVATURE) == pytest.approx(3 * e, rel=1e-9)
    assert energy(curvature=-CURVATURE) == pytest.approx(e, rel=1e-12)
    assert energy(mu_scale=1.7) == pytest.approx(1.7 * e, rel=1e-12)
    assert force(mu_scale=1.7) == pytest.approx(1.7 * force(), rel=1e-12)


def test_stick_length_beyond_slip_dissipates_nothing():
    max_slip = spacing() * CURVATURE * 0.5 * L
    coulomb = energy()
    assert energy(stick=1.5 * max_slip) < 1e-12 * coulomb
    # a stick length half the peak slip: 4 T s A (L/2 - u0)², u0 = δ_y/(s A)
    delta = 0.5 * max_slip
    u0 = delta / (spacing() * CURVATURE)
    analytic = 4.0 * force() * spacing() * CURVATURE * (0.5 * L - u0) ** 2
    assert energy(num=200, stick=delta) == pytest.approx(analytic, rel=5e-4)


def test_loss_factor():
    assert float(loss_factor(2.0 * math.pi, 1.0)) == pytest.approx(1.0, rel=1e-15)
    assert float(loss_factor(3.0e-4, 0.02)) == pytest.approx(3.0e-4 / (2 * math.pi * 0.02), rel=1e-15)


# --------------------------------------------------------------------------- non-negativity


def test_non_negative_on_grid():
    d, t, p = np.meshgrid(np.linspace(0.05e-3, 1e-3, 6), np.linspace(0.05, 1.0, 6),
                          np.linspace(0.5236, 0.7405, 3), indexing="ij")
    n = d.size
    kw = {**{a: np.full(n, v) for a, v in BASE.items()}, "diameter": d.ravel(), "packing": t.ravel(),
          "psi": p.ravel()}
    e = np.asarray(_E64_grid(*(jnp.asarray(kw[a]) for a in ARGS)))
    assert np.all(np.isfinite(e))
    assert np.all(e >= 0.0)
    assert np.all(e[t.ravel() > 0.1] > 0.0)


@settings(max_examples=30, deadline=None)
@given(diameter=st.floats(0.05e-3, 1e-3), packing=st.floats(0.05, 1.0), psi=st.floats(0.5236, 0.7405),
       curvature=st.floats(-1e-2, 1e-2), offset=st.floats(-1e-3, 1e-3))
def test_non_negative_hypothesis(diameter, packing, psi, curvature, offset):
    e = energy(diameter=diameter, packing=packing, psi=psi, curvature=curvature, offset=offset)
    assert np.isfinite(e) and e >= 0.0


# --------------------------------------------------------------------------- gradients


def _frac_layers(diameter, packing, psi=0.625):
    ratio = float(fill_height(packing, R)) / spacing(diameter, psi)
    return ratio - math.floor(ratio)


@pytest.mark.parametrize("diameter, packing", [(0.3e-3, 0.9), (0.1e-3, 0.5), (0.5e-3, 0.6), (0.5e-3, 0.8)])
def test_grad_vs_fd(diameter, packing):
    assert 0.05 < _frac_layers(diameter, packing) < 0.95, "keep away from the layer kinks"
    point = dict(diameter=diameter, packing=packing)
    g = grads(**point)
    mu = float(internal_friction(TUNGSTEN_CARBIDE, diameter))
    e = energy(**point)
    for name, value in (("diameter", diameter), ("packing", packing), ("wall_friction", 0.3)):
        fd = central_difference(lambda v, name=name: energy(**{**point, name: v}), value, 1e-7 * value)
        assert g[name] == pytest.approx(fd, rel=1e-5), name
    # μ enters as mu_scale · μ(φ): dE/dμ = (dE/d scale)/μ = E/μ for Coulomb friction
    fd_mu = central_difference(lambda m: energy(**point, mu_scale=m / mu), mu, 1e-7 * mu)
    assert g["mu_scale"] / mu == pytest.approx(fd_mu, rel=1e-5)
    assert g["mu_scale"] / mu == pytest.approx(e / mu, rel=1e-9)


def test_grad_finite_at_full_packing():
    g = grads(packing=1.0)
    assert all(np.isfinite(v) for v in g.values()), g
    assert g["diameter"] != 0.0 and g["packing"] != 0.0


def test_grad_finite_at_zero_slope():
    g = grads(curvature=0.0)
    assert all(np.isfinite(v) for v in g.values()), g
    assert energy(curvature=0.0) == pytest.approx(0.0, abs=1e-30)
    # with stick regularisation as well
    g = grads(curvature=0.0, stick=1e-9)
    assert all(np.isfinite(v) for v in g.values()), g
