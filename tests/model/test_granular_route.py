"""The linearised route under the granular closure (``pdjax.model.linear``, docs/MODEL.md §18):
limits, convergence of the fixed point, gradients against finite differences."""

import math

import jax
import jax.numpy as jnp
import pytest

from pdjax.bed.closure import GranularClosure
from pdjax.bed.material import TUNGSTEN_CARBIDE, Material
from pdjax.bed.packing import ParticleBed
from pdjax.model.bands import mode_bands
from pdjax.model.linear import bed_statistics, linear_frf, linear_response, modal_response
from pdjax.model.response import linear_damping
from pdjax.model.system import modal_system

MODES = 3
CLOSURE = GranularClosure(0.3, 5.0, 30.0, 0.01)


@pytest.fixture(scope="module")
def bands(beam):
    return mode_bands(modal_system(beam, None, num_modes=MODES).elastic_frequencies_hz(MODES))


def _zeta(beam, bands, bed, closure=CLOSURE, force=10.0, iterations=256):
    sys = modal_system(beam, bed, num_modes=MODES, spheres_per_hole=2, granular=closure)
    return linear_damping(sys, modes=MODES, bands=bands, resolution_hz=1.0, force_rms=force,
                          iterations=iterations).zeta


def test_massless_bed_gives_the_host_damping(beam, bands):
    """A bed of (nearly) no mass — no seated mass, no lifted sink, no shear — leaves each mode
    at the structure's own damping ratio."""
    feather = Material(1e-6, 600e9, 0.22, name="feather")
    zeta = _zeta(beam, bands, ParticleBed(feather, 0.5e-3, 1.0))
    host = beam.structural_damping(MODES)
    assert jnp.allclose(zeta, host, rtol=0.03)


def test_fixed_point_converged_and_bed_lifts_at_the_paper_level(beam, bands):
    """The fixed point converges within 256 passes (a solve that does not raises) to the same ζ as
    with 512 allowed; at 10 N the walls pass g (Γ_rms > 1) and the bed lifts a finite fraction of
    the time, at 0.1 N it stays seated (χ < 1e-3)."""
    bed = ParticleBed(TUNGSTEN_CARBIDE, 0.5e-3, 1.0)
    assert jnp.allclose(_zeta(beam, bands, bed), _zeta(beam, bands, bed, iterations=512), rtol=1e-6)
    sys = modal_system(beam, bed, num_modes=MODES, spheres_per_hole=2, granular=CLOSURE)
    freqs = jnp.arange(0.5 * bands[0][0], bands[1][-1], 1.0)
    loud = bed_statistics(sys, freqs, 10.0)
    quiet = bed_statistics(sys, freqs, 0.1)
    assert float(jnp.min(loud["wall_acceleration"])) > 9.80665
    assert 0.05 < float(jnp.mean(loud["lifted"])) < 0.5
    assert float(jnp.max(quiet["lifted"])) < 1e-3


def test_a_fixed_point_that_does_not_converge_fails_clearly(beam, bands):
    """Two passes are not enough at 10 N: the solve raises naming ``iterations``, or, under
    ``traced_checks_as("nan")`` (the CLI with its cache on: no host callback), gives NaN."""
    from pdjax._validate import traced_checks_as

    bed = ParticleBed(TUNGSTEN_CARBIDE, 0.5e-3, 1.0)
    with pytest.raises(Exception, match="did not converge in iterations = 2"):
        jax.block_until_ready(_zeta(beam, bands, bed, iterations=2))
    with traced_checks_as("nan"):
        assert bool(jnp.all(jnp.isnan(_zeta(beam, bands, bed, iterations=2))))


def test_dissipation_balances_input_power(beam, bands):
    """Power in = power out: the random force's mean input power Re Σ S_F v̄_q·φ_F equals the sum of
    the structural, shear and bed dissipation of ``linear_response`` (lines over the whole band)."""
    bed = ParticleBed(TUNGSTEN_CARBIDE, 0.5e-3, 0.5)
    sys = modal_system(beam, bed, num_modes=MODES, spheres_per_hole=2, granular=CLOSURE)
    freqs = jnp.arange(1.0, 6400.0, 1.0)
    _, power = linear_response(sys, freqs, force_rms=10.0, band_hz=6400.0, iterations=256)
    w, xq, _, psd = modal_response(sys, freqs, 10.0, 6400.0, 256)
    injected = psd * 1.0 * jnp.sum(jnp.real((1j * w[:, None] * xq) @ sys.phi_force))
    assert sum(float(v) for v in power.values()) == pytest.approx(float(injected), rel=1e-6)
    assert float(power["impact"]) > float(power["shear"]) > 0.0


def test_gradient_matches_finite_differences(beam, bands):
    """d/d parameter of the band-integrated |accelerance|² around mode 3, through the fixed point
    (implicit function theorem), for every closure parameter: finite, nonzero and equal to
    central differences at two steps. (A half-power ζ reads the FRF on discrete lines and can
    step by ~1e-3 of itself where a line enters its fit; the FRF itself is smooth.)"""
    bed = ParticleBed(TUNGSTEN_CARBIDE, 0.1e-3, 0.9)
    names = ("softness", "micro_slip", "cohesion", "wall_softness")
    x0 = jnp.array([0.3, 5.0, 30.0, 0.01])
    lo, hi = bands[0][2], bands[1][2]
    freqs = jnp.arange(lo, hi, 4.0)  # 4 Hz lines: the statistics' quadrature too (1600 lines to 6.4 kHz)

    def energy(x):
        sys = modal_system(beam, bed, num_modes=MODES, spheres_per_hole=2, granular=GranularClosure(*x))
        return jnp.sum(jnp.abs(linear_frf(sys, freqs, 10.0, 6400.0, 1024)[0]) ** 2)

    f = jax.jit(energy)
    grad = jax.jit(jax.grad(energy))(x0)
    for i, name in enumerate(names):
        assert math.isfinite(float(grad[i])) and float(grad[i]) != 0.0, name
        for rel in (1e-4, 1e-5):
            step = rel * float(x0[i])
            e = jnp.zeros(4).at[i].set(step)
            fd = (float(f(x0 + e)) - float(f(x0 - e))) / (2 * step)
            assert float(grad[i]) == pytest.approx(fd, rel=1e-3), (name, rel)
