"""Vertical granular pressure P_v in a horizontal circular hole (paper Section 4.1).

Depth ``h`` is measured down from the top of the hole (0 ≤ h ≤ 2R, as in the paper); the
bed's free surface is at depth ``h0`` (0 for a full hole). ``ℓ(h) = √(h(2R − h))`` is the
half-chord at depth h. The paper's eq. (6) in dimensionally consistent form, with the bulk
weight ρ_b·a (ρ_b = ψρ, a the acceleration pressing the bed down, g at rest) in place of
the bare density ρ, is

    dP_v/dh = ρ_b a − K_a μ_w P_v / ℓ(h),     P_v(h0) = 0.                    (6')

The paper's eq. (7) is not a solution of eq. (6) and subtracts a dimensionless
exponential from a density. Its dimensionally consistent reading, used by the shear model,
is Janssen's solution with the local half-chord as hydraulic length:

    P_v = (ρ_b a ℓ / (K_a μ_w)) · (1 − exp(−K_a μ_w (h − h0) / ℓ)).           (7')

See docs/MODEL.md, "Granular pressure", for the comparison of the three.
"""

import math

import jax.numpy as jnp

from pdjax._smooth import safe_sqrt

GRAVITY = 9.80665


def half_chord(depth, radius):
    """ℓ(h) = √(h(2R − h)), m."""
    return safe_sqrt(depth * (2.0 * radius - depth))


def vertical_pressure(depth, surface_depth, radius, bulk_density, wall_friction, pressure_coefficient,
                      acceleration=GRAVITY):
    """Vertical pressure P_v(h) from eq. (7'), the consistent form of the paper's eq. (7), Pa.

    Hydrostatic (ρ_b a (h − h0)) just below the free surface, saturating as wall friction
    carries the weight, and vanishing at the bottom h = 2R with the chord. Zero above the
    free surface. **Arguments:** depths in m, ``bulk_density`` ψρ in kg/m³, ``acceleration``
    in m/s².
    """
    k = pressure_coefficient * wall_friction
    ell = half_chord(depth, radius)
    below = jnp.maximum(depth - surface_depth, 0.0)
    x = k * below / jnp.maximum(ell, 1e-30 * radius)
    # (1 - e^{-x})/x written to stay finite for x -> 0 and x -> inf.
    x_safe = jnp.where(x > 1e-6, x, 1.0)
    ratio = jnp.where(x > 1e-6, -jnp.expm1(-x_safe) / x_safe, 1.0 - 0.5 * x)
    return bulk_density * acceleration * below * ratio


def _angle(depth, radius):
    """φ with depth h = R(1 − cos φ), as atan2(√(h(2R − h)), R − h): a finite derivative at the
    top and bottom of the hole (h = 0, 2R; acos(1 − h/R) has an infinite one), clipped to [0, π]."""
    h = jnp.clip(depth, 0.0, 2.0 * radius)
    return jnp.arctan2(half_chord(h, radius), radius - h)


def vertical_pressure_ode(depth, surface_depth, radius, bulk_density, wall_friction, pressure_coefficient,
                          acceleration=GRAVITY):
    """Exact solution of eq. (6') in closed form, Pa.

    With h = R(1 − cos φ), eq. (6') becomes the linear, non-singular
    dP/dφ = ρ_b a R sin φ − k P (k = K_a μ_w), whose solution from φ0 is
    P = ρ_b a R/(1 + k²) [(k sin φ − cos φ) − (k sin φ0 − cos φ0) e^{−k(φ − φ0)}].
    Unlike eq. (7') it does not vanish at the bottom: it peaks just above it and falls to
    P(2R) = ρ_b a R [1 + (cos φ0 − k sin φ0) e^{−k(π − φ0)}]/(1 + k²) > 0.
    """
    k = pressure_coefficient * wall_friction
    phi, phi0 = _angle(depth, radius), _angle(surface_depth, radius)
    dphi = jnp.maximum(phi - phi0, 0.0)
    phi = phi0 + dphi
    p = (k * jnp.sin(phi) - jnp.cos(phi)) - (k * jnp.sin(phi0) - jnp.cos(phi0)) * jnp.exp(-k * dphi)
    return bulk_density * acceleration * radius / (1.0 + k**2) * p


def integrate_pressure_ode(surface_depth, radius, bulk_density, wall_friction, pressure_coefficient,
                           acceleration=GRAVITY, num=65, rtol=1e-10, atol=1e-12):
    """Integrate eq. (6') numerically (diffrax, Tsit5) from the free surface to the bottom.

    The integration variable is the angle φ (h = R(1 − cos φ)), which removes eq. (6)'s
    singular coefficient at h = 0 and h = 2R. **Returns** ``(depth, pressure)``, ``num``
    points each, from h0 to 2R, in m and Pa.
    """
    import diffrax  # (here: a reference integration; importing diffrax costs ~0.1 s)

    k = pressure_coefficient * wall_friction
    phi0 = _angle(surface_depth, radius)
    phis = phi0 + (math.pi - phi0) * jnp.linspace(0.0, 1.0, num)
    weight = bulk_density * acceleration * radius

    def rhs(phi, p, args):
        return weight * jnp.sin(phi) - k * p

    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(rhs), diffrax.Tsit5(), phi0, math.pi, (math.pi - phi0) / num, jnp.zeros(()),
        saveat=diffrax.SaveAt(ts=phis), stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
        max_steps=4096,
    )
    return radius * (1.0 - jnp.cos(phis)), sol.ys


def vertical_pressure_paper(depth, radius, density, wall_friction, pressure_coefficient):
    """The paper's eq. (7) exactly as printed (full hole, h0 = 0), in the paper's mixed units.

    P_v = ℓ/(K_a μ_w) [ρ − exp(−h K_a μ_w/ℓ)] with ρ the bare density in kg/m³: the result
    has units kg/m², not Pa, and it is not a solution of eq. (6). Kept for comparison only.
    """
    k = pressure_coefficient * wall_friction
    ell = half_chord(depth, radius)
    x = depth * k / jnp.maximum(ell, 1e-30 * radius)
    return ell / k * (density - jnp.exp(-x))

