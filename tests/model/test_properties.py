"""Properties over the valid parameter space (hypothesis): finiteness with gradients,
non-negative dissipation, passivity of the free decay, the zero-mass limit, mirror
symmetry, and the half-power fit on analytic FRFs.

Valid space: diameter 0.05–1 mm, Θ in (0, 1], ψ in [0.5236, 0.7406], μ_w, K_a > 0,
restitution 0.3–0.95. Every jitted function is built once per module; simulations are tiny
(2 elastic modes, 1 sphere and 4 shear nodes per hole, 10 ms).
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import pdjax  # noqa: F401  (float64)
from pdjax.bed import impact, packing, pressure, shear
from pdjax.structures.beam import Beam, Section
from pdjax.paper.specimens import paper_beam
from pdjax.model.bands import mode_bands
from pdjax.structures.base import TestSetup
from pdjax.model.excitation import Impulse
from pdjax.model.frf import blended_fit, half_power_fit, modal_frf
from pdjax.bed.material import STEEL, TUNGSTEN_CARBIDE, internal_friction
from pdjax.bed.packing import PSI_MIN, Hole, ParticleBed
from pdjax.model.system import modal_system
from pdjax.model.simulate import simulate

SETTINGS = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])

HOLE = Hole(6e-3, 0.5)
RADIUS = 3e-3

diameters = st.floats(0.05e-3, 1.0e-3)
packings = st.one_of(st.sampled_from([1.0, 1e-6, 1e-9]), st.floats(1e-9, 1.0))
psis = st.floats(PSI_MIN, 0.7406)
wall_frictions = st.floats(0.05, 1.0)
pressure_coefficients = st.floats(0.1, 1.5)
restitutions = st.floats(0.3, 0.95)


# --------------------------------------------------------------------------- static models: finite, gradients


def _outputs(d, theta, psi, mu_w, k_a, e, amp):
    """Every packing / pressure / shear / impact output of one design, as one vector."""
    bed = ParticleBed(TUNGSTEN_CARBIDE, d, theta, psi, wall_friction=mu_w, pressure_coefficient=k_a)
    height = packing.fill_height(theta, RADIUS)
    s = packing.layer_spacing(psi, 0.5 * d)
    y, weight = packing.layer_interfaces(bed, HOLE)
    depths = jnp.array([0.0, 0.3, 1.0, 1.7, 2.0]) * RADIUS
    surface = 2.0 * RADIUS - height
    args = (surface, RADIUS, bed.bulk_density, mu_w, k_a)
    p7 = pressure.vertical_pressure(depths, *args)
    p6 = pressure.vertical_pressure_ode(depths, *args)
    t = shear.shear_force_per_length(bed, HOLE)
    e_shear = shear.shear_energy_per_cycle(bed, HOLE, lambda x: amp * jnp.cos(math.pi * x / 0.5), num=16)
    spheres = impact.equivalent_spheres(bed, HOLE, STEEL, count=2, restitution=e)
    penetration = jnp.array([-1e-9, 0.0, 1e-12, 1e-9])
    force = impact.contact_force(penetration, 1e-3, spheres.stiffness, spheres.mass, e)
    wall = spheres.wall_force(jnp.array([-1e-9, 0.0, 0.5 * spheres.gap, spheres.gap + 1e-9]), -1e-3)
    return jnp.concatenate([
        jnp.stack([height, s, packing.particle_mass(bed, HOLE), internal_friction(TUNGSTEN_CARBIDE, d), t, e_shear,
                   impact.damping_coefficient(e), spheres.mass, spheres.diameter, spheres.gap, spheres.stiffness]),
        y, weight, p7, p6, force, wall,
    ])


@pytest.fixture(scope="module")
def outputs_and_jacobian():
    return jax.jit(lambda *a: (_outputs(*a), jnp.stack(jax.jacfwd(_outputs, argnums=tuple(range(7)))(*a))))


@settings(max_examples=20, **SETTINGS)
@given(d=diameters, theta=packings, psi=psis, mu_w=wall_frictions, k_a=pressure_coefficients, e=restitutions,
       amp=st.one_of(st.just(0.0), st.floats(0.0, 1e-3)))
def test_outputs_and_gradients_are_finite(outputs_and_jacobian, d, theta, psi, mu_w, k_a, e, amp):
    values, jacobian = outputs_and_jacobian(d, theta, psi, mu_w, k_a, e, amp)
    assert np.all(np.isfinite(np.asarray(values))), values
    assert np.all(np.isfinite(np.asarray(jacobian))), jacobian


@pytest.mark.parametrize("theta", [1.0, 1e-9])
@pytest.mark.parametrize("amp", [0.0, 1e-4])
def test_gradients_finite_at_the_edges(outputs_and_jacobian, theta, amp):
    """Θ = 1 (zero chord at the top), tiny Θ and zero slope amplitude (the kink of |slip|)."""
    for d in (0.05e-3, 1e-3):
        values, jacobian = outputs_and_jacobian(d, theta, PSI_MIN, 0.3, 0.7, 0.6, amp)
        assert np.all(np.isfinite(np.asarray(values))) and np.all(np.isfinite(np.asarray(jacobian)))


@pytest.fixture(scope="module")
def shear_energy():
    def energy(d, theta, psi, mu_w, k_a, amp, wavenumber, phase, stick):
        bed = ParticleBed(TUNGSTEN_CARBIDE, d, theta, psi, wall_friction=mu_w, pressure_coefficient=k_a)
        return shear.shear_energy_per_cycle(bed, HOLE, lambda x: amp * jnp.sin(wavenumber * x + phase), num=16,
                                            stick_length=stick)

    return jax.jit(energy)


@settings(max_examples=20, **SETTINGS)
@given(d=diameters, theta=packings, psi=psis, mu_w=wall_frictions, k_a=pressure_coefficients,
       amp=st.floats(-1e-3, 1e-3), wavenumber=st.floats(0.0, 60.0), phase=st.floats(0.0, 2 * math.pi),
       stick=st.one_of(st.just(0.0), st.floats(0.0, 1e-9)))
def test_shear_energy_per_cycle_is_nonnegative(shear_energy, d, theta, psi, mu_w, k_a, amp, wavenumber, phase,
                                               stick):
    energy = float(shear_energy(d, theta, psi, mu_w, k_a, amp, wavenumber, phase, stick))
    assert math.isfinite(energy) and energy >= 0.0, energy


# --------------------------------------------------------------------------- short simulations

FS = 16384.0
DURATION = 0.01
MAX_STEPS = 40_000
PULSE = Impulse(50.0, 2e-4)
SMALL = dict(num_modes=2, spheres_per_hole=1, shear_nodes=4, setup=TestSetup(jnp.asarray(0.01), jnp.asarray([0.49])))


@pytest.fixture(scope="module")
def run():
    """``simulate`` compiled once per system shape; ``rtol`` is traced, not static."""
    jitted = eqx.filter_jit(lambda sys, force, rtol: simulate(sys, force, DURATION, FS, rtol=rtol,
                                                              max_steps=MAX_STEPS))
    return lambda sys, force=PULSE, rtol=1e-6: jitted(sys, force, jnp.asarray(rtol, jnp.float64))


def _filled(beam, d, theta, e=0.6, **kw):
    return modal_system(beam, ParticleBed(TUNGSTEN_CARBIDE, d, theta), restitution=e, **{**SMALL, **kw})


@settings(max_examples=12, **SETTINGS)
@given(d=diameters, theta=st.one_of(st.just(1.0), st.floats(1e-3, 1.0)), e=restitutions,
       amplitude=st.floats(5.0, 200.0))
def test_dissipation_rates_are_nonnegative(beam, run, d, theta, e, amplitude):
    r = run(_filled(beam, d, theta, e), Impulse(amplitude, 2e-4))
    for name in ("structural", "shear", "impact"):
        rate = np.asarray(r.power[name])
        assert np.all(np.isfinite(rate)) and np.all(rate >= 0.0), f"{name}: min rate {rate.min()}"


@settings(max_examples=10, **SETTINGS)
@given(d=diameters, theta=st.one_of(st.just(1.0), st.floats(1e-3, 1.0)))
def test_free_decay_never_gains_energy(beam, run, d, theta):
    r = run(_filled(beam, d, theta))
    ts, stored = np.asarray(r.ts), np.asarray(r.stored)
    assert np.all(np.isfinite(stored)) and stored.max() > 0.0
    free = ts >= float(PULSE.width)  # the pulse is over: no further force
    assert np.all(np.asarray(r.force)[free] == 0.0)
    gain = np.diff(stored[free])
    assert gain.max() <= 1e-6 * stored.max(), f"stored energy rose by {gain.max() / stored.max():.3g} of its max"


@pytest.mark.parametrize("d", [0.05e-3, 1e-3])
def test_vanishing_particle_mass_dissipates_nothing(beam, run, d):
    r = run(_filled(beam, d, 1e-6))
    structural = float(r.ledger["structural"][-1])
    particles = float(r.ledger["shear"][-1]) + float(r.ledger["impact"][-1])
    assert structural > 0.0
    assert 0.0 <= particles < 1e-6 * structural, particles / structural


def test_empty_beam_has_exactly_zero_particle_dissipation(beam, run):
    r = run(modal_system(beam, None, num_modes=2, setup=SMALL["setup"]))
    assert float(r.ledger["structural"][-1]) > 0.0
    for name in ("shear", "impact"):
        assert np.all(np.asarray(r.ledger[name]) == 0.0) and np.all(np.asarray(r.power[name]) == 0.0), name


# --------------------------------------------------------------------------- mirror symmetry

LENGTH = 0.5
LATERAL = (-15e-3, 0.0, 10e-3)
OFFSET = (1e-3, -2e-3, 0.0)


def _partly_filled_beam(fill_start, fill_end, lateral_sign=1.0):
    holes = tuple(Hole(6e-3, LENGTH, fill_start, fill_end, o, lateral_sign * lat) for o, lat in zip(OFFSET, LATERAL))
    return Beam(LENGTH, Section(0.05, 0.015, holes), STEEL, paper_beam().modulus_scale)


@settings(max_examples=10, **SETTINGS)
@given(d=diameters, x_e=st.floats(0.0, LENGTH), x_m=st.floats(0.0, LENGTH))
def test_mirrored_fill_gives_mirrored_response(run, d, x_e, x_m):
    """Fill over [0, 0.2] m driven at x_e, seen at x_m, versus fill over [0.3, 0.5] m driven
    at L − x_e, seen at L − x_m: the same physical system, so the same accelerations
    (Θ = 1: the spheres cannot rattle, the response is not chaotic). Mirroring the holes'
    lateral positions changes nothing either."""
    bed = ParticleBed(TUNGSTEN_CARBIDE, d, 1.0)
    kw = dict(num_modes=2, spheres_per_hole=2, shear_nodes=4)
    left = modal_system(_partly_filled_beam(0.0, 0.2), bed, setup=TestSetup(jnp.asarray(x_e), jnp.atleast_1d(jnp.asarray(x_m))), **kw)
    right = modal_system(_partly_filled_beam(0.3, 0.5), bed, setup=TestSetup(jnp.asarray(LENGTH - x_e), jnp.atleast_1d(jnp.asarray(LENGTH - x_m))),
                         **kw)
    flipped = modal_system(_partly_filled_beam(0.0, 0.2, -1.0), bed, setup=TestSetup(jnp.asarray(x_e), jnp.atleast_1d(jnp.asarray(x_m))), **kw)
    # A light tap and a tight tolerance: the spheres' contacts switch identically in both runs,
    # so the difference is round-off and integration error: the mirrored run takes its own
    # adaptive steps at rtol 1e-9, which differ by up to ~2e-6 of the peak (a 50 N hammer gives
    # ~1e-6); a mirroring error is of order 1.
    tap = Impulse(5.0, 2e-4)
    a_left = np.asarray(run(left, tap, rtol=1e-9).acceleration)
    a_right = np.asarray(run(right, tap, rtol=1e-9).acceleration)
    a_flipped = np.asarray(run(flipped, tap, rtol=1e-9).acceleration)
    scale = np.max(np.abs(a_left))
    assert np.all(np.isfinite(a_left)) and scale > 0.0
    assert np.max(np.abs(a_right - a_left)) <= 5e-6 * scale, np.max(np.abs(a_right - a_left)) / scale
    assert np.max(np.abs(a_flipped - a_left)) <= 1e-12 * scale, np.max(np.abs(a_flipped - a_left)) / scale


# --------------------------------------------------------------------------- half-power fit on analytic FRFs

NUM_MODES = 3
LINES = 1 << 16


@pytest.fixture(scope="module")
def fit_modes():
    """ζ of every mode of an analytic ``modal_frf`` by ``half_power_fit`` in ``mode_bands``."""

    def fit(freqs, omega, zeta, modal_constant, lo, hi, kind):
        h = modal_frf(freqs, omega, zeta, modal_constant, jnp.ones_like(omega), kind=kind)
        return jax.vmap(lambda a, b: half_power_fit(freqs, h, a, b, kind=kind))(lo, hi)

    return jax.jit(fit, static_argnames="kind")


def _contamination(omega, zeta, modal_constant):
    """Size of the other modes' receptance at each resonance relative to that mode's peak."""
    eps = np.zeros(len(omega))
    for k in range(len(omega)):
        peak = abs(modal_constant[k]) / (2.0 * zeta[k] * omega[k] ** 2)
        eps[k] = sum(abs(modal_constant[j] / (omega[j] ** 2 - omega[k] ** 2 + 2j * zeta[j] * omega[j] * omega[k]))
                     for j in range(len(omega)) if j != k) / peak
    return eps


@settings(max_examples=25, **SETTINGS)
@given(f1=st.floats(50.0, 500.0), ratios=st.lists(st.floats(3.0, 6.0), min_size=NUM_MODES - 1,
                                                  max_size=NUM_MODES - 1),
       log_zeta=st.lists(st.floats(math.log(2e-3), math.log(0.2)), min_size=NUM_MODES, max_size=NUM_MODES),
       constants=st.lists(st.floats(0.5, 2.0) | st.floats(-2.0, -0.5), min_size=NUM_MODES, max_size=NUM_MODES),
       kind=st.sampled_from(["displacement", "velocity", "acceleration"]))
def test_half_power_fit_recovers_well_separated_modes(fit_modes, f1, ratios, log_zeta, constants, kind):
    """Modes 3–6× apart in frequency with 0 < ζ < 0.2: every ζ returned is in [0, 1), and
    it is the input ζ within 2 % for each mode that is well separated, i.e. whose
    neighbours' receptance at its resonance is within 1 % of its peak."""
    f = f1 * np.concatenate([[1.0], np.cumprod(ratios)])
    zeta = np.exp(log_zeta)
    omega = 2.0 * math.pi * f
    constants = np.asarray(constants)
    eps = _contamination(omega, zeta, constants)
    assume(np.any(eps <= 0.01))
    lo, hi = mode_bands(f)
    freqs = np.geomspace(0.25 * f[0], 2.0 * f[-1], LINES)  # constant relative resolution, ≥ 15 lines per peak
    _, estimate = fit_modes(jnp.asarray(freqs), jnp.asarray(omega), jnp.asarray(zeta), jnp.asarray(constants),
                            jnp.asarray(lo), jnp.asarray(hi), kind)
    estimate = np.asarray(estimate)
    for k in range(NUM_MODES):
        if eps[k] <= 0.1:
            assert 0.0 <= estimate[k] < 1.0, (k, estimate[k], zeta[k], eps[k])
        if eps[k] <= 0.01:
            assert abs(estimate[k] / zeta[k] - 1.0) < 0.02, (k, estimate[k], zeta[k], eps[k])


@pytest.fixture(scope="module")
def peak_zeta():
    """ln ζ of the mode at ``f_n`` read on fixed 1 Hz lines beside a neighbour at 1150 Hz (whose
    flank makes the single-mode fit inexact, so the lines used matter), and its f_n-derivative."""
    freqs = jnp.arange(900.0, 1101.0, 1.0)

    def zeta(f_n, z):
        omega = 2 * math.pi * jnp.stack([f_n, jnp.asarray(1150.0)])
        h = modal_frf(freqs, omega, jnp.stack([z, jnp.asarray(0.02)]), jnp.ones(2), jnp.ones(2))
        return jnp.log(half_power_fit(freqs, h, 950.0, 1050.0)[1])

    return jax.jit(zeta), jax.jit(jax.grad(zeta))


@pytest.mark.parametrize("z", [2e-3, 1e-2])
def test_half_power_fit_is_smooth_as_the_peak_crosses_the_lines(peak_zeta, z):
    """A resonance moving across fixed lines: central differences of its fitted ln ζ converge to
    the autodiff derivative as the step shrinks (0.03 and 0.003 line), as a smooth function's do.
    A jump where a line enters or leaves the fit makes them diverge instead, as 1/step (the hard
    line selection: errors 0.13 and 1.2 per Hz here, against slopes of ~0.015 per Hz)."""
    value, slope = peak_zeta
    for f_n in np.linspace(1000.0, 1002.0, 41):
        g = float(slope(f_n, z))
        for h, tol in ((0.03, 1e-3), (0.003, 1e-4)):
            fd = (float(value(f_n + h, z)) - float(value(f_n - h, z))) / (2 * h)
            assert abs(fd - g) <= tol, (f_n, h, fd, g)


def test_an_unresolved_mode_passes_on_no_finite_gradient():
    """A band holding only a neighbour's flank: ζ is NaN and so is the gradient of anything that
    uses it (log ζ), while a function of the resolved mode alone keeps a finite gradient."""
    freqs = jnp.arange(100.0, 3000.0, 1.0)

    def zetas(z):
        h = modal_frf(freqs, 2 * math.pi * jnp.array([500.0, 2000.0]), z, jnp.ones(2), jnp.ones(2))
        return jnp.stack([half_power_fit(freqs, h, 400.0, 600.0)[1], half_power_fit(freqs, h, 1000.0, 1400.0)[1]])

    z = jnp.array([0.01, 0.01])
    assert np.isfinite(float(zetas(z)[0])) and np.isnan(float(zetas(z)[1]))
    assert np.all(np.isnan(np.asarray(jax.grad(lambda z: jnp.sum(jnp.log(zetas(z))))(z))))
    g = np.asarray(jax.grad(lambda z: jnp.log(zetas(z)[0]))(z))
    assert np.all(np.isfinite(g)) and abs(g[0] * 0.01 - 1.0) < 0.05  # d ln ζ̂ / d ln ζ ≈ 1


@pytest.fixture(scope="module")
def blended():
    """``blended_fit`` of a mode at 1000 Hz of damping z beside a neighbour at 1400 Hz, read at a
    point where it is weak (φ 0.3), with the fallback (1000 Hz, 1.2 z): (ζ, w) and dζ/dz."""
    freqs = jnp.arange(500.0, 2000.0, 1.0)

    def fit(z):
        omega = 2 * math.pi * jnp.array([1000.0, 1400.0])
        h = modal_frf(freqs, omega, jnp.stack([z, jnp.asarray(0.01)]), jnp.array([0.3, 1.0]), jnp.ones(2))
        _, zeta, weight = blended_fit(freqs, h, 800.0, 1200.0, (jnp.asarray(1000.0), 1.2 * z))
        return zeta, weight, half_power_fit(freqs, h, 800.0, 1200.0)[1]

    return jax.jit(fit), jax.jit(jax.grad(lambda z: fit(z)[0]))


def test_blended_fit_hands_over_smoothly_from_the_point_to_the_fallback(blended):
    """As the mode widens past having a peak at the point, ``blended_fit`` goes from the point's
    half-power fit (weight 1: the true ζ at small z, the same as ``half_power_fit``) to the
    fallback (weight 0: 1.2 z), monotonically in the weight and smoothly: autodiff equals central
    differences at two steps all the way through, where ``half_power_fit`` itself turns NaN."""
    fit, slope = blended
    zs = np.geomspace(0.01, 0.9, 60)
    zeta, weight, point = (np.asarray(a) for a in jax.vmap(fit)(jnp.asarray(zs)))
    assert weight[0] == 1.0 and weight[-1] == 0.0 and np.isnan(point[-1])
    np.testing.assert_array_equal(zeta[weight == 1.0], point[weight == 1.0])
    assert np.all(np.diff(weight) <= 1e-12)
    assert abs(zeta[0] / zs[0] - 1) < 0.05  # (the neighbour's flank)
    np.testing.assert_allclose(zeta[weight == 0.0], 1.2 * zs[weight == 0.0], rtol=1e-12)
    handing = (weight > 0.0) & (weight < 1.0)
    assert handing.sum() >= 5  # the sweep crosses the hand-over, not just its two ends
    for z in zs:
        g = float(slope(z))
        assert np.isfinite(g)
        for h in (1e-5 * z, 1e-4 * z):
            fd = (float(fit(z + h)[0]) - float(fit(z - h)[0])) / (2 * h)
            assert abs(fd - g) <= 2e-3 * abs(g) + 1e-6, (z, h, fd, g)
