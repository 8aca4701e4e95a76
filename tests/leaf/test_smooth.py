"""Safe-gradient idioms of pdjax._smooth: values, and finite gradients everywhere."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pdjax._smooth import safe_pow, safe_sqrt, smooth_abs, smooth_sign, smoothstep, softplus

WIDTH = 1e-11
#: away from 0 (in widths), at 0 and far out; both signs
X_FAR = np.array([30.0, 1e3, 1e8, 1e12, 1e16]) * WIDTH
X_ALL = np.concatenate([-X_FAR[::-1], [0.0], X_FAR])


def _value_and_grad(f, *static):
    return jax.jit(jax.vmap(jax.value_and_grad(lambda x: f(x, *static))))


_sqrt_vg = _value_and_grad(safe_sqrt)
_pow_vg = {p: _value_and_grad(safe_pow, p) for p in (0.25, 1.5)}
_softplus_vg = _value_and_grad(softplus, WIDTH)
_abs_vg = _value_and_grad(smooth_abs, WIDTH)
_sign_vg = _value_and_grad(smooth_sign, WIDTH)
_step_vg = jax.jit(jax.vmap(jax.value_and_grad(smoothstep)))


def _finite(*arrays):
    return all(np.all(np.isfinite(np.asarray(a))) for a in arrays)


def test_safe_sqrt():
    x = np.array([-4.0, -1e-300, 0.0, 1e-300, 1e-20, 2.25, 1e200])
    v, g = _sqrt_vg(jnp.asarray(x))
    assert _finite(v, g)
    np.testing.assert_allclose(np.asarray(v), np.sqrt(np.maximum(x, 0.0)), rtol=1e-15)
    g = np.asarray(g)
    assert g[2] == 0.0 and g[0] == 0.0 and g[1] == 0.0  # zero at and below 0
    np.testing.assert_allclose(g[4:], 0.5 / np.sqrt(x[4:]), rtol=1e-15)


@pytest.mark.parametrize("p", [0.25, 1.5])
def test_safe_pow(p):
    x = np.array([-2.0, 0.0, 1e-22, 3e-8, 1.7, 1e30])
    v, g = _pow_vg[p](jnp.asarray(x))
    assert _finite(v, g)
    np.testing.assert_allclose(np.asarray(v), np.maximum(x, 0.0) ** p, rtol=1e-14)
    g = np.asarray(g)
    assert g[0] == 0.0 and g[1] == 0.0
    np.testing.assert_allclose(g[2:], p * x[2:] ** (p - 1.0), rtol=1e-14)


def test_softplus():
    v, g = (np.asarray(a) for a in _softplus_vg(jnp.asarray(X_ALL)))
    assert _finite(v, g)
    # documented: within w log 2 of max(x, 0), and above it
    err = v - np.maximum(X_ALL, 0.0)
    assert np.all(err >= 0.0) and np.all(err <= WIDTH * math.log(2.0) * (1 + 1e-12))
    assert v[X_FAR.size] == pytest.approx(WIDTH * math.log(2.0), rel=1e-14)
    # away from 0 it is max(x, 0) to within w e^{-|x|/w}
    far = np.abs(X_ALL) >= 30 * WIDTH
    assert np.all(np.abs(err[far]) <= WIDTH * np.exp(-np.abs(X_ALL[far]) / WIDTH) * 1.01 + 1e-300)
    # gradient is the logistic sigmoid: 1/2 at 0, → 1 / 0 far out, never NaN
    assert g[X_FAR.size] == pytest.approx(0.5, rel=1e-15)
    np.testing.assert_allclose(g[X_ALL > 0], 1.0, atol=1e-12)
    np.testing.assert_allclose(g[X_ALL < 0], 0.0, atol=1e-12)


def test_smooth_abs():
    v, g = (np.asarray(a) for a in _abs_vg(jnp.asarray(X_ALL)))
    assert _finite(v, g)
    err = np.abs(X_ALL) - v
    # sqrt(x² + w²) - w lies between |x| - w and |x|, and → |x| - w far out
    rounding = 4 * np.finfo(float).eps * np.abs(X_ALL)
    assert np.all(err >= -rounding) and np.all(err <= WIDTH * (1 + 1e-9) + rounding)
    far = np.abs(X_ALL) >= 1e3 * WIDTH
    # sqrt(x² + w²) - |x| ≤ w² / (2|x|)
    gap = v[far] - (np.abs(X_ALL[far]) - WIDTH)
    assert np.all(np.abs(gap) <= WIDTH**2 / (2 * np.abs(X_ALL[far])) * (1 + 1e-6) + rounding[far])
    zero = X_FAR.size
    assert v[zero] == 0.0 and g[zero] == 0.0  # zero value and slope at 0
    np.testing.assert_allclose(g[far], np.sign(X_ALL[far]), atol=1e-6)


def test_smooth_sign():
    v, g = (np.asarray(a) for a in _sign_vg(jnp.asarray(X_ALL)))
    assert _finite(v, g)
    far = np.abs(X_ALL) >= 30 * WIDTH
    np.testing.assert_allclose(v[far], np.sign(X_ALL[far]), atol=2 * math.exp(-60.0))
    zero = X_FAR.size
    assert v[zero] == 0.0
    assert g[zero] == pytest.approx(1.0 / WIDTH, rel=1e-15)
    np.testing.assert_allclose(g[far], 0.0, atol=1e-12 / WIDTH)
    assert np.all(g >= 0.0)


def test_smoothstep_values():
    t = np.array([-5.0, -1e-12, 0.0, 0.25, 0.5, 0.75, 1.0, 1.0 + 1e-12, 7.0])
    v = np.asarray(_step_vg(jnp.asarray(t))[0])
    expected = np.where(t <= 0, 0.0, np.where(t >= 1, 1.0, 3 * t**2 - 2 * t**3))
    np.testing.assert_allclose(v, expected, atol=1e-15)
    assert v[4] == 0.5


def test_smoothstep_c1_at_both_ends():
    eps = 1e-6
    t = np.array([0.0 - eps, 0.0, 0.0 + eps, 1.0 - eps, 1.0, 1.0 + eps, 0.5])
    v, g = (np.asarray(a) for a in _step_vg(jnp.asarray(t)))
    assert _finite(v, g)
    # slope continuous (zero) across both joints, value continuous
    assert np.all(np.abs(g[:6]) <= 6 * eps * (1 + 1e-9))
    assert g[1] == 0.0 and g[4] == 0.0
    assert abs(v[2] - v[0]) < 1e-11 and abs(v[5] - v[3]) < 1e-11
    assert g[6] == pytest.approx(1.5, rel=1e-15)
    # the slope itself is continuous but not differentiable: second one-sided derivative 6 at 0+
    assert (g[2] - g[1]) / eps == pytest.approx(6.0, rel=1e-5)
