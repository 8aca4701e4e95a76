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
from pdjax.model.linear import bed_statistics, linear_frf, linear_response, modal_response, statistics_lines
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


def test_statistics_lines_cover_the_band_and_integrate_a_light_resonance():
    """The statistics' quadrature covers 0–6.4 kHz exactly and integrates a single resonance
    of ζ = 0.004 (lighter than any Table-4 mode) at 40 Hz, 150 Hz and 2.5 kHz to 1e-3 of the
    analytic ∫₀^∞ |1/(ω₀² − ω² + 2iζω₀ω)|² dω = π/(4ζω₀³) (the tail above the band is
    < 1e-4 of it); an even 1 Hz grid and a four times coarser relative spacing do not."""
    lines, weights = statistics_lines(6400.0)
    top = 2.0 * math.pi * 6400.0
    assert float(jnp.sum(weights)) == pytest.approx(top, rel=1e-12)
    assert 0.0 < float(lines[0]) and float(lines[-1]) < top and bool(jnp.all(jnp.diff(lines) > 0))

    def error(f0, lines, weights, zeta=0.004):
        w0 = 2.0 * math.pi * f0
        quadrature = jnp.sum(weights / jnp.abs(w0**2 - lines**2 + 2j * zeta * w0 * lines) ** 2)
        return abs(float(quadrature) / (math.pi / (4.0 * zeta * w0**3)) - 1.0)

    for f0 in (40.0, 150.0, 2500.0):
        assert error(f0, lines, weights) < 1e-3, f0
    assert error(2500.0, *statistics_lines(6400.0, spacing=0.01)) > 1e-2
    assert error(150.0, *statistics_lines(6400.0, spacing=0.0, floor_hz=20.0)) > 1e-2  # 1 Hz lines


def test_statistics_are_the_same_traced_or_not(beam, bands):
    """The statistics lines are constants of the force band, not the fit's lines: the bed's
    converged state is the same computed eagerly and under ``jit`` (where the fit's lines are
    traced), and the same whichever lines the fit asks for."""
    sys = modal_system(beam, ParticleBed(TUNGSTEN_CARBIDE, 0.5e-3, 1.0), num_modes=MODES, spheres_per_hole=2,
                       granular=CLOSURE)
    freqs = jnp.arange(0.5 * bands[0][0], bands[1][-1], 1.0)
    eager = bed_statistics(sys, freqs, 10.0, 6400.0, 256)
    traced = jax.jit(lambda s, f: bed_statistics(s, f, 10.0, 6400.0, 256))(sys, freqs)
    other = bed_statistics(sys, freqs[::7], 10.0, 6400.0, 256)
    for key in ("wall_acceleration", "bed_acceleration", "lifted", "loss"):
        assert jnp.allclose(traced[key], eager[key], rtol=1e-9, atol=0.0), key
        assert jnp.allclose(other[key], eager[key], rtol=1e-9, atol=0.0), key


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


EXPORT_SCRIPT = """
import jax, jax.numpy as jnp
from pdjax._validate import traced_checks_as
from pdjax.bed.closure import GranularClosure
from pdjax.bed.material import TUNGSTEN_CARBIDE
from pdjax.bed.packing import ParticleBed
from pdjax.model.linear import linear_frf
from pdjax.model.system import modal_system
from pdjax.paper.specimens import paper_beam

beam, bed = paper_beam(), ParticleBed(TUNGSTEN_CARBIDE, 0.1e-3, 0.9)
freqs = jnp.arange(600.0, 700.0, 4.0)

def energy(x):
    sys = modal_system(beam, bed, num_modes=3, spheres_per_hole=2, granular=GranularClosure(*x))
    return jnp.sum(jnp.abs(linear_frf(sys, freqs, 10.0, 6400.0, 1024)[0]) ** 2)

with traced_checks_as("nan"):
    for fn in (energy, jax.grad(energy), jax.jacfwd(energy)):
        jax.export.export(jax.jit(fn))(jnp.array([0.3, 0.05, 30.0, 0.01])).serialize()
print("exported")
"""


def test_the_route_and_its_derivatives_can_be_exported():
    """Under the command line's settings (``EQX_ON_ERROR=nan``, ``traced_checks_as("nan")``: no
    host callback) the granular route, its gradient and its ``jacfwd`` (the command line's delta
    method) export and serialise (``jax.export``): no custom call without a compatibility
    guarantee (GMRES's LAPACK QR, for one) in them, so ``damping --closure granular`` keeps its
    ahead-of-time entry."""
    import os
    import subprocess
    import sys

    env = {**os.environ, "EQX_ON_ERROR": "nan", "JAX_ENABLE_X64": "1"}
    run = subprocess.run([sys.executable, "-c", EXPORT_SCRIPT], capture_output=True, text=True, env=env,
                         timeout=600)
    assert run.returncode == 0 and "exported" in run.stdout, run.stderr[-2000:]


def test_gradient_matches_finite_differences(beam, bands):
    """d/d parameter of the band-integrated |accelerance|² around mode 3, through the fixed point
    (implicit function theorem), for every closure parameter: finite, nonzero and equal to
    central differences at two steps. (A half-power ζ reads the FRF on discrete lines and can
    step by ~1e-3 of itself where a line enters its fit; the FRF itself is smooth.)"""
    bed = ParticleBed(TUNGSTEN_CARBIDE, 0.1e-3, 0.9)
    names = ("softness", "micro_slip", "cohesion", "wall_softness")
    # micro-slip 0.05, not CLOSURE's 5: there the seated loss sits at its cap 1/Q = 2 over the
    # whole band (Γ_rms ~ 10) and its derivative vanishes to round-off
    x0 = jnp.array([0.3, 0.05, 30.0, 0.01])
    lo, hi = bands[0][2], bands[1][2]
    freqs = jnp.arange(lo, hi, 4.0)  # the fit's lines; the statistics have their own (statistics_lines)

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
