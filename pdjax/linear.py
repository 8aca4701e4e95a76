"""Linearised frequency-domain model of the particle-filled structure (a fast route).

Same ``ModalSystem`` as the time-domain simulation, with each non-linear element replaced
by its linearisation at the experiment's level (docs/MODEL.md, "Linearised route"):

* each equivalent sphere rests on its gravity-preloaded Hertz contact: stiffness
  k_lin = (3/2) k δ₀^{1/2} and Tsuji damping c = α√(mk) δ₀^{1/4} (no lift-off, no top
  contact): exact for small motion, wrong once the wall's acceleration exceeds g;
* Coulomb shear between layers: statistical linearisation under Gaussian random slip,
  traction = T·sign(δ̇) ≈ T √(2/π) δ̇/σ_δ̇, with σ_δ̇ the RMS slip rate of the random
  response at that node, found by fixed-point iteration (it depends on the damping).

The FRF is then the solution of (K − ω²M + iωC) x = F at every line, differentiable in
every parameter and ~100× cheaper than a simulation. Damping follows from
``half_power_fit`` exactly as for the simulated FRF.
"""

import math

import jax.numpy as jnp

from pdjax.damping import mode_bands
from pdjax.frf import half_power_fit
from pdjax.impact import resting_contact
from pdjax.simulate import ModalSystem


def _matrices(sys: ModalSystem):
    """Mass, stiffness and (shear-free) damping matrices over [modes, spheres]."""
    n, j = sys.num_modes, sys.num_spheres
    _, k, c = resting_contact(sys.sphere_mass, sys.sphere_stiffness, sys.sphere_alpha, sys.gravity)
    phi = sys.phi_spheres

    def coupling(g):
        return jnp.block([[(phi * g) @ phi.T, -phi * g], [-(phi * g).T, jnp.diag(g)]])

    modal = jnp.zeros((n + j, n + j))
    stiffness = modal.at[:n, :n].set(jnp.diag(sys.omega**2)) + coupling(k)
    damping = modal.at[:n, :n].set(jnp.diag(2.0 * sys.zeta * sys.omega)) + coupling(c)
    mass = jnp.diag(jnp.concatenate([jnp.ones(n), sys.sphere_mass]))
    return mass, stiffness, damping


def linear_frf(sys: ModalSystem, freqs, force_rms=10.0, band_hz=6400.0, iterations=6):
    """Accelerance at the measurement points, (m/s²)/N, shape (points, lines).

    **Arguments:** ``freqs`` evenly spaced lines (Hz) covering the band where the response
    lives (they are also the quadrature of the slip-rate variance); ``force_rms`` N over
    0–``band_hz`` Hz (white); ``iterations`` of the shear linearisation's fixed point.
    """
    n, j = sys.num_modes, sys.num_spheres
    mass, stiffness, damping = _matrices(sys)
    force = jnp.concatenate([sys.phi_force, jnp.zeros(j)]).astype(complex)
    psi = jnp.concatenate([sys.psi_shear, jnp.zeros((j, sys.psi_shear.shape[1]))])
    w = 2.0 * math.pi * jnp.asarray(freqs)
    df = freqs[1] - freqs[0]
    psd = force_rms**2 / band_hz

    def solve(c):
        a = stiffness[None] - w[:, None, None] ** 2 * mass[None] + 1j * w[:, None, None] * c[None]
        return jnp.linalg.solve(a, jnp.broadcast_to(force, (w.shape[0], n + j))[..., None])[..., 0]

    c = damping
    for _ in range(iterations if psi.shape[1] else 0):
        rate = (1j * w[:, None] * solve(c)) @ psi  # slip-rate per unit strain rate at each node
        sigma = sys.layer_spacing * jnp.sqrt(psd * df * jnp.sum(jnp.abs(rate) ** 2, axis=0))
        coefficient = sys.shear_weight * sys.layer_spacing * math.sqrt(2.0 / math.pi) / (sigma + 1e-300)
        c = damping + (psi * coefficient) @ psi.T
    x = solve(c)
    return -(w**2) * (x[:, :n] @ sys.phi_measure).T


def linear_damping(sys: ModalSystem, modes=5, resolution_hz=0.5, measurement=0, **kwargs):
    """Natural frequencies (Hz) and damping ratios of the first ``modes`` elastic modes
    from the linearised FRF at measurement point ``measurement``, by ``half_power_fit``.

    The bands come from the system's bare-beam frequencies (concrete), so this function can
    be differentiated and ``vmap``-ed over the parameters of a system built under tracing
    only if ``bands=(lo, hi)`` is passed in ``kwargs``.
    """
    bands = kwargs.pop("bands", None)
    if bands is None:
        bands = mode_bands(sys.elastic_frequencies_hz(modes))
    lo, hi = bands
    freqs = jnp.arange(0.5 * float(lo[0]), float(hi[-1]), resolution_hz)
    frf = linear_frf(sys, freqs, **kwargs)[measurement]
    results = [half_power_fit(freqs, frf, a, b) for a, b in zip(lo, hi)]
    return jnp.stack([r[0] for r in results]), jnp.stack([r[1] for r in results])
