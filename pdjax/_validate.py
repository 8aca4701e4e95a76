"""Input validation that works on concrete values and under ``jit`` alike.

A failed check raises with a message naming the parameter, its value, the allowed range
and the unit. Concrete (non-traced) inputs are checked eagerly in Python so the message
carries the value; traced inputs are checked with ``eqx.error_if`` at run time.
"""

import math
import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

#: How pdjax's traced (run-time) checks fail: "default" (equinox's, ``EQX_ON_ERROR``:
#: normally raise through a host callback) or "nan" (no callback: the checked value becomes
#: NaN). Set with ``traced_checks`` before tracing; the CLI uses "nan" with its persistent
#: compilation cache, which cannot store executables with host callbacks (pdjax.app.cache).
_TRACED_ON_ERROR = "default"


def traced_checks(mode=None):
    """Set (``mode`` "default" or "nan") and/or **return** how traced checks fail."""
    global _TRACED_ON_ERROR
    if mode is not None:
        if mode not in ("default", "nan"):
            raise ValueError(f"traced_checks mode = {mode!r} is not one of 'default', 'nan'")
        _TRACED_ON_ERROR = mode
    return _TRACED_ON_ERROR


def error_if(x, pred, message):
    """``eqx.error_if`` under the mode of ``traced_checks``."""
    return eqx.error_if(x, pred, message, on_error=_TRACED_ON_ERROR)


class PdjaxInputError(ValueError):
    """A physical parameter outside its allowed range."""


def concrete(x):
    try:
        return np.asarray(x, dtype=float)
    except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError, TypeError):
        return None


def _range_text(lo, hi, lo_open, hi_open):
    left = "(" if lo_open or lo == -math.inf else "["
    right = ")" if hi_open or hi == math.inf else "]"
    lo_s = "-inf" if lo == -math.inf else f"{lo:.4g}"
    hi_s = "inf" if hi == math.inf else f"{hi:.4g}"
    return f"{left}{lo_s}, {hi_s}{right}"


def check_range(x, name, lo=-math.inf, hi=math.inf, unit="", lo_open=False, hi_open=False):
    """Return ``x`` as a float64 array after checking ``lo <= x <= hi`` (open ends optional).

    **Arguments:** ``x`` value(s); ``name`` parameter name for the message; ``lo``, ``hi``
    bounds; ``unit`` unit text (``""`` for dimensionless); ``lo_open``, ``hi_open`` whether
    the bound itself is excluded. **Raises** ``PdjaxInputError`` for concrete input, or an
    ``EquinoxRuntimeError`` carrying the same text (without the value) under ``jit``.
    """
    unit_s = f" {unit}" if unit else " (dimensionless)"
    allowed = _range_text(lo, hi, lo_open, hi_open)
    concrete = concrete(x)
    if concrete is not None:
        bad = ((concrete <= lo) if lo_open else (concrete < lo)) | ((concrete >= hi) if hi_open else (concrete > hi))
        bad = bad | ~np.isfinite(concrete)
        if bad.any():
            value = concrete[bad].ravel()[0] if concrete.ndim else float(concrete)
            value_s = f"{value:g} {unit}" if unit else f"{value:g}"
            raise PdjaxInputError(f"{name} = {value_s} is outside the allowed range {allowed}{unit_s}")
        return jnp.asarray(x, dtype=jnp.float64)
    x = jnp.asarray(x, dtype=jnp.float64)
    bad_lo = (x <= lo) if lo_open else (x < lo)
    bad_hi = (x >= hi) if hi_open else (x > hi)
    message = f"{name} is outside the allowed range {allowed}{unit_s} (or not finite)"
    return error_if(x, jnp.any(bad_lo | bad_hi | ~jnp.isfinite(x)), message)


def warn_if(condition, message):
    """Emit a ``UserWarning`` when ``condition`` is concretely true (no-op under tracing)."""
    c = concrete(condition)
    if c is not None and bool(np.any(c)):
        warnings.warn(message, UserWarning, stacklevel=3)
