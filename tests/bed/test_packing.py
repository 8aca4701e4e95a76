"""Packing in a horizontal circular hole (paper Section 3.3, eqs. 1-5)."""

import math
import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import HOLE_RADIUS as R
from helpers import central_difference
from scipy.integrate import quad
from scipy.optimize import brentq

from pdjax._validate import PdjaxInputError
from pdjax.bed.material import TUNGSTEN_CARBIDE
from pdjax.bed.packing import (
    ARC_SMOOTHING,
    PSI_MAX,
    PSI_MIN,
    Hole,
    ParticleBed,
    check_bed_in_hole,
    chord_width,
    crossing_volume,
    fill_height,
    layer_count,
    layer_interfaces,
    layer_spacing,
    particle_mass,
    segment_fraction,
    wetted_angle,
)

# --------------------------------------------------------------------------- references


def segment_area(h, radius):
    """Circular segment area A(H) = R² acos((R-H)/R) - (R-H)√(2RH - H²), independent of pdjax."""
    return radius**2 * math.acos((radius - h) / radius) - (radius - h) * math.sqrt(max(2 * radius * h - h * h, 0.0))


def brentq_height(theta, radius=R):
    """Fill height by scipy root-finding on A(H) = Θ π R²."""
    if theta >= 1.0:
        return 2.0 * radius
    return brentq(lambda h: segment_area(h, radius) - theta * math.pi * radius**2, 0.0, 2.0 * radius,
                  xtol=1e-18, rtol=4 * np.finfo(float).eps, maxiter=500)


def regularised(theta):
    """The packing the geometry uses: the deficit u = 1 − Θ taken as u(1 − exp(−u²/ε²))."""
    theta = np.asarray(theta, float)
    u = 1.0 - theta
    return np.where(u > 27 * ARC_SMOOTHING, theta, 1.0 - u * -np.expm1(-((u / ARC_SMOOTHING) ** 2)))


def eq3_spacing(psi, r):
    """Eq. (3) solved for s with the paper's printed limits, written out independently."""
    s_max, s_min = 2.0 * r, 2.0 * math.sqrt(6.0) / 3.0 * r
    psi_min, psi_max = math.pi / 6.0, math.pi / (3.0 * math.sqrt(2.0))
    # (ψ_max - ψ_min)/(s_min - s_max) = (ψ_max - ψ)/(s_min - s)
    #   =>  s = s_min - (ψ_max - ψ)(s_min - s_max)/(ψ_max - ψ_min)
    return s_min - (psi_max - psi) * (s_min - s_max) / (psi_max - psi_min)


THETA_GRID = np.array([1e-6, 1e-4, 1e-2, 0.05, 0.2, 0.37, 0.5, 0.63, 0.8, 0.95, 0.999, 1.0])

# --------------------------------------------------------------------------- jitted once

_height_grid = jax.jit(jax.vmap(fill_height, in_axes=(0, None)))
_dheight_grid = jax.jit(jax.vmap(jax.grad(fill_height), in_axes=(0, None)))
_dheight_dradius = jax.jit(jax.grad(fill_height, argnums=1))
_fraction_grid = jax.jit(jax.vmap(segment_fraction, in_axes=(0, None)))
_spacing_grid = jax.jit(jax.vmap(layer_spacing, in_axes=(0, None)))
_chord = jax.jit(chord_width)
_dchord = jax.jit(jax.vmap(jax.grad(chord_width), in_axes=(0, None)))

_HOLE = Hole(2 * R, 0.5)


def _weights(diameter, packing):
    bed = ParticleBed(TUNGSTEN_CARBIDE, diameter, packing)
    return layer_interfaces(bed, _HOLE)


def _weight_sum(diameter, packing):
    return jnp.sum(_weights(diameter, packing)[1])


_weights_j = jax.jit(_weights)
_weight_sum_j = jax.jit(_weight_sum)
_weight_sum_grad = jax.jit(jax.grad(_weight_sum, argnums=(0, 1)))


# --------------------------------------------------------------------------- masses


def test_beam_particle_mass_matches_paper():
    """Paper Section 7: 432 g of 0.1 mm WC at Θ = 100 % in three 6 mm × 500 mm holes."""
    bed = ParticleBed(TUNGSTEN_CARBIDE, 0.1e-3, 1.0)
    mass = 3.0 * float(particle_mass(bed, Hole(6e-3, 0.5)))
    assert mass == pytest.approx(0.432, rel=0.02)
    # Independent arithmetic: ψ ρ π R² L per hole.
    assert mass == pytest.approx(3 * 0.625 * 16300.0 * math.pi * 3e-3**2 * 0.5, rel=1e-12)


def test_plate_particle_mass_matches_paper():
    """Paper Section 8: 671 g of 0.5 mm WC in 4 + 4 crossed 6 mm × 300 mm holes (16 crossings)."""
    bed = ParticleBed(TUNGSTEN_CARBIDE, 0.5e-3, 1.0)
    hole = Hole(6e-3, 0.3)
    mass = 8.0 * float(particle_mass(bed, hole)) - 16.0 * float(crossing_volume(hole.radius) * bed.bulk_density)
    assert mass == pytest.approx(0.671, rel=0.03)


def test_partial_fill_extent_scales_mass():
    bed = ParticleBed(TUNGSTEN_CARBIDE, 0.5e-3, 1.0)
    full = float(particle_mass(bed, Hole(6e-3, 0.3)))
    part = float(particle_mass(bed, Hole(6e-3, 0.3, fill_start=0.06, fill_end=0.24)))
    assert part == pytest.approx(0.6 * full, rel=1e-12)


def test_crossing_volume_is_steinmetz_solid():
    # Two perpendicular cylinders of radius R: square cross-sections of side 2√(R² - z²).
    vol, _ = quad(lambda z: (2.0 * math.sqrt(R * R - z * z)) ** 2, -R, R, epsabs=0, epsrel=1e-13)
    assert float(crossing_volume(R)) == pytest.approx(vol, rel=1e-10)


# --------------------------------------------------------------------------- layer spacing


def test_layer_spacing_eq4_over_range():
    r = 0.15e-3
    psi = np.linspace(0.5236, 0.7405, 41)
    s = np.asarray(_spacing_grid(jnp.asarray(psi), r))
    np.testing.assert_allclose(s, (2.886 - 1.691 * psi) * r, rtol=1e-3)
    np.testing.assert_allclose(s, [eq3_spacing(p, r) for p in psi], rtol=1e-12)


def test_layer_spacing_limits_and_settled_value():
    r = 0.25e-3
    assert float(layer_spacing(PSI_MAX, r)) == pytest.approx(1.633 * r, rel=1e-3)
    assert float(layer_spacing(0.7405, r)) == pytest.approx(1.633 * r, rel=1e-3)
    assert float(layer_spacing(0.5236, r)) == pytest.approx(2.0 * r, rel=1e-5)
    assert float(layer_spacing(0.625, r)) == pytest.approx(1.83 * r, rel=1e-3)  # eq. (5)


def test_layer_spacing_accepts_exact_psi_min():
    """ψ_min = π/6 (the module's own PSI_MIN) is the lower end of the range: s = 2r.

    Currently FAILS: the check uses round(PSI_MIN, 4) = 0.5236 > π/6 = 0.52359878 as the lower
    bound, so PSI_MIN itself is rejected (see report).
    """
    r = 0.25e-3
    try:
        s = float(layer_spacing(PSI_MIN, r))
    except PdjaxInputError as err:  # pragma: no cover - documents the current bug
        pytest.fail(f"layer_spacing(PSI_MIN) must give 2r, but raised: {err}")
    assert s == pytest.approx(2.0 * r, rel=1e-12)


def test_particle_bed_accepts_documented_psi_range():
    """ParticleBed documents ψ ∈ [0.5236, 0.7406] (paper: 52.36 %-74.06 %); both ends must build.

    Currently FAILS: the upper bound is round(PSI_MAX, 4) = 0.7405, and PSI_MIN is rejected as above.
    """
    rejected = []
    for psi in (PSI_MIN, 0.5236, PSI_MAX, 0.7406):
        try:
            ParticleBed(TUNGSTEN_CARBIDE, 0.3e-3, 1.0, filling_ratio=psi)
        except PdjaxInputError as err:
            rejected.append((psi, str(err)))
    assert not rejected, f"documented filling ratios rejected: {rejected}"


# --------------------------------------------------------------------------- fill height


def test_fill_height_round_trip():
    h = _height_grid(jnp.asarray(THETA_GRID), R)
    back = np.asarray(_fraction_grid(h, R))
    np.testing.assert_allclose(back, regularised(THETA_GRID), rtol=1e-12, atol=1e-12)
    assert np.all(np.diff(np.asarray(h)) > 0)


def test_fill_height_special_values():
    assert float(fill_height(0.5, R)) == pytest.approx(R, rel=1e-14)
    # Near Θ = 1 the inverse is ill-conditioned (dH/dΘ → ∞): H is only good to ~1e-11 R there.
    assert float(fill_height(1.0, R)) == pytest.approx(2.0 * R, rel=1e-10)
    assert float(fill_height(1.0, R)) <= 2.0 * R


def test_fill_height_matches_brentq():
    h = np.asarray(_height_grid(jnp.asarray(THETA_GRID), R))
    ref = np.array([brentq_height(t) for t in regularised(THETA_GRID)])
    np.testing.assert_allclose(h, ref, rtol=1e-10, atol=1e-10 * R)
    # and the other direction: the library's segment fraction against A(H)/πR²
    frac = np.asarray(_fraction_grid(jnp.asarray(ref), R))
    np.testing.assert_allclose(frac, [segment_area(x, R) / (math.pi * R**2) for x in ref], rtol=1e-10,
                               atol=1e-15)


def test_fill_height_scales_with_radius():
    assert float(fill_height(0.3, 2 * R)) == pytest.approx(2 * float(fill_height(0.3, R)), rel=1e-14)
    # custom JVP in the radius: ∂H/∂R = H/R at fixed Θ
    assert float(_dheight_dradius(0.3, R)) == pytest.approx(float(fill_height(0.3, R)) / R, rel=1e-12)


@pytest.mark.parametrize("theta", [0.01, 0.2, 0.5, 0.77, 0.95])
def test_fill_height_grad_vs_fd_and_analytic(theta):
    step = 1e-7 * theta
    fd = central_difference(lambda t: fill_height(t, R), theta, step)
    ad = float(_dheight_grid(jnp.asarray([theta]), R)[0])
    assert ad == pytest.approx(fd, rel=1e-5)
    h = brentq_height(theta)
    analytic = math.pi * R**2 / (2.0 * math.sqrt(h * (2 * R - h)))  # πR² / b(H)
    assert ad == pytest.approx(analytic, rel=1e-5)


def test_fill_height_grad_finite_at_ends():
    g = np.asarray(_dheight_grid(jnp.asarray([1e-6, 1.0]), R))
    assert np.all(np.isfinite(g)), g
    assert g[0] > 0
    assert abs(g[1]) < 1e-12 * R  # the regularised height has its maximum 2R at full packing
    h = np.asarray(_height_grid(jnp.asarray([1e-6, 1.0]), R))
    assert np.all(np.isfinite(h))


_angle_grad = jax.jit(jax.vmap(jax.grad(wetted_angle)))


def test_wetted_angle_is_the_segment_angle_with_a_finite_slope_at_full_packing():
    """The arc against acos of scipy's fill height (at the regularised packing, which is Θ itself
    below 0.97), its slope against 2π/(1 − cos α) there and against central differences at two
    steps where it is regularised, and the analytic limit (12π)^{1/3} ε^{-2/3} at Θ = 1."""
    for theta in (0.02, 0.3, 0.7, 0.95, 0.999, 0.99999, 1.0):
        ref = 2.0 * math.acos(1.0 - brentq_height(float(regularised(theta))) / R)
        assert float(wetted_angle(theta)) == pytest.approx(ref, rel=1e-9, abs=1e-7)
    low = np.array([0.02, 0.3, 0.7, 0.95])
    alpha = np.array([2.0 * math.acos(1.0 - brentq_height(t) / R) for t in low])
    np.testing.assert_allclose(np.asarray(_angle_grad(jnp.asarray(low))), 2 * math.pi / (1 - np.cos(alpha)), rtol=1e-7)
    near = np.array([0.99, 0.999, 0.9999, 1.0 - 1e-6])
    ad = np.asarray(_angle_grad(jnp.asarray(near)))
    for step in (1e-7, 1e-8):
        fd = [central_difference(wetted_angle, t, step * min(1.0, (1.0 - t) / 1e-6)) for t in near]
        np.testing.assert_allclose(ad, fd, rtol=1e-4)
    limit = (12.0 * math.pi) ** (1.0 / 3.0) * ARC_SMOOTHING ** (-2.0 / 3.0)
    assert float(_angle_grad(jnp.asarray([1.0]))[0]) == pytest.approx(limit, rel=1e-9)
    assert np.all(np.isfinite(ad)) and np.all(ad < 1.01 * limit)


# --------------------------------------------------------------------------- chord width


def test_chord_width_values():
    assert float(_chord(R, R)) == pytest.approx(2 * R, rel=1e-15)
    assert float(_chord(0.0, R)) == 0.0
    assert float(_chord(2 * R, R)) == 0.0
    y = 0.4 * R
    assert float(_chord(y, R)) == pytest.approx(2 * math.sqrt(R**2 - (R - y) ** 2), rel=1e-14)


def test_chord_width_grad_finite_at_ends():
    g = np.asarray(_dchord(jnp.asarray([0.0, R, 2 * R]), R))
    assert np.all(np.isfinite(g))
    assert abs(g[1]) < 1e-12  # widest chord at mid-height


# --------------------------------------------------------------------------- layer interfaces


@pytest.mark.parametrize("diameter, packing", [(0.1e-3, 1.0), (0.3e-3, 0.9), (0.5e-3, 0.5), (1e-3, 0.2),
                                               (0.05e-3, 0.05)])
def test_layer_interfaces_weights_and_count(diameter, packing):
    y, w = (np.asarray(a) for a in _weights_j(diameter, packing))
    assert y.shape == w.shape == (256,)
    assert np.all((w >= 0.0) & (w <= 1.0))
    assert np.all(y <= 2 * R + 1e-15) and np.all(np.diff(y) >= 0)
    s = eq3_spacing(0.625, 0.5 * diameter)
    ratio = brentq_height(packing) / s
    assert abs(w.sum() - (ratio - 1.0)) <= 1.0
    # exact structure: floor(H/s) - 1 full interfaces plus a smoothstep of the remainder
    frac = ratio - math.floor(ratio)
    assert w.sum() == pytest.approx(math.floor(ratio) - 1 + 3 * frac**2 - 2 * frac**3, abs=1e-8)
    bed = ParticleBed(TUNGSTEN_CARBIDE, diameter, packing)
    assert int(layer_count(bed, _HOLE)) == math.floor(ratio)


@pytest.mark.parametrize("diameter, packing", [(0.1e-3, 1.0), (0.3e-3, 0.9), (0.5e-3, 0.5), (0.07e-3, 0.33)])
def test_layer_weight_sum_grad(diameter, packing):
    s = eq3_spacing(0.625, 0.5 * diameter)
    h = brentq_height(packing)
    ratio = h / s
    frac = ratio - math.floor(ratio)
    assert 0.05 < frac < 0.95, "test point must lie away from the kinks at integer H/s"
    g_d, g_t = (float(v) for v in _weight_sum_grad(diameter, packing))
    assert np.isfinite(g_d) and np.isfinite(g_t)
    fd_d = central_difference(lambda d: _weight_sum_j(d, packing), diameter, 1e-7 * diameter)
    assert g_d == pytest.approx(fd_d, rel=1e-5)
    if packing < 1.0:  # Θ = 1 is the end of the domain: no central difference there
        fd_t = central_difference(lambda t: _weight_sum_j(diameter, t), packing, 1e-7 * packing)
        assert g_t == pytest.approx(fd_t, rel=1e-5)
    # analytic: d(sum)/d(H/s) = 6 f (1 - f); H/s ∝ 1/φ, dH/dΘ = πR²/b(H)
    dsum = 6 * frac * (1 - frac)
    assert g_d == pytest.approx(-dsum * ratio / diameter, rel=1e-5)
    if packing < 1.0:
        assert g_t == pytest.approx(dsum / s * math.pi * R**2 / (2 * math.sqrt(h * (2 * R - h))), rel=1e-5)


def test_layer_weight_sum_grad_finite_at_kink_and_full_hole():
    g = _weight_sum_grad(0.1e-3, 1.0)
    assert all(np.isfinite(float(v)) for v in g)


# --------------------------------------------------------------------------- bad input


def _message(exc_info):
    return str(exc_info.value)


@pytest.mark.parametrize("theta, shown, allowed", [(0.0, "0", "(0, 1]"), (1.2, "1.2", "(0, 1]")])
def test_bad_packing_ratio(theta, shown, allowed):
    for build in (lambda: ParticleBed(TUNGSTEN_CARBIDE, 0.3e-3, theta), lambda: fill_height(theta, R)):
        with pytest.raises(PdjaxInputError) as info:
            build()
        msg = _message(info)
        assert "packing ratio Theta" in msg and f"= {shown} " in msg and allowed in msg


@pytest.mark.parametrize("psi", [0.5, 0.8])
def test_bad_filling_ratio(psi):
    for build in (lambda: ParticleBed(TUNGSTEN_CARBIDE, 0.3e-3, 1.0, filling_ratio=psi),
                  lambda: layer_spacing(psi, 0.15e-3)):
        with pytest.raises(PdjaxInputError) as info:
            build()
        msg = _message(info)
        assert "filling ratio psi" in msg and f"= {psi:g} " in msg and "[0.5236, 0.74" in msg


def test_bad_particle_diameter():
    with pytest.raises(PdjaxInputError) as info:
        ParticleBed(TUNGSTEN_CARBIDE, 0.0, 1.0)
    msg = _message(info)
    assert "particle diameter" in msg and "= 0 m" in msg and "[5e-05, 0.001] m" in msg


def test_bad_hole_diameter():
    with pytest.raises(PdjaxInputError) as info:
        Hole(-6e-3, 0.5)
    msg = _message(info)
    assert "hole diameter" in msg and "-0.006 m" in msg and "(0, inf" in msg


def test_fill_end_beyond_length():
    with pytest.raises(PdjaxInputError) as info:
        Hole(6e-3, 0.5, fill_end=0.6)
    msg = _message(info)
    # concrete input: the message shows the value given and the hole's length as the bound
    assert "fill_end = 0.6 m" in msg and "[0, 0.5] m" in msg


def test_empty_fill_extent():
    with pytest.raises(PdjaxInputError, match="fill extent"):
        Hole(6e-3, 0.5, fill_start=0.2, fill_end=0.2)


def test_bed_larger_than_hole_raises():
    # 7 mm particles are outside ParticleBed's 0.05-1 mm range, so the bed is built small and resized.
    with pytest.raises(PdjaxInputError, match="particle diameter"):
        ParticleBed(TUNGSTEN_CARBIDE, 7e-3, 1.0)
    bed = eqx.tree_at(lambda b: b.diameter, ParticleBed(TUNGSTEN_CARBIDE, 0.5e-3, 1.0), jnp.asarray(7e-3))
    with pytest.raises(PdjaxInputError) as info:
        check_bed_in_hole(bed, Hole(6e-3, 0.5))
    msg = _message(info)
    assert "hole diameter - particle diameter" in msg and "-0.001 m" in msg
    # same ratio within ParticleBed's range: 0.7 mm particles in a 0.6 mm hole
    with pytest.raises(PdjaxInputError):
        check_bed_in_hole(ParticleBed(TUNGSTEN_CARBIDE, 0.7e-3, 1.0), Hole(0.6e-3, 0.5))


def test_bed_above_a_fifth_of_hole_warns():
    bed = eqx.tree_at(lambda b: b.diameter, ParticleBed(TUNGSTEN_CARBIDE, 0.5e-3, 1.0), jnp.asarray(1.5e-3))
    with pytest.warns(UserWarning, match="fifth"):
        check_bed_in_hole(bed, Hole(6e-3, 0.5))
    with pytest.warns(UserWarning, match="fifth"):
        check_bed_in_hole(ParticleBed(TUNGSTEN_CARBIDE, 0.15e-3, 1.0), Hole(0.6e-3, 0.5))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_bed_in_hole(ParticleBed(TUNGSTEN_CARBIDE, 1.0e-3, 1.0), Hole(6e-3, 0.5))  # 1/6: fine


def test_bad_packing_under_jit_raises_at_runtime():
    with pytest.raises(Exception) as info:
        jax.block_until_ready(jax.jit(fill_height)(1.5, R))
    assert "packing ratio Theta" in str(info.value)
    # and a valid value through the same compiled function is fine
    assert float(jax.jit(fill_height)(0.5, R)) == pytest.approx(R, rel=1e-14)
