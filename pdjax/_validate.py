"""Input validation that works on concrete values and under ``jit`` alike.

A failed check raises with a message naming the parameter, its value, the allowed range
and the unit. Concrete (non-traced) inputs are checked eagerly in Python so the message
carries the value; traced inputs are checked with ``eqx.error_if`` at run time.
"""

import contextlib
import contextvars
import math
import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

#: How pdjax's traced (run-time) checks fail: "default" (equinox's, ``EQX_ON_ERROR``:
#: normally raise through a host callback) or "nan" (no callback: the checked value becomes
#: NaN). A context variable, not a module global: ``traced_checks_as(mode)`` sets it for a
#: block and restores it after (the CLI runs a command under "nan" while its persistent
#: compilation cache is on, which cannot store executables with host callbacks,
#: pdjax.app.cache). Read when a check is traced.
_TRACED_ON_ERROR = contextvars.ContextVar("pdjax_traced_checks", default="default")


def _checks_mode(mode):
    if mode not in ("default", "nan"):
        raise ValueError(f"traced_checks mode = {mode!r} is not one of 'default', 'nan'")
    return mode


def traced_checks(mode=None):
    """**Return** how traced checks fail here; with ``mode`` ("default" or "nan"), set it for
    the rest of the current context first (``traced_checks_as`` sets it for a block only)."""
    if mode is not None:
        _TRACED_ON_ERROR.set(_checks_mode(mode))
    return _TRACED_ON_ERROR.get()


@contextlib.contextmanager
def traced_checks_as(mode):
    """Context manager: traced checks fail as ``mode`` ("default" or "nan") inside the block
    (for what is traced there), as before it after."""
    token = _TRACED_ON_ERROR.set(_checks_mode(mode))
    try:
        yield mode
    finally:
        _TRACED_ON_ERROR.reset(token)


def error_if(x, pred, message):
    """``eqx.error_if`` under the mode of ``traced_checks``."""
    return eqx.error_if(x, pred, message, on_error=_TRACED_ON_ERROR.get())


class PdjaxInputError(ValueError):
    """A physical parameter outside its allowed range."""


#: What ``require_x64`` says when JAX's float64 mode is off.
X64_MESSAGE = ("pdjax needs float64: call jax.config.update('jax_enable_x64', True) (or set JAX_ENABLE_X64=1) "
               "before creating arrays")


def require_x64():
    """**Raises** ``PdjaxInputError`` (``X64_MESSAGE``) unless JAX's float64 mode is on.

    pdjax switches no global state on import; its constructors (through ``check_range``) and
    ``modal_system`` call this, so a float32 session fails at once with the fix, not later
    with silently rounded physics."""
    if not jax.config.jax_enable_x64:
        raise PdjaxInputError(X64_MESSAGE)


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
    require_x64()
    unit_s = f" {unit}" if unit else " (dimensionless)"
    allowed = _range_text(lo, hi, lo_open, hi_open)
    value_c = concrete(x)
    if value_c is not None:
        bad = ((value_c <= lo) if lo_open else (value_c < lo)) | ((value_c >= hi) if hi_open else (value_c > hi))
        bad = bad | ~np.isfinite(value_c)
        if bad.any():
            value = value_c[bad].ravel()[0] if value_c.ndim else float(value_c)
            value_s = f"{value:.10g} {unit}" if unit else f"{value:.10g}"  # digits enough to see 1.0000001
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
