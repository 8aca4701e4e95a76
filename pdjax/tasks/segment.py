"""Reduced model of one hole segment whose wall is vibrated across the hole (issue 10).

The wall translates rigidly, z_w(t) = A sin ωt with A = Γg/ω² (Γ the peak wall
acceleration in g). This is the case the DEM reference in ``validation/dem/`` simulates
particle by particle; here the bed is the beam's own reduced model (docs/MODEL.md §4–5):

* **Impact.** The bed's equivalent spheres (``pdjax.bed.impact.equivalent_spheres``, the same
  function, count and defaults the beam uses) driven by the prescribed wall motion. Under
  uniform wall motion every sphere moves alike, so one sphere is integrated with diffrax
  in the wall's frame, m ü = F(u, u̇) − m g − m ẅ_w, F the bottom-minus-top contact force
  of ``pdjax.bed.impact.wall_contacts``, for ``cycles`` periods from its gravity-loaded contact,
  at rest in the lab frame when the wall starts (z_w = 0, ż_w = Aω, as in the DEM); energies
  are cumulative states (work of the wall F·ẇ_w, damping dissipation, elastic contact
  energy), so the ledger closes to integration accuracy. The dissipation
  per cycle is the mean over the last ``average_cycles`` periods (a chaotic bouncer has no
  single periodic orbit; the mean converges).
* **Shear.** Inter-layer shear is driven by the bending slope (eq. 9'); a rigid transverse
  translation has zero slope, so the shear model gives zero. It is computed through
  ``pdjax.bed.shear.shear_energy_per_cycle`` with a zero slope amplitude (the smoothing of |slip|
  leaves only a ~1e-15-relative residue), not assumed.

Per metre of hole: each of the ``count`` spheres stands for hole_length/count of hole.
"""

import math

import diffrax
import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from pdjax._validate import PdjaxInputError, check_range
from pdjax.bed.closure import closure_defaults
from pdjax.bed.impact import (
    CONTACT_SMOOTHING,
    damping_coefficient,
    equivalent_spheres,
    resting_contact,
    wall_contacts,
)
from pdjax.bed.material import STEEL, Material
from pdjax.bed.packing import Hole, ParticleBed, check_bed_in_hole, particle_mass
from pdjax.bed.pressure import GRAVITY
from pdjax.bed.shear import shear_energy_per_cycle
from pdjax.model.results import RESULTS, check, from_diffrax

#: Accepted excitation: frequency (Hz) and peak wall acceleration Γ (in g, lower end open).
FREQUENCY_RANGE = (1.0, 2.0e4)
GAMMA_RANGE = (0.0, 100.0)


class SegmentResponse(eqx.Module):
    """Energies of one equivalent sphere at the ends of each period (J, shape (cycles + 1,)):
    ``work`` of the wall, ``dissipated`` by contact damping, ``elastic`` contact energy,
    ``kinetic`` + ``potential`` (lab frame, gravity from the start), and ``force_accel``
    the running ∫F·ẅ_w dt (N·m/s)."""

    work: Float[Array, " c"]
    dissipated: Float[Array, " c"]
    elastic: Float[Array, " c"]
    kinetic: Float[Array, " c"]
    potential: Float[Array, " c"]
    force_accel: Float[Array, " c"]
    status: RESULTS

    def ledger_residual(self):
        """(work − stored − dissipated)/max|work| at each period end."""
        stored = self.kinetic + self.potential + self.elastic
        scale = jnp.maximum(jnp.max(jnp.abs(self.work)), 1e-300)
        return (self.work - stored - self.dissipated) / scale


@eqx.filter_jit
def _integrate(mass, gap, stiffness, damping, smoothing, amplitude, omega, gravity, cycles, rtol, atol,
               max_steps):
    """One sphere in the moving hole for ``cycles`` periods; energies sampled per period."""
    delta0 = resting_contact(mass, stiffness, 0.0, gravity)[0]
    period = 2.0 * math.pi / omega

    def forces(u, v):
        fb, eb, ft, et = wall_contacts(u, v, gap, stiffness, damping, smoothing)
        return fb - ft, (fb - eb) * (-v) + (ft - et) * v, eb * (-v) + et * v

    def rhs(t, y, args):
        u, v = y[0], y[1]
        wall_v = amplitude * omega * jnp.cos(omega * t)
        wall_a = -amplitude * omega**2 * jnp.sin(omega * t)
        f, dissipation, elastic = forces(u, v)
        return jnp.stack([v, f / mass - gravity - wall_a, f * wall_v, dissipation, elastic, f * wall_a])

    y0 = jnp.stack([-delta0, -amplitude * omega + 0.0 * delta0, 0.0 * delta0, 0.0 * delta0, 0.0 * delta0, 0.0 * delta0])
    ts = jnp.arange(cycles + 1) * period

    def observe(t, y, args):
        u, v = y[0], y[1]
        z = u + amplitude * jnp.sin(omega * t)
        zd = v + amplitude * omega * jnp.cos(omega * t)
        return jnp.stack([y[2], y[3], y[4], 0.5 * mass * zd**2, mass * gravity * (z + delta0), y[5]])

    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(rhs), diffrax.Tsit5(), 0.0, ts[-1], 0.01 * period, y0,
        saveat=diffrax.SaveAt(ts=ts, fn=observe),
        stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol, dtmax=0.02 * period),
        max_steps=max_steps, throw=False)
    ys = sol.ys
    status = from_diffrax(sol.result)
    return SegmentResponse(ys[:, 0], ys[:, 1], ys[:, 2], ys[:, 3], ys[:, 4], ys[:, 5], status)


def segment_response(bed: ParticleBed, frequency, gamma, hole_diameter=6e-3, wall: Material = STEEL,
                     count: int = 5, hole_length=0.5, restitution=None, contact_modulus=None, cycles: int = 120,
                     rtol=1e-8, atol=1e-16, max_steps: int = 400_000, smoothing=CONTACT_SMOOTHING,
                     gravity=GRAVITY):
    """Integrate one equivalent sphere of ``bed`` in a hole vibrated at ``frequency`` (Hz),
    peak acceleration ``gamma`` g. Defaults as ``pdjax.model.simulate.modal_system`` and the beam
    (5 spheres per 0.5 m hole; ``restitution`` and ``contact_modulus`` left ``None`` take the
    shipped calibration, ``closure_defaults``). **Returns**
    ``(spheres, response, amplitude)``: the ``EquivalentSpheres``, a ``SegmentResponse``
    and the wall amplitude A (m)."""
    frequency = check_range(frequency, "frequency", *FREQUENCY_RANGE, unit="Hz")
    gamma = check_range(gamma, "gamma (peak wall acceleration / g)", *GAMMA_RANGE, lo_open=True)
    hole = Hole(hole_diameter, hole_length)
    check_bed_in_hole(bed, hole)
    restitution, contact_modulus, _ = closure_defaults(restitution, contact_modulus, 1.0)
    spheres = equivalent_spheres(bed, hole, wall, count, restitution, contact_modulus, smoothing)
    omega = 2.0 * math.pi * frequency
    amplitude = gamma * gravity / omega**2
    damping = damping_coefficient(spheres.restitution) * jnp.sqrt(spheres.mass * spheres.stiffness)
    response = _integrate(spheres.mass, spheres.gap, spheres.stiffness, damping, spheres.smoothing, amplitude,
                          omega, jnp.asarray(gravity, jnp.float64), int(cycles), jnp.asarray(rtol),
                          jnp.asarray(atol), int(max_steps))
    return spheres, response, amplitude


def segment_dissipation(bed: ParticleBed, frequency, gamma, hole_diameter=6e-3, wall: Material = STEEL,
                        count: int = 5, hole_length=0.5, restitution=None, contact_modulus=None,
                        cycles: int = 120, average_cycles: int = 60, **solver):
    """Energy dissipated per cycle per metre of hole, split into mechanisms, J/m.

    **Arguments:** ``bed`` (material, particle size, packing Θ); ``frequency`` f (Hz) and
    ``gamma`` Γ = A(2πf)²/g of the wall's motion z_w = A sin 2πft; hole diameter (m) and
    wall material; the equivalent-sphere parameters ``count``, ``hole_length`` (m),
    ``restitution``, ``contact_modulus`` (Pa; default: the shipped calibration); ``cycles``
    simulated, the last ``average_cycles`` averaged. **Returns** a dict (floats):
    ``dissipation_per_cycle_per_m`` and ``mechanisms`` {``impact``, ``shear``} (J/m),
    ``impact_stderr`` (J/m, scatter of the per-cycle values), ``effective_mass_per_m``
    (wall force in phase with the wall's acceleration over its amplitude, kg/m),
    ``bed_mass_per_m`` (kg/m), ``amplitude_m``, ``ledger_residual``.
    """
    if not 2 <= average_cycles < cycles:
        raise PdjaxInputError(f"average_cycles = {average_cycles} must be in [2, cycles = {cycles})")
    spheres, r, amplitude = segment_response(bed, frequency, gamma, hole_diameter, wall, count, hole_length,
                                             restitution, contact_modulus, cycles, **solver)
    check(r, r.status, RuntimeError, f" (segment of {cycles} cycles)")
    per_m = count / hole_length
    per_cycle = jnp.diff(r.dissipated)[-average_cycles:] * per_m
    hole = Hole(hole_diameter, hole_length)
    omega = 2.0 * math.pi * float(frequency)
    accel_sq = 0.5 * (amplitude * omega**2) ** 2 * average_cycles * 2.0 * math.pi / omega  # ∫ ẅ_w² dt
    force_accel = (r.force_accel[-1] - r.force_accel[-1 - average_cycles]) * per_m
    shear = shear_energy_per_cycle(bed, hole, lambda x: 0.0 * x) / hole_length
    impact = float(jnp.mean(per_cycle))
    return {
        "dissipation_per_cycle_per_m": impact + float(shear),
        "mechanisms": {"impact": impact, "shear": float(shear)},
        "impact_stderr": float(jnp.std(per_cycle, ddof=1) / math.sqrt(average_cycles)),
        "effective_mass_per_m": float(force_accel / accel_sq) if amplitude > 0 else float("nan"),
        "bed_mass_per_m": float(particle_mass(bed, hole) / hole_length),
        "amplitude_m": float(amplitude),
        "sphere_gap_m": float(spheres.gap),
        "ledger_residual": float(jnp.max(jnp.abs(r.ledger_residual()))),
    }
