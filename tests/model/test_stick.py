"""Stick–slip shear between particle layers (``modal_system(..., stick_ratio=λ)``): the
element against Jenkins's hysteresis, the linearised route in its two limits and against
finite differences, and the time-domain ledger."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import central_difference

import pdjax  # noqa: F401  (float64)
from pdjax._validate import PdjaxInputError
from pdjax.paper.specimens import paper_beam
from pdjax.model.excitation import BandLimitedRandom
from pdjax.model.linear import linear_frf, linear_response, modal_response
from pdjax.bed.material import TUNGSTEN_CARBIDE
from pdjax.bed.packing import ParticleBed
from pdjax.bed.shear import stick_dissipation, stick_rate
from pdjax.model.system import modal_system
from pdjax.model.simulate import simulate

FREQS = jnp.arange(150.0, 2200.0, 1.0)  # modes 1-3 of the beam
BED = ParticleBed(TUNGSTEN_CARBIDE, 0.5e-3, 0.9)


def _system(stick_ratio, pressure_scale=10.0):
    return modal_system(paper_beam(), BED, num_modes=3, spheres_per_hole=3, contact_modulus=1.3e8,
                        pressure_scale=pressure_scale, stick_ratio=stick_ratio)


@pytest.fixture(scope="module")
def frf():
    return jax.jit(lambda sys: linear_frf(sys, FREQS, iterations=4))


@pytest.mark.parametrize("amplitude", [0.5, 3.0, 10.0])
def test_element_loop_is_jenkins_hysteresis(amplitude):
    """Harmonic slip δ_a sin t (δ_y = 1): the loop's area against the elastic–perfectly-plastic
    element's 4T(δ_a − δ_y) (0 below δ_y), and the dissipation law against f δ̇ − d(Tδ_y z²/2)/dt."""
    steps = 20000
    t = jnp.linspace(0.0, 4.0 * math.pi, steps + 1)
    dt = t[1] - t[0]

    def rk4(z, tk):
        def f(z, tau):
            return stick_rate(z, amplitude * jnp.cos(tau), 1.0, 1e-9)

        k1 = f(z, tk)
        k2 = f(z + 0.5 * dt * k1, tk + 0.5 * dt)
        k3 = f(z + 0.5 * dt * k2, tk + 0.5 * dt)
        k4 = f(z + dt * k3, tk + dt)
        z = z + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        return z, z

    _, z = jax.lax.scan(rk4, jnp.asarray(0.0), t[:-1])
    z = np.concatenate([[0.0], np.asarray(z)])
    rate = amplitude * np.cos(np.asarray(t))
    second = slice(steps // 2, None)  # the second cycle: the virgin loading is over
    area = np.trapezoid(z[second] * rate[second], np.asarray(t)[second])
    expected = 4.0 * max(amplitude - 1.0, 0.0)
    assert abs(area - expected) < 0.06 * max(expected, 1.0), (area, expected)
    dissipated = np.trapezoid(np.asarray(stick_dissipation(jnp.asarray(z), jnp.asarray(rate), 1.0, 1e-9))[second],
                              np.asarray(t)[second])
    assert dissipated == pytest.approx(area, rel=1e-3, abs=1e-4)  # z returns to its start: no net storage
    assert np.max(np.abs(z)) < 1.0 + 1e-6


def test_short_stick_length_is_coulomb_shear(frf):
    coulomb = np.asarray(frf(_system(None)))
    stick = np.asarray(frf(_system(1e-12)))
    assert np.max(np.abs(stick - coulomb) / np.abs(coulomb)) < 1e-4


def test_long_stick_length_removes_the_shear(frf):
    sys = _system(None)
    free = np.asarray(frf(eqx.tree_at(lambda s: s.shear_weight, sys, 0.0 * sys.shear_weight)))
    stick = np.asarray(frf(_system(10.0)))
    coulomb = np.asarray(frf(sys))
    assert np.max(np.abs(stick - free) / np.abs(free)) < 1e-3
    assert np.max(np.abs(coulomb - free) / np.abs(free)) > 0.1  # the shear matters at all


def test_stick_ratio_gradient_matches_finite_differences():
    @jax.jit
    def peak(log_ratio):
        return jnp.log(jnp.max(jnp.abs(linear_frf(_system(jnp.exp(log_ratio)), FREQS, iterations=4)[0])))

    x = math.log(4.5e-6)
    g = float(jax.jit(jax.grad(peak))(x))
    fd = central_difference(peak, x, 1e-4)
    assert abs(g) > 1e-3  # the fitted λ sits where the response depends on it
    assert g == pytest.approx(fd, rel=2e-3)


def test_linearised_shear_power_balances_the_input():
    """Mean input power of the random force equals the three mechanisms' dissipation."""
    sys = _system(4.5e-6)
    freqs = jnp.arange(5.0, 2600.0, 1.0)
    response = jax.jit(lambda s: linear_response(s, freqs, iterations=4))
    _, power = response(sys)
    assert float(power["shear"]) > 0.0
    coulomb = response(_system(None))[1]
    assert float(power["shear"]) < float(coulomb["shear"])  # sticking layers dissipate less
    # input: S_F Δf Σ Re(F̄ v) with v the excitation point's velocity per unit force
    w, xq, _, psd = modal_response(sys, freqs, 0.5, 6400.0, 4)
    drive = jnp.real(1j * w * (xq @ sys.phi_force))
    total = psd * 1.0 * float(jnp.sum(drive))
    assert sum(float(v) for v in power.values()) == pytest.approx(total, rel=1e-6)


def test_time_domain_ledger_closes_with_sticking_layers():
    sys = _system(4.5e-6)
    r = simulate(sys, BandLimitedRandom(0.5, 6400.0, duration=0.05), 0.03, 16384.0)
    residual = np.asarray(r.ledger_residual())
    assert np.all(np.isfinite(residual)) and np.max(np.abs(residual)) < 5e-3
    assert np.all(np.asarray(r.power["shear"]) >= -1e-12 * float(jnp.max(jnp.abs(r.power["work"]))))
    assert float(r.ledger["shear"][-1]) > 0.0


def test_bad_stick_ratio_is_a_clear_error():
    with pytest.raises(PdjaxInputError, match=r"stick_ratio = -1 is outside the allowed range \(0, inf\)"):
        _system(-1.0)
