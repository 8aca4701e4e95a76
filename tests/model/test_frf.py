"""The H1 estimator ``welch_h1`` against scipy.signal's Welch spectra, and against exact FRFs of
a known FIR filter (periodic excitation over whole periods, a single impulse record)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.signal

from pdjax._validate import PdjaxInputError
from pdjax.model.frf import welch_h1

FS = 1000.0
FIR = np.array([0.5, -0.3, 0.8, 0.1, -0.05, 0.02])  # a response filter with a known FRF


def _random_pair(samples, points=2, seed=0):
    rng = np.random.default_rng(seed)
    force = rng.standard_normal(samples)
    response = np.stack([scipy.signal.lfilter(FIR * (k + 1), [1.0, -0.6], force) for k in range(points)])
    return response + 0.3 * rng.standard_normal(response.shape), force


@pytest.mark.parametrize("window, overlap", [("hann", 0.5), ("boxcar", 0.0), ("hann", 0.25)])
def test_welch_h1_is_scipys_welch_estimate(window, overlap):
    """freqs, H1 = S_fx/S_ff and γ² equal scipy.signal's csd/welch/coherence (no detrending),
    on a record that is no whole number of segments (the tail is left out alike)."""
    response, force = _random_pair(3001)
    segment = 256
    noverlap = segment - int(round(segment * (1 - overlap)))
    options = dict(fs=FS, window=window, nperseg=segment, noverlap=noverlap, detrend=False)
    freqs, h, coherence = welch_h1(jnp.asarray(response), jnp.asarray(force), FS, segment, overlap, window)
    f_ref, s_fx = scipy.signal.csd(force, response, **options)
    s_ff = scipy.signal.welch(force, **options)[1]
    coherence_ref = scipy.signal.coherence(force, response, **options)[1]
    assert h.shape == (2, segment // 2 + 1)
    np.testing.assert_allclose(freqs, f_ref, rtol=1e-14)
    np.testing.assert_allclose(h, s_fx / s_ff, rtol=1e-10)
    np.testing.assert_allclose(coherence, coherence_ref, rtol=1e-10)
    # the reference tells a wrong overlap apart
    wrong = welch_h1(jnp.asarray(response), jnp.asarray(force), FS, segment, overlap + 0.25, window)[1]
    assert np.max(np.abs(wrong - s_fx / s_ff)) > 1e-3 * np.max(np.abs(s_fx / s_ff))


def test_periodic_boxcar_and_impulse_give_the_exact_frf():
    """Whole periods of a periodic force through a circular FIR filter, boxcar, no overlap: H1
    is the filter's DFT at every line, γ² = 1 (leakage-free). A single impulse record (a hammer
    test) gives the same DFT."""
    period, periods = 128, 4
    rng = np.random.default_rng(1)
    one = rng.standard_normal(period)
    exact = np.fft.rfft(FIR, period)
    one_response = np.fft.irfft(np.fft.rfft(one) * exact, period)
    force, response = np.tile(one, periods), np.tile(one_response, periods)[None]
    freqs, h, coherence = welch_h1(jnp.asarray(response), jnp.asarray(force), FS, period, 0.0, "boxcar")
    np.testing.assert_allclose(freqs, np.arange(period // 2 + 1) * FS / period, rtol=1e-14)
    np.testing.assert_allclose(h[0], exact, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(coherence[0], 1.0, rtol=1e-10)

    record = 512
    impulse = np.zeros(record)
    impulse[0] = 3.0
    ring = np.zeros(record)
    ring[:FIR.size] = 3.0 * FIR
    _, h, _ = welch_h1(jnp.asarray(ring), jnp.asarray(impulse), FS, record, overlap=0.0, window="boxcar")
    np.testing.assert_allclose(h, np.fft.rfft(FIR, record), rtol=1e-10, atol=1e-12)


def test_welch_h1_jits_and_differentiates():
    """Under jit, H1 of a response scaled by g is g·H1 and γ² does not depend on g: the
    gradients of Σ|H|² (2Σ|H|²/g) and of Σγ² (0)."""
    response, force = _random_pair(2048, points=1)
    response, force = jnp.asarray(response), jnp.asarray(force)

    @jax.jit
    def sums(g):
        _, h, coherence = welch_h1(g * response, force, FS, 256)
        return jnp.sum(jnp.abs(h) ** 2), jnp.sum(coherence)

    g = 1.7
    (power, coherence), (d_power, d_coherence) = map(float, sums(g)), map(float, jax.jacfwd(sums)(g))
    assert d_power == pytest.approx(2.0 * power / g, rel=1e-10)
    assert float(jax.grad(lambda g: sums(g)[0])(g)) == pytest.approx(2.0 * power / g, rel=1e-10)
    assert abs(d_coherence) < 1e-9 * coherence


def test_records_of_different_length_are_refused():
    with pytest.raises(PdjaxInputError, match="same length"):
        welch_h1(jnp.ones((2, 100)), jnp.ones(90), FS, 50)
