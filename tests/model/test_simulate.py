"""Coupled beam simulation: FRF against the analytic modal FRF, damping extraction, energy
ledger, convergence and gradients (issue: beam modal model and coupled simulation)."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pdjax  # noqa: F401  (float64)
from pdjax.model.results import RESULTS
from pdjax.model.excitation import BandLimitedRandom, Harmonic, Impulse
from pdjax.model.frf import half_power, modal_frf, ring_down, welch_h1
from pdjax.bed.material import TUNGSTEN_CARBIDE
from pdjax.bed.packing import ParticleBed
from pdjax.model.simulate import default_max_steps, simulate
from pdjax.model.system import modal_system

FS = 16384.0
ZETA = np.array([0.02, 0.015, 0.01, 0.01, 0.01])


@pytest.fixture(scope="module")
def empty(beam):
    return modal_system(beam, None, num_modes=5, zeta=ZETA)


def _bands(sys):
    fn = np.asarray(sys.omega)[2:] / (2 * math.pi)
    edges = np.concatenate([[0.5 * fn[0]], 0.5 * (fn[1:] + fn[:-1]), [1.3 * fn[-1]]])
    return fn, edges


def test_empty_beam_frf_and_half_power(empty):
    """Periodic random excitation, leakage-free H1 over whole periods: the simulated FRF is
    the analytic modal FRF, and half-power recovers the input ζ and ω_n."""
    period, transient = 0.5, 0.25
    force = BandLimitedRandom(10.0, 6400.0, duration=period)
    r = simulate(empty, force, transient + 2 * period, FS)
    n0, seg = int(transient * FS), int(period * FS)
    freqs, h, coh = welch_h1(r.acceleration[0, n0:n0 + 2 * seg], r.force[n0:n0 + 2 * seg], FS, seg, overlap=0.0,
                             window="boxcar")
    ha = modal_frf(freqs, empty.omega, empty.zeta, empty.phi_measure[:, 0], empty.phi_force)
    fn, edges = _bands(empty)
    for k in range(5):
        near = (freqs > edges[k]) & (freqs < edges[k + 1])
        peak = np.abs(ha) >= np.max(np.where(near, np.abs(ha), 0)) / 10.0
        err = np.abs(h - ha) / np.abs(ha)
        assert np.max(np.where(near & peak, err, 0)) < 0.01, f"mode {k + 1}: FRF off the analytic one"
        f_n, zeta = half_power(freqs, h, edges[k], edges[k + 1])
        assert abs(zeta / ZETA[k] - 1) < 0.05, f"mode {k + 1}: zeta {zeta} vs {ZETA[k]}"
        assert abs(f_n / fn[k] - 1) < 0.002, f"mode {k + 1}: f_n {f_n} vs {fn[k]}"


def test_ring_down_cross_check(empty):
    r = simulate(empty, Impulse(100.0, 2e-5), 0.4, FS)
    fn, edges = _bands(empty)
    for k in range(5):
        f_n, zeta = ring_down(r.acceleration[0], FS, edges[k], edges[k + 1])
        assert abs(zeta / ZETA[k] - 1) < 0.05, f"mode {k + 1}: ring-down zeta {zeta} vs {ZETA[k]}"
        assert abs(f_n / fn[k] - 1) < 0.002


@pytest.fixture(scope="module")
def filled(beam):
    return {th: modal_system(beam, ParticleBed(TUNGSTEN_CARBIDE, 0.5e-3, th), num_modes=4) for th in (0.5, 1.0)}


@pytest.mark.parametrize("packing", [0.5, 1.0])
def test_energy_ledger_closes_and_dissipation_is_nonnegative(filled, packing):
    sys = filled[packing]
    r = simulate(sys, BandLimitedRandom(10.0, 6400.0, duration=0.05), 0.03, FS)
    residual = np.asarray(r.ledger_residual())
    assert np.all(np.isfinite(residual))
    assert np.max(np.abs(residual)) < 5e-3
    work = float(r.ledger["work"][-1])
    for name in ("structural", "shear", "impact"):
        assert np.all(np.asarray(r.power[name]) >= 0.0), f"{name} dissipation rate negative"
        steps = np.diff(np.asarray(r.ledger[name]))  # cumulative: monotone up to integration error
        assert np.all(steps >= -1e-6 * work), f"{name} dissipation decreased"
        assert float(r.ledger[name][-1]) > 0.0, f"{name} dissipated nothing"


def test_results_converge_as_tolerance_tightens(filled):
    sys = filled[1.0]
    force = BandLimitedRandom(10.0, 6400.0, duration=0.05)
    totals = {}
    for rtol in (1e-4, 1e-6, 1e-8):
        r = simulate(sys, force, 0.02, FS, rtol=rtol, max_steps=200_000)
        totals[rtol] = np.array([float(r.ledger[k][-1]) for k in ("work", "structural", "shear", "impact")])
    coarse = np.max(np.abs(totals[1e-4] / totals[1e-8] - 1))
    fine = np.max(np.abs(totals[1e-6] / totals[1e-8] - 1))
    assert fine < coarse and fine < 1e-3, (coarse, fine)


def test_max_steps_exhausted_raises_with_advice(empty):
    with pytest.raises(Exception, match="max_steps"):
        simulate(empty, Harmonic(10.0, 500.0), 0.01, FS, max_steps=50)


def test_default_max_steps_needs_concrete_inputs(empty):
    with pytest.raises(ValueError, match="pass max_steps explicitly"):
        jax.jit(lambda s: default_max_steps(s, 0.1))(empty)


def test_grad_of_damping_ratio_through_simulation(beam):
    """d ζ/d(diameter) and d ζ/dΘ of mode 1's ring-down damping, through the full
    simulation, against central finite differences (low level: no lift-off, smooth)."""
    duration, max_steps = 0.2, 60_000
    _, edges = _bands(modal_system(beam, None, num_modes=3))

    @eqx.filter_jit
    def zeta(diameter, packing):
        sys = modal_system(beam, ParticleBed(TUNGSTEN_CARBIDE, diameter, packing), num_modes=3,
                           spheres_per_hole=2, shear_nodes=8)
        r = simulate(sys, Impulse(0.2, 2e-4), duration, 8192.0, rtol=1e-8, max_steps=max_steps)
        return ring_down(r.acceleration[0], 8192.0, edges[0], edges[1], window=(0.02, 0.15))[1]

    d0, t0 = 0.3e-3, 0.7
    g = jax.grad(zeta, argnums=(0, 1))(d0, t0)
    for i, h in enumerate((1e-4 * d0, 1e-4)):
        args_p = [d0, t0]
        args_m = [d0, t0]
        args_p[i] += h
        args_m[i] -= h
        fd = (zeta(*args_p) - zeta(*args_m)) / (2 * h)
        assert np.isfinite(g[i])
        assert abs(g[i] - fd) <= 1e-3 * abs(fd), (i, g[i], fd)


def test_step_collapse_raises_with_advice(empty):
    with pytest.raises(Exception, match="step size collapsed"):
        simulate(empty, Harmonic(10.0, 500.0), 0.01, FS, rtol=1e-30, atol=1e-40, max_steps=100_000)


def test_stiff_solver_agrees_with_explicit(beam):
    """The implicit Kvaerno5 (for stiffer contacts) gives the same ledger as Tsit5."""
    import diffrax

    sys = modal_system(beam, ParticleBed(TUNGSTEN_CARBIDE, 0.5e-3, 1.0), num_modes=3, spheres_per_hole=2,
                       shear_nodes=8)
    force = BandLimitedRandom(10.0, 6400.0, duration=0.01)
    runs = [simulate(sys, force, 0.004, FS, rtol=1e-7, max_steps=100_000, solver=s)
            for s in (None, diffrax.Kvaerno5())]
    for name in ("work", "structural", "shear", "impact"):
        a, b = (float(r.ledger[name][-1]) for r in runs)
        assert abs(a / b - 1) < 1e-4, (name, a, b)


def test_half_power_fit_is_robust_to_line_scatter():
    """Analytic three-mode FRF: both extractions recover ζ; with 20 % multiplicative line
    scatter (as impacts put into H1) the least-squares fit stays within 30 %, while raw
    line crossings do not (which is why frf_damping fits)."""
    from pdjax.model.frf import half_power_fit

    f = jnp.arange(0.0, 3000.0, 1.0)
    omega = 2 * math.pi * jnp.array([0.0, 350.0, 964.0, 1890.0])
    zeta = jnp.array([0.0, 0.01, 0.003, 0.02])
    h = modal_frf(f, omega, zeta, jnp.array([1.0, 1.5, -1.2, 0.8]), jnp.array([1.0, 2.0, 1.9, 2.1]))
    noisy = h * (1 + 0.2 * np.random.default_rng(0).standard_normal(f.shape))
    bands = ((200, 650), (650, 1400), (1400, 2800))
    crossing_errors = []
    for k, (lo, hi) in enumerate(bands):
        assert abs(half_power(f, h, lo, hi)[1] / zeta[k + 1] - 1) < 0.01
        assert abs(half_power_fit(f, h, lo, hi)[1] / zeta[k + 1] - 1) < 0.01
        assert abs(half_power_fit(f, noisy, lo, hi)[1] / zeta[k + 1] - 1) < 0.3
        crossing_errors.append(abs(half_power(f, noisy, lo, hi)[1] / zeta[k + 1] - 1))
    assert max(crossing_errors) > 0.3


def test_outputs_are_consistent_derivatives(empty):
    """Velocity is the time derivative of displacement and acceleration of velocity."""
    r = simulate(empty, Harmonic(10.0, 500.0), 0.02, FS)
    dt = 1.0 / FS
    for lower, higher in ((r.displacement, r.velocity), (r.velocity, r.acceleration)):
        numeric = (lower[:, 2:] - lower[:, :-2]) / (2 * dt)
        ref = np.max(np.abs(higher))
        assert np.max(np.abs(numeric - higher[:, 1:-1])) < 0.05 * ref


def test_batch_flags_a_failing_member_and_keeps_the_others(beam):
    """Under vmap one member exhausting max_steps is flagged (status 1); the other keeps
    the values of its own single run; nothing is silently NaN."""
    from pdjax.model.simulate import simulate_batch
    from pdjax.model.system import stack_systems

    bed = ParticleBed(TUNGSTEN_CARBIDE, 0.5e-3, 1.0)  # full packing at the test level: seated, not chaotic
    systems = [modal_system(beam, bed, num_modes=3, spheres_per_hole=2, shear_nodes=8, contact_modulus=e)
               for e in (1e8, 1e11)]
    force = BandLimitedRandom(0.5, 6400.0, duration=0.01)
    single = [simulate(s, force, 0.005, FS, max_steps=20_000, throw=False) for s in systems]
    steps = [int(r.num_steps) for r in single]
    assert steps[0] < steps[1], steps  # the stiffer contact needs more steps: give it too few
    budget = (steps[0] + steps[1]) // 2
    batch = simulate_batch(stack_systems(systems), force, 0.005, FS, max_steps=budget)
    assert np.asarray(batch.status == RESULTS.successful).tolist() == [True, False]
    assert np.asarray(batch.status == RESULTS.max_steps_reached).tolist() == [False, True]
    # Same values up to the solve's tolerance (vmapped steps are not bit-identical).
    scale = float(np.max(np.abs(single[0].acceleration)))
    np.testing.assert_allclose(np.asarray(batch.acceleration[0]), np.asarray(single[0].acceleration), rtol=0,
                               atol=1e-4 * scale)
    assert np.all(np.isfinite(np.asarray(batch.acceleration[0])))


def test_same_inputs_and_seed_are_bit_identical(filled):
    runs = [simulate(filled[0.5], BandLimitedRandom(10.0, 6400.0, duration=0.01, seed=7), 0.005, FS)
            for _ in range(2)]
    assert np.array_equal(np.asarray(runs[0].acceleration), np.asarray(runs[1].acceleration))
    assert np.array_equal(np.asarray(runs[0].ledger["impact"]), np.asarray(runs[1].ledger["impact"]))
