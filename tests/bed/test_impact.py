"""Sphere-wall impacts: smoothed Hertz contact with Tsuji damping (paper Section 5)."""

import functools
import math

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import HOLE_RADIUS as R

from pdjax._validate import PdjaxInputError
from pdjax.bed.impact import CONTACT_SMOOTHING as W
from pdjax.bed.impact import (
    contact_force,
    damping_coefficient,
    effective_modulus,
    equivalent_spheres,
    hertz_stiffness,
    wall_contact_count,
)
from pdjax.bed.material import STEEL, TUNGSTEN_CARBIDE, Material
from pdjax.bed.packing import Hole, ParticleBed, fill_height, particle_mass

BED = ParticleBed(TUNGSTEN_CARBIDE, 0.5e-3, 0.5)
HOLE = Hole(6e-3, 0.5)
SPHERES = equivalent_spheres(BED, HOLE, STEEL, count=5, restitution=0.6)
K, M = float(SPHERES.stiffness), float(SPHERES.mass)
START = 1e-6  # m of free flight before contact (1e5 smoothing lengths)


def hertz_contact_time(v0):
    """Elastic Hertz contact duration 2.87 (m² / (R E*² v0))^(1/5), with (4/3) E* √R = k."""
    return 2.87 * (M**2 / ((0.75 * K) ** 2 * v0)) ** 0.2


def _simulate(restitution, u0, v0, t1):
    """One sphere against the hole wall (wall fixed, no gravity); returns (u, v) at t1."""
    spheres = equivalent_spheres(BED, HOLE, STEEL, count=5, restitution=restitution)

    def rhs(t, y, args):
        u, v = y
        return jnp.stack([v, spheres.wall_force(u, v) / spheres.mass])

    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(rhs), diffrax.Tsit5(), 0.0, t1, 1e-4 * t1, jnp.stack([u0, v0]),
        saveat=diffrax.SaveAt(t1=True), stepsize_controller=diffrax.PIDController(rtol=1e-9, atol=1e-15),
        max_steps=20000,
    )
    return sol.ys[-1]


_simulate_many = jax.jit(jax.vmap(_simulate))


#: Every simulated impact, run in one vmapped, jitted call: (restitution, speed m/s, top wall?).
CASES = [(0.3, 0.05, False), (0.5, 0.05, False), (0.7, 0.05, False), (0.95, 0.05, False), (1.0, 0.05, False),
         (0.6, 0.01, False), (0.6, 0.5, False), (0.6, 0.05, True)]


@functools.lru_cache(maxsize=1)
def _bounces():
    e, v, top = (np.array(c, dtype=float) for c in zip(*CASES))
    gap = float(SPHERES.gap)
    u0 = np.where(top > 0, gap - START, START)
    v_in = np.where(top > 0, v, -v)
    t1 = START / v + 4.0 * np.array([hertz_contact_time(s) for s in v])
    y = np.asarray(_simulate_many(jnp.asarray(e), jnp.asarray(u0), jnp.asarray(v_in), jnp.asarray(t1)))
    # out of contact (> 1e4 smoothing lengths clear of the wall) and moving away from it at t1
    clear = np.where(top > 0, gap - y[:, 0], y[:, 0]) > 0.1 * START
    assert np.all(clear) and np.all(y[:, 1] * v_in < 0), "the sphere must have left the wall before t1"
    return {case: -y[i, 1] / v_in[i] for i, case in enumerate(CASES)}


def bounce(restitution, speed, top=False):
    """Measured restitution -v_out/v_in of the simulated impact."""
    return _bounces()[(restitution, speed, top)]


# --------------------------------------------------------------------------- simulated impacts


@pytest.mark.parametrize("target", [0.3, 0.5, 0.7, 0.95])
def test_measured_restitution_matches_input(target):
    assert bounce(target, 0.05) == pytest.approx(target, rel=0.05)


def test_top_wall_restitution():
    assert bounce(0.6, 0.05, top=True) == pytest.approx(0.6, rel=0.05)


def test_elastic_impact_conserves_energy():
    assert bounce(1.0, 0.05) ** 2 == pytest.approx(1.0, rel=1e-6)


def test_restitution_independent_of_velocity():
    slow, fast = bounce(0.6, 0.01), bounce(0.6, 0.5)
    assert slow == pytest.approx(fast, rel=0.02)
    assert slow == pytest.approx(0.6, rel=0.05)


# --------------------------------------------------------------------------- contact law

_force = jax.jit(jax.vmap(contact_force, in_axes=(0, 0, None, None, None)))
_force_grads = jax.jit(jax.vmap(jax.grad(contact_force, argnums=(0, 1, 2, 3)), in_axes=(0, 0, None, None, None)))


def test_contact_force_negligible_when_separated_at_rest_or_receding():
    sep = -np.array([20.0, 50.0, 1e3, 1e5]) * W
    for rate in (0.0, -0.05, -0.5):
        f = np.asarray(_force(jnp.asarray(sep), jnp.full(4, rate), K, M, 0.6))
        assert np.all(f >= 0.0) and np.all(f < 1e-6), (rate, f)


def test_contact_force_negligible_when_separated_and_approaching():
    """> 20 smoothing lengths away, a sphere approaching at impact speed feels < 1e-6 N.

    Guards the damping gate: with the bare α√(mk) δ̃^{1/4} δ̇ term (δ̃ = softplus ≈ w e^{-x/w}), the
    force decayed only like exp(-x/(4w)) ahead of contact and was ≈ 3e-3 N at x = 20 w, δ̇ = 0.05 m/s.
    """
    sep = -np.array([20.0, 30.0, 1e3]) * W
    for rate in (0.05, 0.5):
        f = np.asarray(_force(jnp.asarray(sep), jnp.full(3, rate), K, M, 0.6))
        assert np.all(f < 1e-6), f"contact force at {sep / W} smoothing lengths, approaching at {rate} m/s: {f} N"


def test_contact_force_hertz_in_contact():
    delta = np.array([1e-8, 1e-7, 1e-6])
    f = np.asarray(_force(jnp.asarray(delta), jnp.zeros(3), K, M, 0.6))
    np.testing.assert_allclose(f, K * delta**1.5, rtol=1e-4)


def test_contact_force_continuous_and_differentiable_at_zero():
    eps = 1e-3 * W
    x = np.array([-eps, 0.0, eps])
    f = np.asarray(_force(jnp.asarray(x), jnp.zeros(3), K, M, 0.6))
    assert np.all(np.isfinite(f))
    assert f[1] == pytest.approx(K * (W * math.log(2.0)) ** 1.5, rel=1e-12)  # k (w log 2)^{3/2}
    grads = _force_grads(jnp.zeros(2), jnp.array([0.0, 0.05]), K, M, 0.6)
    for g in grads:
        assert np.all(np.isfinite(np.asarray(g)))
    g_pen, g_rate = (np.asarray(g) for g in grads[:2])
    assert np.all(g_pen > 0) and np.all(g_rate > 0)
    # continuous and differentiable across 0: the central difference matches the gradient
    assert (f[2] - f[0]) / (2 * eps) == pytest.approx(float(g_pen[0]), rel=1e-5)
    # d/dδ [k δ̃^{3/2}] at 0 = 1.5 k (w log 2)^{1/2} · sigmoid(0)
    assert float(g_pen[0]) == pytest.approx(1.5 * K * math.sqrt(W * math.log(2.0)) * 0.5, rel=1e-10)


def test_damping_coefficient_elastic_is_zero():
    """Currently FAILS (α(1) ≈ 1.9e-12): the α = 0 row of the RK4 table gives e = 1 + 2.6e-12, not 1."""
    assert float(damping_coefficient(1.0)) == 0.0


def test_damping_coefficient_monotone():
    e = np.linspace(0.1, 1.0, 50)
    alpha = np.asarray(jax.vmap(damping_coefficient)(jnp.asarray(e)))
    assert np.all(np.isfinite(alpha)) and np.all(alpha >= 0)
    assert np.all(np.diff(alpha) < 0), "lower restitution must need more damping"
    assert float(damping_coefficient(1.0)) < 1e-10


def test_hertz_stiffness_and_effective_modulus():
    assert float(hertz_stiffness(1.7e11, 1.5e-3)) == pytest.approx(4.0 / 3.0 * 1.7e11 * math.sqrt(1.5e-3), rel=1e-15)
    for mat in (STEEL, TUNGSTEN_CARBIDE, Material(2700.0, 70e9, 0.33)):
        e, nu = float(mat.youngs_modulus), float(mat.poisson_ratio)
        assert float(effective_modulus(mat, mat)) == pytest.approx(e / (2 * (1 - nu**2)), rel=1e-14)
    e_star = 1.0 / ((1 - 0.22**2) / 600e9 + (1 - 0.3**2) / 2.0e11)
    assert float(effective_modulus(TUNGSTEN_CARBIDE, STEEL)) == pytest.approx(e_star, rel=1e-14)
    # Θ = 1/2 wets half the perimeter, πR, over a fifth of the hole; the particles cover it
    # at ψ and each contact is Hertzian with the particle's radius.
    contacts = float(BED.filling_ratio) * math.pi * R * 0.5 / 5 / (math.pi * 0.25e-3**2)
    assert K == pytest.approx(contacts * 4.0 / 3.0 * e_star * math.sqrt(0.25e-3), rel=1e-12)


@pytest.mark.parametrize("packing, arc", [(0.5, math.pi), (1.0, 2.0 * math.pi)])
def test_wall_contact_count_closed_forms_and_finite_gradient(packing, arc):
    bed = ParticleBed(TUNGSTEN_CARBIDE, 0.3e-3, packing)
    n = float(wall_contact_count(bed, HOLE, 4))
    assert n == pytest.approx(float(bed.filling_ratio) * arc * R * 0.5 / 4 / (math.pi * 0.15e-3**2), rel=1e-5)
    grads = jax.grad(lambda d, p: wall_contact_count(ParticleBed(TUNGSTEN_CARBIDE, d, p), HOLE, 4),
                     argnums=(0, 1))(0.3e-3, packing)
    assert all(np.isfinite(float(g)) for g in grads)
    assert float(grads[0]) == pytest.approx(-2.0 * n / 0.3e-3, rel=1e-9)  # n ∝ d⁻²


def test_equivalent_spheres_geometry():
    h = float(fill_height(0.5, R))
    assert float(SPHERES.diameter) == pytest.approx(R, rel=1e-14)  # Θ = 0.5: H = R
    assert float(SPHERES.gap) == pytest.approx(2 * R - h, rel=1e-14)
    assert 5 * M == pytest.approx(float(particle_mass(BED, HOLE)), rel=1e-14)
    np.testing.assert_allclose(np.asarray(SPHERES.positions), [0.05, 0.15, 0.25, 0.35, 0.45], rtol=1e-14)
    full = equivalent_spheres(ParticleBed(TUNGSTEN_CARBIDE, 0.5e-3, 1.0), HOLE, STEEL)
    assert abs(float(full.gap)) < 1e-10 * R


@pytest.mark.parametrize("e", [1.5, 0.0])
def test_bad_restitution_raises(e):
    for call in (lambda: damping_coefficient(e), lambda: contact_force(1e-7, 0.0, K, M, e),
                 lambda: equivalent_spheres(BED, HOLE, STEEL, restitution=e)):
        with pytest.raises(PdjaxInputError) as info:
            call()
        msg = str(info.value)
        assert "restitution e" in msg and f"= {e:g} " in msg and ", 1]" in msg


def test_the_shipped_restitution_table_is_the_integration():
    """``pdjax/data/restitution.json`` (read by ``restitution_table``, to spare every process the
    1 s RK4 run) is what ``integrate_restitution`` gives, to the last bit; e falls from 1 at α = 0."""
    from pdjax.bed.impact import integrate_restitution, restitution_table

    alpha, e = restitution_table()
    alpha_i, e_i = integrate_restitution(80)
    assert np.array_equal(alpha, alpha_i) and np.array_equal(e, e_i)
    assert e[0] == 1.0 and np.all(np.diff(e) < 0) and 0.0 < e[-1] < 0.5
