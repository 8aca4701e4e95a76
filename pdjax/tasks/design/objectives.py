"""What an objective sees (``Outputs``) and the selectable objectives.

An objective is a pair ``(value_fn, sense)``: ``value_fn(outputs) -> positive scalar``, any
differentiable JAX function of ``Outputs``, and ``sense`` "max" or "min". ``loss_from``
turns it into the loss an optimiser minimises. Every objective serves every design space.
"""

import equinox as eqx
import jax
import jax.numpy as jnp


class Outputs(eqx.Module):
    """What an objective sees (all arrays; a user objective is ``loss(outputs: Outputs) ->
    scalar``, differentiable in JAX):

    ``zeta`` (5,) damping ratios of elastic modes 1–5 and ``frequency_hz`` (5,) from the
    calibrated linearised FRF at the space's measurement point (handed over to the mode's own
    coordinate where the point shows no peak, ``response.linear_fits``);
    ``freqs`` (lines,) Hz and ``accelerance`` (points, lines) complex (m/s²)/N at every
    measurement point (the beam's three, the plate's four); ``particle_mass`` kg,
    ``structure_mass`` kg (the empty drilled structure); ``physical`` the design in SI units.
    """

    zeta: jax.Array
    frequency_hz: jax.Array
    freqs: jax.Array
    accelerance: jax.Array
    particle_mass: jax.Array
    structure_mass: jax.Array
    physical: eqx.Module


def smooth_min(x, tau):
    """Smooth minimum of positive ``x`` in log space: exp(−τ·logsumexp(−ln x/τ)) ≤ min x."""
    return jnp.exp(-tau * jax.scipy.special.logsumexp(-jnp.log(x) / tau))


def min_damping(modes=(1, 2, 3, 4, 5), tau=0.05):
    """Maximise the smooth minimum of ζ over ``modes`` (1-based). Value: that smooth min."""
    idx = jnp.asarray([m - 1 for m in modes])

    def value(out: Outputs):
        return smooth_min(out.zeta[idx], tau)

    return value, "max"


def damping_per_mass(modes=(1, 2, 3, 4, 5), tau=0.05):
    """Maximise the smooth minimum of ζ over ``modes`` per kg of particles (1/kg)."""
    base, _ = min_damping(modes, tau)
    return (lambda out: base(out) / out.particle_mass), "max"


def in_band(out: Outputs, band):
    """Mask of the lines of ``out`` inside ``band`` = (lo, hi) Hz."""
    lo, hi = band
    return (out.freqs >= lo) & (out.freqs <= hi)


def peak_accelerance(band=(250.0, 5000.0), tau=0.02, point=0):
    """Minimise the smooth peak (log-sum-exp of ln|H| with temperature ``tau``, an upper
    bound of the peak) of the accelerance at ``point`` over ``band`` Hz, (m/s²)/N."""

    def value(out: Outputs):
        mask = in_band(out, band)
        lnh = jnp.log(jnp.abs(out.accelerance[point]))
        return jnp.exp(tau * jax.scipy.special.logsumexp(jnp.where(mask, lnh / tau, -jnp.inf)))

    return value, "min"


def rms_accelerance(band=(250.0, 5000.0), point=0):
    """Minimise the RMS over ``band`` Hz of |accelerance| at ``point``, (m/s²)/N."""

    def value(out: Outputs):
        mask = in_band(out, band)
        return jnp.sqrt(jnp.sum(jnp.where(mask, jnp.abs(out.accelerance[point]) ** 2, 0.0)) / jnp.sum(mask))

    return value, "min"


#: Selectable objectives: name -> factory(**params) returning ``(value_fn, sense)``.
OBJECTIVES = {"min_damping": min_damping, "damping_per_mass": damping_per_mass,
              "peak_accelerance": peak_accelerance, "rms_accelerance": rms_accelerance}


def loss_from(value_fn, sense):
    """The loss an optimiser minimises: −ln(value) to maximise, ln(value) to minimise
    (positive values; scale-free, so one learning rate serves every objective)."""
    sign = -1.0 if sense == "max" else 1.0
    return lambda out: sign * jnp.log(value_fn(out))


__all__ = ["OBJECTIVES", "Outputs", "damping_per_mass", "in_band", "loss_from", "min_damping", "peak_accelerance",
           "rms_accelerance", "smooth_min"]
