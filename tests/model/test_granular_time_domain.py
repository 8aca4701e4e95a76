"""The granular closure in the time domain (``pdjax.model.simulate`` on a granular system,
docs/MODEL.md §18): each bed element one mass on the seated columns' Hertz contact, held by its
cohesion, damped at the micro-slip loss of its running RMS acceleration, free to fly."""

import numpy as np
import pytest

from pdjax.bed.closure import GranularClosure
from pdjax.bed.material import TUNGSTEN_CARBIDE
from pdjax.bed.packing import ParticleBed
from pdjax.model.bands import mode_bands
from pdjax.model.excitation import BandLimitedRandom, Harmonic
from pdjax.model.response import frf_damping, linear_damping
from pdjax.model.simulate import simulate
from pdjax.model.system import modal_system

MODES = 3
FS = 16384.0
CLOSURE = GranularClosure(0.3, 5.0, 30.0, 0.01)


@pytest.fixture(scope="module")
def system(beam):
    return modal_system(beam, ParticleBed(TUNGSTEN_CARBIDE, 0.5e-3, 1.0), num_modes=MODES, spheres_per_hole=2,
                        granular=CLOSURE)


def test_bed_at_rest_stays_at_rest(system):
    """Unforced, every bed element sits at its static penetration under weight and cohesion
    (``static_penetration`` with the lift threshold's load): nothing moves. A penetration that
    balanced the weight alone would drop the bed onto its cohesion and ring the beam."""
    r = simulate(system, Harmonic(0.0, 500.0), 0.01, FS)
    assert float(np.max(np.abs(np.asarray(r.displacement)))) < 1e-12  # rounding; a wrong preload: ~1e-9 m
    assert float(r.ledger["impact"][-1]) < 1e-18


def test_energy_ledger_closes_at_the_paper_level(system):
    """At 10 N the beds fly and land: work in = stored + structural + shear + impact to 5e-3 of
    the work, every dissipation rate ≥ 0, and the beds dissipate."""
    r = simulate(system, BandLimitedRandom(10.0, 6400.0, duration=0.05), 0.03, FS)
    residual = np.asarray(r.ledger_residual())
    assert np.all(np.isfinite(residual)) and np.max(np.abs(residual)) < 5e-3
    for name in ("structural", "shear", "impact"):
        assert np.all(np.asarray(r.power[name]) >= 0.0), f"{name} dissipation rate negative"
    assert float(r.ledger["impact"][-1]) > 0.1 * float(r.ledger["work"][-1])


def test_seated_bed_agrees_with_the_linear_route(system, beam):
    """At 0.1 N the bed stays seated (Γ_rms ≪ 1) and both routes describe one linear absorber of
    the same low-frequency compliance: mode 1 (far below its ~2.5 kHz resonance) agrees within
    15 %. Mode 2 only within ×2: the element's contact loss is viscous, the columns' hysteretic
    (a complex wave number), so their sub-resonant losses differ (docs/MODEL.md §18)."""
    bands = mode_bands(modal_system(beam, None, num_modes=MODES).elastic_frequencies_hz(MODES))
    linear = np.asarray(linear_damping(system, modes=MODES, bands=bands, resolution_hz=1.0, force_rms=0.1,
                                       iterations=1024).zeta)
    frf = np.asarray(frf_damping(system, modes=MODES, force_rms=0.1, resolution_hz=2.0, averages=2, transient=0.3,
                                 bands=bands).zeta)
    assert frf[0] == pytest.approx(linear[0], rel=0.15)
    assert 0.5 < frf[1] / linear[1] < 2.0


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="open (docs/MODEL.md §18): at 10 N the bouncing bed element damps mode 1 "
                                       "4-5x the linear route's Gaussian mixture and decouples from modes 4-5")
def test_routes_agree_at_the_paper_level():
    """The requirement: at 10 N the time-domain and linear routes agree within 25 % on modes 1–5,
    here for the 0.5 mm, Θ = 1 bed under the shipped closure (``validation/routes_at_10n.py``
    prints all three configurations of the requirement)."""
    from pdjax.bed.closure import load_granular
    from pdjax.paper.specimens import paper_beam
    from pdjax.tasks import closure_fit
    from pdjax.tasks.calibration import beam_bands

    beam = paper_beam()
    sys = closure_fit.system(load_granular(), beam, ParticleBed(TUNGSTEN_CARBIDE, 0.5e-3, 1.0),
                             zeta=closure_fit.host_damping())
    bands = beam_bands(beam)
    linear = np.asarray(linear_damping(sys, bands=bands, resolution_hz=1.0, force_rms=10.0, iterations=1024).zeta)
    frf = np.asarray(frf_damping(sys, force_rms=10.0, resolution_hz=2.0, averages=2, transient=0.3, bands=bands).zeta)
    np.testing.assert_allclose(frf, linear, rtol=0.25)
