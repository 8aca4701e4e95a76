"""The granular bed (``pdjax.bed.granular``): effective-medium speed, columns, seated mass,
lift-off and the lifted bed's momentum sink, each against an independent reference."""

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import HOLE_RADIUS, ROOT

from pdjax.bed import granular
from pdjax.bed.material import TUNGSTEN_CARBIDE
from pdjax.bed.packing import ParticleBed, fill_height, segment_fraction
from pdjax.bed.pressure import GRAVITY


def test_effective_medium_speed_scaling_and_magnitude():
    """c ∝ P^{1/6} and Z^{1/3} exactly (Hertz–Mindlin); at the gravity pressures of the paper's
    beds (WC, ψ = 0.625, 1.5–6 mm deep) 100–200 m/s, the range quoted for these beds."""
    c = lambda p, z=granular.COORDINATION: float(granular.effective_medium_speed(TUNGSTEN_CARBIDE, 0.625, p, z))  # noqa: E731
    assert c(64.0 * 300.0) / c(300.0) == pytest.approx(2.0, rel=1e-12)
    assert c(300.0, 8.0 * granular.COORDINATION) / c(300.0) == pytest.approx(2.0, rel=1e-12)
    rho_b = 0.625 * float(TUNGSTEN_CARBIDE.density)
    for height in (1.5e-3, 6e-3):
        assert 100.0 < c(rho_b * GRAVITY * 0.5 * height) < 200.0


@pytest.mark.parametrize("packing", [0.1, 0.5, 0.9, 1.0])
def test_columns_fill_the_segment(packing):
    """The columns' area 2∫h dx is the filled segment's πR²Θ (to the quadrature of a kinked
    integrand), their mass fractions sum to 1 and no column is taller than the hole."""
    height = fill_height(packing, HOLE_RADIUS)
    h, f = granular.columns(height, HOLE_RADIUS, nodes=64)
    t, w = np.polynomial.legendre.leggauss(64)
    theta = 0.25 * math.pi * (t + 1.0)
    area = 2.0 * np.sum(np.asarray(h) * HOLE_RADIUS * np.cos(theta) * 0.25 * math.pi * w)
    assert area / (math.pi * HOLE_RADIUS**2) == pytest.approx(float(segment_fraction(height, HOLE_RADIUS)), abs=2e-3)
    assert float(jnp.sum(f)) == pytest.approx(1.0, abs=1e-12)
    assert float(jnp.max(h)) <= 2.0 * HOLE_RADIUS + 1e-15


@pytest.mark.parametrize("packing", [0.5, 0.999, 1.0])
def test_seated_mass_gradient_finite_and_matches_differences(packing):
    """d/dΘ of the seated mass at a line through fill height, columns and speeds: finite at the
    edges (Θ = 1, where dH/dΘ is floored) and equal to central differences at two steps."""
    bed0 = ParticleBed(TUNGSTEN_CARBIDE, 0.5e-3, 0.5)

    def m(p):
        h, f = granular.columns(fill_height(p, HOLE_RADIUS), HOLE_RADIUS)
        c = granular.column_speeds(bed0, h, 0.3)
        return jnp.real(granular.seated_mass(2 * math.pi * 3000.0, h, f, c, 5.0))

    g = float(jax.grad(m)(packing))
    assert math.isfinite(g)
    if packing < 0.999:
        for step in (1e-4, 1e-5):
            fd = (float(m(packing + step)) - float(m(packing - step))) / (2 * step)
            assert g == pytest.approx(fd, rel=2e-2, abs=1e-6)


def test_seated_mass_equals_the_complex_tangent_it_rewrites():
    """``seated_mass``'s real-arithmetic tan z/z (and its base spring) equals the direct complex
    Σ f tan(z)/z β/(β − ω² tan(z)/z) by ``jnp.tan`` to 1e-10 (both are ill-conditioned beside a
    lossless pole) over phases 1e-7–40 rad (past many
    quarter-wave resonances), Q from 0.5 (critically damped) to 1e12 (lossless), with an empty
    column; and so does its derivative in Q and in the speeds."""
    h = jnp.array([0.0, 1e-3, 3e-3, 6e-3])
    f = jnp.array([0.1, 0.2, 0.3, 0.4])
    c = jnp.array([50.0, 60.0, 80.0, 90.0])
    base = (2 * math.pi * jnp.array([1.0, 3000.0, 5000.0, 8000.0])) ** 2
    w = 2 * math.pi * jnp.geomspace(1e-3, 2e5, 2001)

    def direct(w, c, q, base):
        z = w[:, None] * h / jnp.where(h > 0, c, 1.0) * (1.0 - 0.5j / q)
        zs = jnp.where(h > 0, z, 1.0)
        s = jnp.where(h > 0, jnp.tan(zs) / zs, 1.0)
        return jnp.sum(f * s * base / (base - w[:, None] ** 2 * s), axis=-1)

    for q in (0.5, 3.0, 50.0, 1e12):
        ours = granular.seated_mass(w, h, f, c, q, base)
        ref = direct(w, c, q, base)
        assert float(jnp.max(jnp.abs(ours - ref) / jnp.abs(ref))) < 1e-10, q
        def power(c, q, fn):
            return jnp.sum(jnp.abs(fn(w[::50], h, f, c, q, base)) ** 2)

        def reference(w, h, f, c, q, base):
            return direct(w, c, q, base)

        for arg in (0, 1) if q < 1e6 else (0,):  # d/dc (the speeds: softness), d/dQ (the loss; ~0 if lossless)
            ours_g = jax.grad(power, arg)(c, q, granular.seated_mass)
            ref_g = jax.grad(power, arg)(c, q, reference)
            assert jnp.allclose(ours_g, ref_g, rtol=1e-9, atol=0.0), (q, arg)


def test_seated_mass_limits_passivity_and_modal_expansion():
    """tan(z)/z → 1 at ω → 0; Im ≤ 0 (the bed only absorbs) over 0–20 kHz; and below the first
    resonance the lossless value equals the sum of the quarter-wave oscillators of ``seated_modes``."""
    h = jnp.array([1e-3, 3e-3, 6e-3])
    f = jnp.array([0.2, 0.3, 0.5])
    c = jnp.array([60.0, 80.0, 90.0])
    assert complex(granular.seated_mass(1e-3, h, f, c, 10.0)) == pytest.approx(1.0, abs=1e-9)
    w = 2 * math.pi * jnp.linspace(10.0, 2e4, 400)
    assert float(jnp.max(jnp.imag(granular.seated_mass(w, h, f, c, 10.0)))) <= 1e-15
    base = (2 * math.pi * jnp.array([3000.0, 5000.0, 8000.0])) ** 2  # columns on springs: still passive
    assert float(jnp.max(jnp.imag(granular.seated_mass(w, h, f, c, 10.0, base)))) <= 1e-15
    assert complex(granular.seated_mass(1e-3, h, f, c, 10.0, base)) == pytest.approx(1.0, abs=1e-9)
    w0 = 2 * math.pi * 2000.0  # below the tallest column's quarter-wave, 90/(4·6e-3) = 3.75 kHz
    mass, omega = granular.seated_modes(h, f, c, count=4000)
    expansion = float(jnp.sum(mass / (1.0 - (w0 / omega) ** 2)))
    assert expansion == pytest.approx(float(jnp.real(granular.seated_mass(w0, h, f, c, 1e12))), rel=1e-3)


def test_lifted_fraction_is_the_gaussian_tail():
    """χ against a Monte-Carlo estimate of P(a < −a_lift) for Gaussian a; 0 with a zero slope at σ → 0."""
    a = np.random.default_rng(1).standard_normal(2_000_000)
    for sigma, threshold in ((5.0, GRAVITY), (20.0, GRAVITY), (20.0, 3 * GRAVITY)):
        assert float(granular.lifted_fraction(sigma, threshold)) == pytest.approx(
            np.mean(sigma * a < -threshold), abs=2e-3)
    assert float(granular.lifted_fraction(0.0)) == 0.0
    assert float(jax.grad(granular.lifted_fraction)(0.0)) == 0.0


def test_maxwell_impedance_limits():
    """A mass behind a dashpot: iωm at ω ≪ c/m, c at ω ≫ c/m, Re ≥ 0 between."""
    m, c = 0.01, 50.0  # corner c/m = 5000 rad/s
    assert complex(granular.maxwell_impedance(1.0, m, c)) == pytest.approx(1j * m, rel=1e-3)
    assert complex(granular.maxwell_impedance(1e9, m, c)) == pytest.approx(c, rel=1e-3)
    z = granular.maxwell_impedance(jnp.geomspace(1.0, 1e8, 50), m, c)
    assert float(jnp.min(jnp.real(z))) >= 0.0


def test_cohesion_raises_lift_off_and_scales_as_inverse_diameter():
    """The tensile strength σ_t ∝ 1/d; lift-off at g + σ_t/(ψρH): g without cohesion."""
    assert float(granular.cohesive_stress(0.5e-3, 100.0)) == pytest.approx(20.0)
    coarse = ParticleBed(TUNGSTEN_CARBIDE, 0.5e-3, 1.0)
    assert float(granular.lift_threshold(coarse, 6e-3, 0.0)) == pytest.approx(GRAVITY)
    weight = float(coarse.bulk_density) * 6e-3  # kg/m² over the full hole's height
    assert float(granular.lift_threshold(coarse, 6e-3, 100.0)) == pytest.approx(GRAVITY + 20.0 / weight)


def test_wall_layer_is_hertz_contacts_in_parallel():
    """The base of a column: n = ψ/(πd²/4) Hertz contacts per m², each at its share f of the column's
    weight with tangent stiffness dF/dδ of F = (4/3)E*√R δ^{3/2} (by differences), over the column's
    mass per area; finer beds stand on stiffer layers (∝ d^{-1} at fixed height)."""
    from pdjax.bed.impact import effective_modulus
    from pdjax.bed.material import STEEL

    bed = ParticleBed(TUNGSTEN_CARBIDE, 0.3e-3, 1.0)
    h, softness = 4e-3, 0.01
    beta = float(granular.wall_layer_stiffness(bed, STEEL, jnp.asarray(h), 0.0, softness))
    e_star = softness * float(effective_modulus(TUNGSTEN_CARBIDE, STEEL))
    r, n = 0.15e-3, 0.625 / (0.25 * math.pi * 0.3e-3**2)
    f = float(bed.bulk_density) * GRAVITY * h / n
    k = 4.0 / 3.0 * e_star * math.sqrt(r)
    delta = (f / k) ** (2.0 / 3.0)
    tangent = (k * (delta * 1.001) ** 1.5 - k * (delta * 0.999) ** 1.5) / (0.002 * delta)
    assert beta == pytest.approx(n * tangent / (float(bed.bulk_density) * h), rel=1e-5)
    fine = ParticleBed(TUNGSTEN_CARBIDE, 0.1e-3, 1.0)
    ratio = float(granular.wall_layer_stiffness(fine, STEEL, jnp.asarray(h), 0.0, softness)) / beta
    assert ratio == pytest.approx(3.0, rel=1e-9)


def test_lift_coefficient_against_the_dem_reference():
    """κ: the harmonic momentum-sink dissipation 4κχ_h m g A against every baseline DEM point with
    Γ ≥ 3 (the bed lifts; ``pdjax/data/dem_segment.json``): within ×1.5 on at least 75 % of them,
    and the points' geometric-mean κ within 10 % of ``LIFT_COEFFICIENT``."""
    points = json.loads((ROOT / "pdjax/data/dem_segment.json").read_text())["points"]
    base = [p for p in points if p["gamma"] >= 3 and p["modulus_pa"] == 5e9 and p["friction"] == 0.4
            and p["restitution"] == 0.6]
    assert len(base) >= 15
    ratio = np.array([float(granular.harmonic_lift_dissipation(p["bed_mass_per_m"], p["gamma"], p["frequency_hz"]))
                      / p["dissipation_wall_force"] for p in base])
    assert np.mean((ratio > 1 / 1.5) & (ratio < 1.5)) >= 0.75
    assert np.exp(np.mean(np.log(ratio))) == pytest.approx(1.0, abs=0.1)
    assert float(granular.harmonic_lift_dissipation(0.25, 0.9, 1000.0)) == 0.0  # Γ < 1: seated, no flight


def test_stuck_bed_slip_is_the_bed_shearing_under_its_friction_limit():
    """The layers' extra elastic slip T s²/(G A): the limit force per length T over the interfaces'
    shear stiffness G·(A/s)/s per length, with G the effective-medium shear modulus × softness²
    (P-wave modulus K + 4G/3 = ψρ c², ``effective_medium_speed``, at the same pressure)."""
    bed = ParticleBed(TUNGSTEN_CARBIDE, 0.5e-3, 1.0)
    height, area, t, s, soft = 6e-3, math.pi * HOLE_RADIUS**2, 0.8, 4.6e-4, 0.3
    slip = float(granular.stuck_bed_slip(bed, height, area, t, s, soft, 0.0))
    p = float(bed.bulk_density) * GRAVITY * 0.5 * height
    k, g = (float(x) for x in granular.effective_medium_moduli(TUNGSTEN_CARBIDE, 0.625, p))
    c = float(granular.effective_medium_speed(TUNGSTEN_CARBIDE, 0.625, p))
    assert k + 4.0 / 3.0 * g == pytest.approx(float(bed.bulk_density) * c**2, rel=1e-12)
    assert slip == pytest.approx(t * s * s / (soft**2 * g * area), rel=1e-12)
    assert slip > granular.STICK_RATIO * s  # the bed's own shear, not the contacts', sets the stick


def test_seated_compliance_is_the_low_frequency_term_of_the_seated_mass():
    """J = lim (M(ω)/m − 1)/ω² of ``seated_mass`` (columns on their wall contacts), against that
    limit taken numerically at ω → 0."""
    bed = ParticleBed(TUNGSTEN_CARBIDE, 0.3e-3, 0.9)
    h, f = granular.columns(fill_height(0.9, HOLE_RADIUS), HOLE_RADIUS)
    c = granular.column_speeds(bed, h, 0.3, 100.0)
    beta = jnp.where(h > 0, 4e8, 1.0)
    j = float(granular.seated_compliance(h, f, c, beta))
    w = 2.0 * math.pi * 20.0
    limit = (float(jnp.real(granular.seated_mass(w, h, f, c, 1e12, beta))) - 1.0) / w**2
    assert limit == pytest.approx(j, rel=1e-4)


def test_seated_contact_has_the_columns_stiffness_and_loss_at_rest():
    """The Hertz contact of ``seated_contact`` at its static load F₀: tangent stiffness dF/dδ (a
    central difference) = m/J, and with ``seated_damping`` at quality factor Q the linearised
    contact's damping ratio c δ₀^{1/4}/(2√(m k)) = 1/(2Q)."""
    m, j, load, q = 0.05, 1.0 / (2.0 * math.pi * 3000.0) ** 2, 0.05 * 40.0, 1.7
    k = float(granular.seated_contact(m, j, load))
    d0 = (load / k) ** (2.0 / 3.0)
    h = 1e-4 * d0
    tangent = k * ((d0 + h) ** 1.5 - (d0 - h) ** 1.5) / (2.0 * h)
    assert tangent == pytest.approx(m / j, rel=1e-7)
    c = float(granular.seated_damping(m, k, q)) * d0**0.25
    assert c / (2.0 * math.sqrt(m * tangent)) == pytest.approx(1.0 / (2.0 * q), rel=1e-9)


def test_harmonic_response_limits():
    """A stiff bed (softness 1e3) below lift-off follows the wall: in-phase mass m, no loss; past
    Γ = 1 it dissipates the momentum sink of ``harmonic_lift_dissipation`` on top, its in-phase
    mass the seated share (1 − χ_h) m."""
    from pdjax.bed.material import STEEL

    bed, m = ParticleBed(TUNGSTEN_CARBIDE, 0.5e-3, 1.0), 0.25
    energy, mass, ratio = granular.harmonic_response(bed, STEEL, HOLE_RADIUS, m, 0.5, 1792.0, softness=1e3,
                                                     wall_softness=1e3)
    assert abs(complex(ratio) - 1.0) < 1e-3 and float(mass) == pytest.approx(m, rel=1e-3)
    assert 0.0 <= float(energy) < 1e-6 * m * (0.5 * GRAVITY / (2 * math.pi * 1792.0)) ** 2
    energy, mass, _ = granular.harmonic_response(bed, STEEL, HOLE_RADIUS, m, 4.0, 1792.0, softness=1e3,
                                                 wall_softness=1e3)
    assert float(energy) == pytest.approx(float(granular.harmonic_lift_dissipation(m, 4.0, 1792.0)), rel=1e-3)
    assert float(mass) == pytest.approx((1.0 - math.acos(0.25) / math.pi) * m, rel=1e-3)


def test_seated_stiff_bed_is_an_effective_medium_column_like_the_dem():
    """Every DEM point at 200 GPa or more (WC's real modulus: 600 GPa) with Γ ≤ 0.5, where the bed
    stays seated (at Γ = 1 its top already loosens: the DEM's in-phase mass halves at 4425 Hz):
    its in-phase effective mass against the columns of ``harmonic_response`` at the run's
    modulus (softness 1, smooth walls of the same material, no cohesion) within 15 %. Nothing
    fitted: Hertz–Mindlin effective-medium theory against particle-by-particle DEM."""
    from pdjax.bed.material import Material

    points = json.loads((ROOT / "pdjax/data/dem_segment.json").read_text())["points"]
    seated = [p for p in points if p["modulus_pa"] >= 2e11 and p["gamma"] <= 0.5 and p["friction"] == 0.4
              and p["restitution"] == 0.6]
    assert len(seated) >= 2
    for p in seated:
        material = Material(TUNGSTEN_CARBIDE.density, p["modulus_pa"], 0.25, TUNGSTEN_CARBIDE.friction_diameters,
                            TUNGSTEN_CARBIDE.friction_coefficients)
        bed = ParticleBed(material, p["diameter_mm"] * 1e-3, p["theta"])
        mass = float(granular.harmonic_response(bed, material, HOLE_RADIUS, p["bed_mass_per_m"], p["gamma"],
                                                p["frequency_hz"])[1])
        assert mass / p["effective_mass_per_m"] == pytest.approx(1.0, abs=0.15), p
