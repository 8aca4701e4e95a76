"""Safe-gradient idioms shared by every contact and friction law.

Each function is finite, and has a finite derivative, everywhere on the real line,
including the points where the naive expression is singular (0 for ``sqrt``, ``abs``,
``x**1.5``). The double-``where`` pattern keeps NaN out of the unused branch's gradient;
``undefined_unless`` is its counterpart for a value that is genuinely undefined.
"""

import jax.numpy as jnp


def safe_sqrt(x):
    """``sqrt(max(x, 0))`` with zero (not inf/NaN) derivative at and below 0."""
    positive = x > 0
    x_safe = jnp.where(positive, x, 1.0)
    return jnp.where(positive, jnp.sqrt(x_safe), 0.0)


def safe_pow(x, p):
    """``max(x, 0) ** p`` for p > 0, with a finite derivative at 0 (zero for p >= 1)."""
    positive = x > 0
    x_safe = jnp.where(positive, x, 1.0)
    return jnp.where(positive, x_safe**p, 0.0)


def softplus(x, width):
    """Smooth ``max(x, 0)``: ``width * log(1 + exp(x / width))``, C-infinity.

    **Arguments:** ``x`` the signed quantity (for contact: penetration, m); ``width`` the
    smoothing length in the same unit. **Returns** a positive value equal to ``max(x, 0)``
    within ``width * log 2``.
    """
    return width * jnp.logaddexp(x / width, 0.0)


def smooth_abs(x, width):
    """Smooth ``|x|``: ``sqrt(x**2 + width**2) - width``; zero value and slope at 0."""
    return jnp.sqrt(x**2 + width**2) - width


def smooth_sign(x, width):
    """Smooth ``sign(x)``: ``tanh(x / width)`` (regularised Coulomb law)."""
    return jnp.tanh(x / width)


def smoothstep(t):
    """C1 ramp from 0 (t <= 0) to 1 (t >= 1): ``3t^2 - 2t^3`` on [0, 1]."""
    t = jnp.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def undefined_unless(ok, value, carrier):
    """``value`` where ``ok``, NaN elsewhere, and never a finite derivative of the NaN: a
    caller that uses the undefined value (its cotangent is NaN, e.g. through log) gets a NaN
    gradient, while one that ignores it (zero cotangent) is unaffected. ``carrier`` is any
    finite quantity computed from the same inputs: 0·carrier adds nothing forward but carries
    the NaN cotangent back to them (the double ``where`` alone would drop it and leave a finite,
    meaningless gradient)."""
    return jnp.where(ok, value, jnp.nan) + 0.0 * carrier
