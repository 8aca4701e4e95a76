"""Sphere–wall impacts: smoothed Hertz contact with restitution-consistent damping, and the
paper's equivalent row of larger spheres (Section 5, Fig. 10).

Contact law (docs/MODEL.md, "Impacts"), for penetration δ and its rate δ̇:

    F = max(k δ̃^{3/2} + α(e) √(m k) g δ̃^{1/4} δ̇, 0),     δ̃ = softplus_w(δ),

with k = (4/3) E* √R* the Hertz stiffness. This is Tsuji's non-linear damping: by scaling,
the restitution coefficient it produces depends on α alone, never on the impact velocity,
so α(e) is tabulated once from the dimensionless impact X'' = −max(X^{3/2} + α X^{1/4} X', 0)
and inverted. δ̃ is C∞ and within w·log 2 of max(δ, 0); w is the documented smoothing length;
g = δ̃/(δ̃ + w) keeps the damping term from acting ahead of contact (``contact_law``).
"""


import functools
import json
import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from pdjax._smooth import safe_pow, softplus
from pdjax._validate import check_range
from pdjax.bed.material import Material
from pdjax.bed.packing import Hole, ParticleBed, fill_height, particle_mass, wetted_angle

#: Default contact smoothing length, m: well below the ~1e-8 m vibration amplitudes and
#: Hertz penetrations of the paper's beam (docs/MODEL.md).
CONTACT_SMOOTHING = 1e-11


@functools.cache
def restitution_table(num=80):
    """e(α) for the dimensionless Tsuji impact at ``num`` values of α: 0, then log-spaced
    1e-3–3. The default table is read from ``pdjax/data/restitution.json`` (written by
    ``integrate_restitution``, which a test reruns), others integrated."""
    if num == 80:
        from importlib import resources

        table = json.loads(resources.files("pdjax").joinpath("data/restitution.json").read_text())
        return np.asarray(table["alpha"]), np.asarray(table["restitution"])
    return integrate_restitution(num)


def integrate_restitution(num=80):
    """e(α) for the dimensionless Tsuji impact x'' = −max(x^{3/2} + α x^{1/4} x', 0) from
    x = 0, x' = 1: the rebound speed, by RK4 (numpy; ~1 s)."""
    alpha = np.concatenate([[0.0], np.geomspace(1e-3, 3.0, num - 1)])
    dt = 2e-4
    x = np.zeros_like(alpha)
    v = np.ones_like(alpha)
    e = np.full_like(alpha, np.nan)

    def acc(x, v):
        xp = np.maximum(x, 0.0)
        return -np.maximum(xp**1.5 + alpha * xp**0.25 * v, 0.0)

    for _ in range(int(20.0 / dt)):
        k1x, k1v = v, acc(x, v)
        k2x, k2v = v + 0.5 * dt * k1v, acc(x + 0.5 * dt * k1x, v + 0.5 * dt * k1v)
        k3x, k3v = v + 0.5 * dt * k2v, acc(x + 0.5 * dt * k2x, v + 0.5 * dt * k2v)
        k4x, k4v = v + dt * k3v, acc(x + dt * k3x, v + dt * k3v)
        x_new = x + dt / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
        v_new = v + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        left = np.isnan(e) & (x_new < 0.0) & (x > 0.0)
        e = np.where(left, -v_new, e)  # out of contact the velocity is constant
        x, v = x_new, v_new
        if not np.isnan(e).any():
            break
    e[0] = 1.0  # α = 0 is exactly elastic; the integrator's 1e-12 error is not physics
    return alpha, e


def damping_coefficient(restitution):
    """Tsuji damping factor α(e) giving restitution e (dimensionless), e ∈ [e_min, 1]."""
    alpha, table = restitution_table()
    e = check_range(restitution, "restitution e", float(table.min()), 1.0)
    # e decreases with α; interpolate on the increasing reversed table.
    return jnp.interp(e, jnp.asarray(table[::-1]), jnp.asarray(alpha[::-1]))


def effective_modulus(a: Material, b: Material):
    """Hertz contact modulus E* = 1/((1 − ν_a²)/E_a + (1 − ν_b²)/E_b), Pa."""
    return 1.0 / (1.0 / a.contact_modulus + 1.0 / b.contact_modulus)


def hertz_stiffness(modulus, radius):
    """k = (4/3) E* √R* for a sphere of ``radius`` R* (m) on a flat, N/m^1.5."""
    return 4.0 / 3.0 * modulus * jnp.sqrt(radius)


def contact_law(penetration, rate, stiffness, damping, smoothing=CONTACT_SMOOTHING):
    """Total and elastic contact force, N: the one implementation every contact uses.

    total = max(k δ̃^{3/2} + c g(δ̃) δ̃^{1/4} δ̇, 0), elastic = k δ̃^{3/2}, with
    δ̃ = softplus_w(δ) and c = α√(mk) (``damping``, N·s/m^{5/4}). The gate
    g = δ̃/(δ̃ + w) makes the damping term vanish as e^{5δ/4w} ahead of contact (the bare
    δ̃^{1/4} would decay only as e^{δ/4w} and brake an approaching sphere before it
    touches); for δ ≫ w, g = 1 − O(w/δ).
    """
    d = softplus(penetration, smoothing)
    root = safe_pow(d, 0.25)  # δ̃^{1/4}; δ̃ underflows to 0 far from contact
    elastic = stiffness * d * root * root
    total = jnp.maximum(elastic + damping * d / (d + smoothing) * root * rate, 0.0)
    return total, elastic


def hertz_force(penetration, stiffness, smoothing=CONTACT_SMOOTHING):
    """Elastic Hertz force k δ̃^{3/2} on the smoothed penetration δ̃ = softplus_w(δ), N."""
    return contact_law(penetration, 0.0, stiffness, 0.0, smoothing)[1]


def damped_contact_force(penetration, rate, stiffness, mass, alpha, smoothing=CONTACT_SMOOTHING):
    """Compressive Tsuji contact force with damping factor ``alpha``, N (≥ 0)."""
    return contact_law(penetration, rate, stiffness, alpha * jnp.sqrt(mass * stiffness), smoothing)[0]


def contact_force(penetration, rate, stiffness, mass, restitution, smoothing=CONTACT_SMOOTHING):
    """Compressive contact force, N (≥ 0), from penetration (m) and its rate (m/s).

    ``mass`` is the impacting mass (kg), ``restitution`` the coefficient e it reproduces.
    """
    return damped_contact_force(penetration, rate, stiffness, mass, damping_coefficient(restitution), smoothing)


def resting_contact(mass, stiffness, alpha, gravity):
    """A sphere resting on its Hertz contact under its weight, linearised for small motion.

    **Returns** ``(penetration, stiffness, damping)``: δ₀ = (mg/k)^{2/3} (m), the tangent
    stiffness 1.5 k δ₀^{1/2} (N/m) and the Tsuji damping α√(mk) δ₀^{1/4} (N·s/m).
    """
    penetration = (mass * gravity / stiffness) ** (2.0 / 3.0)
    return (penetration, 1.5 * stiffness * jnp.sqrt(penetration),
            alpha * jnp.sqrt(mass * stiffness) * penetration**0.25)


class EquivalentSpheres(eqx.Module):
    """The paper's single row of larger spheres standing in for one hole's bed (Fig. 10).

    ``count`` spheres of equal ``mass`` (total = the bed's particle mass) and ``diameter``
    equal to the bed's fill height H, resting on the hole's bottom line at ``positions``
    (centres of equal parts of the filled extent, m), with a vertical ``gap`` 2R − H to the
    top of the hole (zero at full packing). They move across the hole only and meet the
    wall with ``stiffness`` (the n particle–wall Hertz contacts each sphere stands for, in
    parallel: ``wall_contact_count``) and ``restitution``.
    """

    positions: Float[Array, " n"]
    mass: Float[Array, ""]
    diameter: Float[Array, ""]
    gap: Float[Array, ""]
    stiffness: Float[Array, ""]
    restitution: Float[Array, ""]
    smoothing: Float[Array, ""]

    def wall_force(self, relative_position, relative_velocity):
        """Force on each sphere from the hole wall, N (upwards positive).

        ``relative_position`` u = sphere height minus the wall's (m), 0 when resting on the
        bottom without load; contacts: bottom at u < 0, top at u > gap.
        """
        c = damping_coefficient(self.restitution) * jnp.sqrt(self.mass * self.stiffness)
        bottom, _, top, _ = wall_contacts(relative_position, relative_velocity, self.gap, self.stiffness, c,
                                          self.smoothing)
        return bottom - top


def wall_contacts(u, v, gap, stiffness, damping, smoothing):
    """Bottom and top contact forces (total and elastic parts, N) for spheres at height u
    (m) above the resting position, moving at v (m/s), in a hole with vertical ``gap``."""
    total_b, elastic_b = contact_law(-u, -v, stiffness, damping, smoothing)
    total_t, elastic_t = contact_law(u - gap, v, stiffness, damping, smoothing)
    return total_b, elastic_b, total_t, elastic_t


def wall_contact_count(bed: ParticleBed, hole: Hole, count: int):
    """Particle–wall contacts carried by one of ``count`` equivalent spheres (dimensionless).

    The bed wets the arc R·α of the wall (α the filled segment's central angle,
    ``packing.wetted_angle``: finite slope at full packing) over
    ``fill_length``/count; particles of diameter d cover that area at the bed's solid
    fraction ψ: n = ψ R α ℓ / (count π d²/4). With each contact Hertzian (k_c ∝ E*√d) the
    sphere's stiffness n k_c scales as d^{-3/2} (docs/MODEL.md, "Bed contact stiffness").
    """
    area = hole.radius * wetted_angle(bed.packing) * hole.fill_length / count
    return bed.filling_ratio * area / (0.25 * math.pi * bed.diameter**2)


def equivalent_spheres(bed: ParticleBed, hole: Hole, wall: Material, count: int = 5, restitution=0.6,
                       modulus=None, smoothing=CONTACT_SMOOTHING):
    """Build the equivalent spheres of ``bed`` in ``hole`` against a ``wall`` material.

    **Arguments:** ``count`` spheres per hole (static); ``restitution`` e; ``modulus`` the
    modulus E* of the particle–wall contacts in Pa (default: Hertz value of the particle
    and wall materials; the calibrated bed is far softer, see docs/MODEL.md); ``smoothing``
    w in m.
    """
    height = fill_height(bed.packing, hole.radius)
    modulus = effective_modulus(bed.material, wall) if modulus is None else check_range(
        modulus, "contact modulus", 0.0, lo_open=True, unit="Pa")
    centres = (jnp.arange(count) + 0.5) / count
    contacts = wall_contact_count(bed, hole, count)
    return EquivalentSpheres(
        positions=hole.fill_start + hole.fill_length * centres,
        mass=particle_mass(bed, hole) / count,
        diameter=height,
        gap=2.0 * hole.radius - height,
        stiffness=contacts * hertz_stiffness(modulus, 0.5 * bed.diameter),
        restitution=check_range(restitution, "restitution e", float(restitution_table()[1].min()), 1.0),
        smoothing=check_range(smoothing, "contact smoothing", 0.0, lo_open=True, unit="m"),
    )


