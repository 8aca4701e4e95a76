"""Packing of particles in a horizontal circular hole (paper Section 3.3, eqs. 1–5).

Coordinates across a hole of radius R: ``y`` is the height above the hole's bottom line
(0 ≤ y ≤ 2R); the bed fills the circular segment 0 ≤ y ≤ H, with H the fill height.
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from pdjax._smooth import safe_sqrt, smoothstep
from pdjax._validate import check_range, concrete, error_if, warn_if
from pdjax.bed.material import DIAMETER_RANGE, PRESSURE_COEFFICIENT, WALL_FRICTION, Material, internal_friction

#: Filling ratios of the two regular layer packings (Fig. 4) and after settling (Section 3.3).
PSI_MIN = math.pi / 6.0  # 0.5236, simple cubic layers, s = 2r
PSI_MAX = math.pi / (3.0 * math.sqrt(2.0))  # 0.7405, close-packed layers, s = (2√6/3) r
PSI_SETTLED = 0.625
#: Accepted ψ: from the simple-cubic value to the paper's printed maximum 0.7406.
PSI_RANGE = (PSI_MIN, 0.7406)
S_MAX = 2.0  # layer spacing / particle radius at PSI_MIN
S_MIN = 2.0 * math.sqrt(6.0) / 3.0  # 1.633 at PSI_MAX


class Hole(eqx.Module):
    """A longitudinal circular hole through a structure, and the part of it that is filled.

    **Fields** (m): ``diameter``; ``length`` of the hole; ``fill_start``, ``fill_end``
    the filled extent along the hole's axis, 0 ≤ start < end ≤ length (default: all of
    it); ``offset`` the height of the hole's axis above the section's mid-plane and
    ``lateral`` its sideways position from the section's centre line.
    """

    diameter: Float[Array, ""]
    length: Float[Array, ""]
    fill_start: Float[Array, ""]
    fill_end: Float[Array, ""]
    offset: Float[Array, ""]
    lateral: Float[Array, ""]

    def __init__(self, diameter, length, fill_start=0.0, fill_end=None, offset=0.0, lateral=0.0):
        self.diameter = check_range(diameter, "hole diameter", 0.0, lo_open=True, unit="m")
        self.length = check_range(length, "hole length", 0.0, lo_open=True, unit="m")
        fill_end = self.length if fill_end is None else fill_end
        self.fill_start = check_range(fill_start, "fill_start", 0.0, unit="m")
        self.fill_end = check_range(fill_end, "fill_end", 0.0, unit="m")
        check_range(self.fill_end - self.fill_start, "fill extent (fill_end - fill_start)", 0.0,
                    lo_open=True, unit="m")
        length = concrete(self.length)
        if length is not None and length.ndim == 0:  # concrete: name the value the user gave
            check_range(self.fill_end, "fill_end", 0.0, float(length), unit="m")
        else:
            check_range(self.length - self.fill_end, "hole length - fill_end", 0.0, unit="m")
        self.offset = jnp.asarray(offset, jnp.float64)
        self.lateral = jnp.asarray(lateral, jnp.float64)

    @property
    def radius(self):
        return 0.5 * self.diameter

    @property
    def fill_length(self):
        return self.fill_end - self.fill_start


class ParticleBed(eqx.Module):
    """The particles in one hole: material, size, packing and internal friction.

    **Fields:** ``material``; ``diameter`` φ (m, 0.05–1 mm); ``packing`` Θ = V_t/V_c
    (eq. 1, in (0, 1]); ``filling_ratio`` ψ = m/(ρV_t) (eq. 2, in [0.5236, 0.7406],
    default 0.625); ``friction`` μ (default: ``internal_friction(material, diameter)``);
    ``wall_friction`` μ_w (default 0.3); ``pressure_coefficient`` K_a (default 0.7).
    ``max_layers`` (static) bounds the number of layers so array shapes stay fixed.
    """

    material: Material
    diameter: Float[Array, ""]
    packing: Float[Array, ""]
    filling_ratio: Float[Array, ""]
    friction: Float[Array, ""]
    wall_friction: Float[Array, ""]
    pressure_coefficient: Float[Array, ""]
    max_layers: int = eqx.field(static=True, default=256)

    def __init__(self, material, diameter, packing=1.0, filling_ratio=PSI_SETTLED, friction=None,
                 wall_friction=WALL_FRICTION, pressure_coefficient=PRESSURE_COEFFICIENT, max_layers=256):
        self.material = material
        self.diameter = check_range(diameter, "particle diameter", *DIAMETER_RANGE, unit="m")
        self.packing = check_range(packing, "packing ratio Theta", 0.0, 1.0, lo_open=True)
        self.filling_ratio = check_range(filling_ratio, "filling ratio psi", *PSI_RANGE)
        self.friction = (internal_friction(material, self.diameter) if friction is None
                         else check_range(friction, "internal friction mu", 0.0, lo_open=True))
        self.wall_friction = check_range(wall_friction, "wall friction mu_w", 0.0, lo_open=True)
        self.pressure_coefficient = check_range(pressure_coefficient, "pressure coefficient K_a", 0.0,
                                                lo_open=True)
        self.max_layers = int(max_layers)

    @property
    def bulk_density(self):
        """ψρ, the mass per unit filled volume, kg/m³."""
        return self.filling_ratio * self.material.density


def check_bed_in_hole(bed: ParticleBed, hole: Hole):
    """Raise if the particles cannot fit the hole; warn above a fifth of its diameter."""
    check_range(hole.diameter - bed.diameter, "hole diameter - particle diameter", 0.0, lo_open=True, unit="m")
    warn_if(bed.diameter > hole.diameter / 5.0,
            "particle diameter exceeds a fifth of the hole diameter: outside the paper's validity range "
            "(Section 3.1); the layered-bed model may be inaccurate")
    layers = fill_height(bed.packing, hole.radius) / layer_spacing(bed.filling_ratio, 0.5 * bed.diameter)
    if concrete(layers) is not None:  # eagerly here; under jit layer_heights checks it at run time
        check_range(layers, "layers in the bed (fill height / layer spacing)", 0.0, bed.max_layers,
                    unit="(build the ParticleBed with a larger max_layers)")


def layer_spacing(filling_ratio, particle_radius):
    """Distance s between adjacent layers, linear in ψ between the two regular packings.

    Eq. (3) solved exactly: s = r [S_MAX + (ψ - ψ_min)(S_MIN - S_MAX)/(ψ_max - ψ_min)],
    i.e. eq. (4) s ≈ (2.886 - 1.691ψ) r and eq. (5) s ≈ 1.83 r at ψ = 0.625. Metres.
    """
    psi = check_range(filling_ratio, "filling ratio psi", *PSI_RANGE)
    slope = (S_MIN - S_MAX) / (PSI_MAX - PSI_MIN)
    return particle_radius * (S_MAX + (psi - PSI_MIN) * slope)


def segment_fraction(height, radius):
    """Fraction Θ of a circle of ``radius`` filled up to ``height`` above its bottom."""
    c = jnp.clip(1.0 - height / radius, -1.0, 1.0)
    alpha = 2.0 * jnp.arccos(c)
    return (alpha - jnp.sin(alpha)) / (2.0 * math.pi)


def chord_width(height, radius):
    """Width b(y) = 2√(y(2R − y)) of the horizontal chord at height y above the bottom, m."""
    return 2.0 * safe_sqrt(height * (2.0 * radius - height))


def _segment_angle(packing):
    """Central angle α ∈ [0, 2π] with (α − sin α)/(2π) = Θ, by bisection (monotone, exact)."""
    target = 2.0 * math.pi * packing

    def body(_, bounds):
        lo, hi = bounds
        mid = 0.5 * (lo + hi)
        below = mid - jnp.sin(mid) < target
        return jnp.where(below, mid, lo), jnp.where(below, hi, mid)

    lo, hi = jax.lax.fori_loop(0, 60, body, (jnp.zeros_like(target), jnp.full_like(target, 2.0 * math.pi)))
    return 0.5 * (lo + hi)


#: Packing deficit 1 − Θ within which the geometry is regularised (``wetted_angle``).
ARC_SMOOTHING = 1e-3


def _deficit_terms(u):
    """s² = (u/ε)², e = exp(−s²) and q = (1 − e)/s² (→ 1 as u → 0) of the regularised deficit
    g(u) = u(1 − e) = u s² q: g ≈ u³/ε² near full packing, g = u (to rounding) above 27ε."""
    x = (u / ARC_SMOOTHING) ** 2
    tiny = x < 1e-8
    q = jnp.where(tiny, 1.0 - 0.5 * x, -jnp.expm1(-jnp.where(tiny, 1.0, x)) / jnp.where(tiny, 1.0, x))
    return x, jnp.exp(-x), q


@jax.custom_jvp
def _wetted_angle(packing):
    # above half full, the dry arc β = 2π − α solves the same equation at the regularised deficit;
    # bisected as β, a small β keeps its relative precision
    u = 1.0 - packing
    x, _, q = _deficit_terms(u)
    upper = packing > 0.5
    angle = _segment_angle(jnp.where(upper, u * x * q, packing))
    return jnp.where(upper, 2.0 * math.pi - angle, angle)


@_wetted_angle.defjvp
def _wetted_angle_jvp(primals, tangents):
    (packing,), (d_packing,) = primals, tangents
    alpha = _wetted_angle(packing)
    x, e, q = _deficit_terms(1.0 - packing)
    # dα/dΘ = 2π g'/(1 − cos β), g' = s²(q + 2e) (g' = 1 at and below half full, β = α there);
    # for small β, 1 − cos β → β²/2 and β → (12πg)^{1/3}, so dα/dΘ → 4π g'/(12πg)^{2/3}
    # = 4π ε^{-2/3}(q + 2e)/(q^{2/3}(12π)^{2/3}): (12π)^{1/3} ε^{-2/3} at Θ = 1
    upper = packing > 0.5
    beta = jnp.where(upper, 2.0 * math.pi - alpha, alpha)
    small = upper & (beta < 1e-3)
    g_prime = jnp.where(upper, x * (q + 2.0 * e), 1.0)
    exact = math.pi * g_prime / jnp.sin(0.5 * jnp.where(small, 1.0, beta)) ** 2
    limit = (4.0 * math.pi * ARC_SMOOTHING ** (-2.0 / 3.0) * (q + 2.0 * e) / q ** (2.0 / 3.0)
             / (12.0 * math.pi) ** (2.0 / 3.0))
    return alpha, jnp.where(small, limit, exact) * d_packing


def wetted_angle(packing):
    """Central angle α of the wall arc the bed wets at packing Θ (rad): (α − sin α)/2π = Θ.

    The exact arc has dα/dΘ ∝ (1 − Θ)^{-2/3}, infinite at full packing (and so the fill
    height's, ∝ (1 − Θ)^{-1/3}). Within about ``ARC_SMOOTHING`` = ε of full the packing
    deficit u = 1 − Θ is taken as u(1 − exp(−u²/ε²)) (≈ u³/ε²), so the arc is 2π at Θ = 1
    with a finite slope, (12π)^{1/3} ε^{-2/3} ≈ 335 rad per unit Θ, and is the exact one, to
    rounding, below Θ = 1 − 27ε = 0.973 (docs/MODEL.md §2). Differentiable (implicit
    derivative, ``jax.custom_jvp``)."""
    packing = check_range(packing, "packing ratio Theta", 0.0, 1.0, lo_open=True)
    return _wetted_angle(jnp.asarray(packing, jnp.float64))


def _fill_height(packing, radius):
    return radius * (1.0 - jnp.cos(0.5 * _wetted_angle(packing)))


def fill_height(packing, radius):
    """Fill height H of a horizontal circular hole of ``radius`` (m) at packing ratio Θ.

    Inverts the circular-segment area Θ = (α − sin α)/2π, H = R(1 − cos(α/2)), exactly
    (bisection to machine precision) with an implicit-function derivative, dH/dΘ = πR²/b(H);
    within ``ARC_SMOOTHING`` of full packing, at the regularised deficit of ``wetted_angle``
    (so dH/dΘ is finite, 0 at Θ = 1). Metres.
    """
    packing = check_range(packing, "packing ratio Theta", 0.0, 1.0, lo_open=True)
    packing, radius = jnp.broadcast_arrays(packing, jnp.asarray(radius, jnp.float64))
    return _fill_height(packing, radius)


def layer_interfaces(bed: ParticleBed, hole: Hole):
    """Heights and weights of the interfaces between adjacent particle layers.

    Layers of thickness s are stacked from the hole's bottom; interface i sits at
    y_i = i·s (i = 1 … max_layers). Its weight is 1 when a full layer lies above it and
    falls smoothly (C¹ smoothstep) to 0 as the free surface H comes down to y_i, so the
    number of active interfaces, ≈ H/s − 1, is a continuous function of the design.

    **Returns** ``(y, weight)``, each of shape (max_layers,): heights in m and weights in [0, 1].
    """
    s = layer_spacing(bed.filling_ratio, 0.5 * bed.diameter)
    height = fill_height(bed.packing, hole.radius)
    height = error_if(height, height / s > bed.max_layers,
                      "the bed has more layers than max_layers: build the ParticleBed with a larger "
                      "max_layers")
    index = jnp.arange(1, bed.max_layers + 1, dtype=jnp.float64)
    y = index * s
    weight = smoothstep((height - y) / s)
    return jnp.minimum(y, 2.0 * hole.radius), weight


def layer_count(bed: ParticleBed, hole: Hole):
    """Number M of whole particle layers in the bed, floor(H/s) (an integer; not differentiable)."""
    s = layer_spacing(bed.filling_ratio, 0.5 * bed.diameter)
    return jnp.floor(fill_height(bed.packing, hole.radius) / s).astype(int)


def particle_mass(bed: ParticleBed, hole: Hole):
    """Mass of particles in the hole's filled extent: m = ψ ρ Θ π R² (fill length), kg (eq. 2)."""
    return bed.bulk_density * bed.packing * math.pi * hole.radius**2 * hole.fill_length


def crossing_volume(radius):
    """Volume shared by two full-length holes of equal radius crossing at right angles
    at the same depth (Steinmetz solid, 16R³/3), m³: counted once in a crossed layout."""
    return 16.0 / 3.0 * radius**3
