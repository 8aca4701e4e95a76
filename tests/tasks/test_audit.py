"""Magnitude audit: response level against an independent integral, linearity checks, and
the figures quoted in docs/MODEL.md."""

import math

import numpy as np
import pytest

import pdjax  # noqa: F401
from pdjax.tasks.audit import audit, modal_amplitude
from pdjax.paper.specimens import paper_beam
from pdjax.bed.material import TUNGSTEN_CARBIDE
from pdjax.bed.packing import ParticleBed

ZETA_05_FULL = (0.0128, 0.00402, 0.0649, 0.0354, 0.101)  # Table 4, 0.5 mm, 100 %


@pytest.fixture(scope="module")
def result():
    return audit(paper_beam(), ParticleBed(TUNGSTEN_CARBIDE, 0.5e-3, 1.0), ZETA_05_FULL)


def test_modal_amplitude_matches_numerical_integral():
    """σ² = ∫ S_F φ² |H(f)|² df for a unit-modal-mass oscillator, by trapezoid."""
    f_n, zeta, phi, rms, band = 900.0, 0.004, 0.7, 10.0, 6400.0
    f = np.linspace(1.0, band, 2_000_001)
    w, wn = 2 * math.pi * f, 2 * math.pi * f_n
    h2 = 1.0 / ((wn**2 - w**2) ** 2 + (2 * zeta * wn * w) ** 2)
    variance = np.trapezoid(rms**2 / band * phi**2 * h2, f)
    assert float(modal_amplitude(f_n, phi, zeta, rms, band)) == pytest.approx(math.sqrt(2 * variance), rel=2e-3)


def test_coulomb_shear_scales_inversely_with_level_and_spheres_do_not(result):
    louder = audit(paper_beam(), ParticleBed(TUNGSTEN_CARBIDE, 0.5e-3, 1.0), ZETA_05_FULL, force_rms=20.0)
    # exact but for the 1e-15 m smoothing of |slip| near the slip field's zero crossings
    np.testing.assert_allclose(np.asarray(louder["zeta_shear"]), 0.5 * np.asarray(result["zeta_shear"]), rtol=1e-5)
    np.testing.assert_allclose(np.asarray(louder["zeta_spheres"]), np.asarray(result["zeta_spheres"]), rtol=1e-12)
    assert np.all(np.asarray(result["zeta_spheres"]) > 0)


def test_figures_quoted_in_model_md(result):
    """docs/MODEL.md §9: shear falls 9–38× short for 0.5 mm; §13: under the calibrated
    closure the seated spheres resonate near 2.4 kHz (0.5 mm) and 5.3 kHz (0.1 mm)."""
    from pdjax.tasks import calibration

    ratio = np.asarray(ZETA_05_FULL) / np.asarray(result["zeta_shear"])
    np.testing.assert_allclose(ratio, [14.1, 9.0, 33.6, 24.3, 37.9], rtol=0.01)
    c = calibration.load()
    for d, f in ((0.5e-3, 2392.0), (0.1e-3, 5348.0)):
        r = audit(paper_beam(), ParticleBed(TUNGSTEN_CARBIDE, d, 1.0), ZETA_05_FULL, contact_modulus=c.contact_modulus,
                  restitution=c.restitution)
        assert float(r["sphere_frequency_hz"]) == pytest.approx(f, rel=0.01)
    np.testing.assert_allclose(np.asarray(result["tip_acceleration_g"]), [3.0, 8.4, 2.7, 4.3, 2.9], rtol=0.02)
