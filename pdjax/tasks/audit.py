"""Magnitude audit: what each mechanism contributes to the paper's beam's modal damping.

A frequency-domain estimate at the experiment's response level (docs/MODEL.md, "Magnitude
audit"), one mode at a time:

* response level: band-limited white force (``force_rms`` N over 0–``band_hz``) at the
  excitation point; the modal RMS displacement of a lightly damped mode is
  σ_q² = S_F φ(x_e)² π f/(4 ζ ω⁴) with S_F = F²/band and ζ the measured damping;
  the harmonic amplitude used is √2 σ_q;
* shear friction: eq. (9) made an energy (``shear_energy_per_cycle``), ζ = ΔE/(4πU);
* equivalent spheres: each sphere resting on its Hertz contact (preloaded by gravity) is a
  linear absorber with stiffness k_lin = 1.5 k δ₀^{1/2} and Tsuji damping; its dynamic mass
  m(k + iωc)/(k − mω² + iωc) adds ζ = Σ_j Im(m_dyn,j) φ(a_j)²/2 to a mass-normalised mode.
"""

import math

import jax.numpy as jnp

from pdjax.bed.impact import damping_coefficient, equivalent_spheres, resting_contact
from pdjax.bed.packing import ParticleBed, particle_mass
from pdjax.bed.pressure import GRAVITY
from pdjax.bed.shear import loss_factor, shear_energy_per_cycle
from pdjax.structures.beam import Beam, free_free_shapes


def modal_amplitude(frequency_hz, shape_at_force, zeta, force_rms=10.0, band_hz=6400.0):
    """Harmonic-equivalent modal amplitude √2 σ_q under band-limited white force (m·√kg)."""
    omega = 2.0 * math.pi * frequency_hz
    psd = force_rms**2 / band_hz
    variance = psd * shape_at_force**2 * math.pi * frequency_hz / (4.0 * zeta * omega**4)
    return jnp.sqrt(2.0 * variance)


def audit(beam: Beam, bed: ParticleBed, zeta_measured, excitation_x=0.01, modes=5, spheres_per_hole=5,
          restitution=0.6, contact_modulus=None, pressure_acceleration=GRAVITY, force_rms=10.0):
    """Per-mode damping ratios of each mechanism for ``bed`` in every hole of ``beam``.

    **Returns** a dict of arrays (one entry per mode): ``frequency_hz``, ``amplitude``
    (modal, m·√kg), ``tip_acceleration_g``, ``zeta_shear``, ``zeta_spheres``,
    ``sphere_frequency_hz`` (the linearised sphere–wall resonance).
    """
    holes = beam.section.holes
    length = beam.length
    added = sum(particle_mass(bed, h) for h in holes) / length
    mu = beam.mass_per_length + added
    norm = 1.0 / jnp.sqrt(mu * length)
    freq = beam.bending_frequencies(modes, added)
    phi_e = free_free_shapes(jnp.asarray(excitation_x), length, modes)[0] * norm
    amp = modal_amplitude(freq, phi_e, jnp.asarray(zeta_measured), force_rms)
    omega = 2.0 * math.pi * freq

    zeta_shear = []
    for k in range(modes):
        def slope(x, k=k):
            return amp[k] * free_free_shapes(x, length, modes)[1][k] * norm

        energy = sum(shear_energy_per_cycle(bed, h, slope, acceleration=pressure_acceleration) for h in holes)
        zeta_shear.append(0.5 * loss_factor(energy, 0.5 * omega[k] ** 2 * amp[k] ** 2))

    zeta_spheres = jnp.zeros(modes)
    for h in holes:
        sp = equivalent_spheres(bed, h, beam.material, spheres_per_hole, restitution, contact_modulus)
        _, k_lin, c = resting_contact(sp.mass, sp.stiffness, damping_coefficient(sp.restitution), GRAVITY)
        w = omega[:, None]
        m_dyn = sp.mass * (k_lin + 1j * w * c) / (k_lin - sp.mass * w**2 + 1j * w * c)
        phi_j = free_free_shapes(sp.positions, length, modes)[0] * norm
        # Im(m_dyn) < 0 for a dissipative absorber under the e^{iωt} convention.
        zeta_spheres = zeta_spheres - 0.5 * jnp.sum(jnp.imag(m_dyn) * phi_j**2, axis=1)
        f_sphere = jnp.sqrt(k_lin / sp.mass) / (2.0 * math.pi)
    tip = omega**2 * amp * 2.0 * norm / GRAVITY
    return {
        "frequency_hz": freq,
        "amplitude": amp,
        "tip_acceleration_g": tip,
        "zeta_shear": jnp.stack(zeta_shear),
        "zeta_spheres": zeta_spheres,
        "sphere_frequency_hz": f_sphere,
    }
