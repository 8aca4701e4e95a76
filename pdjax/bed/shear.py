"""Frictional shear between particle layers driven by bending (paper Section 4.2, eqs. 8–9).

Kinematics (docs/MODEL.md, "Shear friction"). Each horizontal particle layer is carried
axially by the hole wall at its own height, so two adjacent layers a spacing s apart are
driven to the relative axial displacement of the wall across s: under Euler–Bernoulli
bending u(x, z) = −z θ(x), so the interface slip is

    δ(x, t) = s γ(x, t),   γ = θ(x, t) − θ̄(t),

with θ the bending slope along the hole's axis and θ̄ its mean over the filled extent
(removing rigid-body rotation, which shears nothing). γ is the paper's ε_s; it does not
depend on the interface height. Each interface carries the limiting friction stress
μ P_v(y_i) over its chord b(y_i), so the friction force per unit length of hole is

    T = Σ_i w_i μ P_v(y_i) b(y_i)      (N/m),

and eq. (9) made an energy (force × slip, four slips per cycle for Coulomb friction):

    E_s = 4 T ∫ s |γ_a(x)| dx          (J per cycle).

A Jenkins (elastic–perfectly-plastic) regularisation with a stick length δ_y replaces
s|γ_a| by max(s|γ_a| − δ_y, 0); δ_y = 0 is pure Coulomb, the paper's assumption.
"""

import math

import jax.numpy as jnp
import numpy as np

from pdjax._smooth import smooth_abs, smooth_sign, softplus
from pdjax.bed.packing import Hole, ParticleBed, chord_width, fill_height, layer_interfaces, layer_spacing
from pdjax.bed.pressure import GRAVITY, vertical_pressure

#: Default smoothing of |slip| and of the stick threshold, m. Far below the ~1e-10 m slips
#: of the paper's beam (docs/MODEL.md), so it only removes the kink at zero slip.
SLIP_SMOOTHING = 1e-15


def shear_force_per_length(bed: ParticleBed, hole: Hole, acceleration=GRAVITY):
    """Limiting friction force per unit hole length summed over the layer interfaces, N/m.

    T = Σ_i w_i μ P_v(y_i) b(y_i), with P_v from eq. (7') under the bed-normal
    ``acceleration`` (m/s², g at rest) and w_i the interfaces' smooth weights.
    """
    y, weight = layer_interfaces(bed, hole)
    radius = hole.radius
    depth = 2.0 * radius - y
    surface_depth = 2.0 * radius - fill_height(bed.packing, radius)
    p = vertical_pressure(depth, surface_depth, radius, bed.bulk_density, bed.wall_friction,
                          bed.pressure_coefficient, acceleration)
    return jnp.sum(weight * bed.friction * p * chord_width(y, radius))


def fill_quadrature(hole: Hole, num: int = 64):
    """Gauss–Legendre nodes (m) and weights (m) over the hole's filled extent."""
    nodes, weights = np.polynomial.legendre.leggauss(num)
    half = 0.5 * hole.fill_length
    return hole.fill_start + half * (1.0 + jnp.asarray(nodes)), half * jnp.asarray(weights)


def relative_slope(slope, weights):
    """γ = θ − θ̄: slope samples minus their weighted mean over the filled extent."""
    mean = jnp.sum(slope * weights, axis=-1, keepdims=True) / jnp.sum(weights)
    return slope - mean


def shear_energy_per_cycle(bed: ParticleBed, hole: Hole, slope_amplitude, num: int = 64,
                           acceleration=GRAVITY, stick_length=0.0, smoothing=SLIP_SMOOTHING):
    """Energy dissipated per cycle of harmonic bending by inter-layer friction in one hole, J.

    **Arguments:** ``slope_amplitude`` a function x ↦ θ_a(x) (rad), the amplitude of the
    bending slope along the hole's axis (all points in phase, as in one mode);
    ``num`` quadrature points; ``acceleration`` for the pressure (m/s²); ``stick_length``
    δ_y (m) of the Jenkins element; ``smoothing`` (m) of |slip| and of the threshold.
    """
    x, w = fill_quadrature(hole, num)
    gamma = relative_slope(slope_amplitude(x), w)
    s = layer_spacing(bed.filling_ratio, 0.5 * bed.diameter)
    slip = smooth_abs(s * gamma, smoothing)
    excess = jnp.where(stick_length > 0, softplus(slip - stick_length, smoothing), slip)
    return 4.0 * shear_force_per_length(bed, hole, acceleration) * jnp.sum(w * excess)


def shear_traction(slip_rate, force_per_length, rate_smoothing):
    """Regularised Coulomb friction force per unit length opposing the slip rate, N/m.

    T·tanh(δ̇/v_ε): the time-domain law whose cycle energy tends to 4 T δ_a as v_ε → 0.
    """
    return -force_per_length * smooth_sign(slip_rate, rate_smoothing)


#: Exponent N of the stick–slip law (even, so z**N is smooth): Jenkins's sharp yield as N → ∞.
STICK_EXPONENT = 8


def stick_rate(z, slip_rate, stick_length, rate_smoothing):
    """Rate of the stick–slip element's state z = f/T (f the friction force, T its limit), 1/s.

    A rate-independent Bouc–Wen law, ż = (δ̇ − z^{N−1} max(zδ̇, 0))/δ_y: elastic with
    stiffness T/δ_y while |z| < 1 or unloading, sliding at f = ±T once loaded to it, so it
    is a smoothed Jenkins element (spring T/δ_y in series with the Coulomb slider) and pure
    Coulomb as δ_y → 0. ``slip_rate`` δ̇ (m/s), ``stick_length`` δ_y (m); max(·, 0) is a
    softplus over ``rate_smoothing`` (m/s), so the dissipation stays ≥ 0. Not stiff:
    |ż| ≲ |δ̇|/δ_y.
    """
    plastic = z ** (STICK_EXPONENT - 1) * softplus(z * slip_rate, rate_smoothing)
    return (slip_rate - plastic) / stick_length


def stick_dissipation(z, slip_rate, force_limit, rate_smoothing):
    """Power (W) dissipated by the stick–slip element: f δ̇ minus the rate of its stored
    energy T δ_y z²/2, i.e. T z^N softplus(zδ̇) ≥ 0 (``force_limit`` T, N)."""
    return force_limit * z**STICK_EXPONENT * softplus(z * slip_rate, rate_smoothing)


def loss_factor(energy_per_cycle, strain_energy):
    """Equivalent loss factor η = ΔE / (2π U_max); the modal damping ratio is ζ = η/2."""
    return energy_per_cycle / (2.0 * math.pi * strain_energy)
