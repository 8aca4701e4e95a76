"""Excitation forces: level, spectrum, reproducibility, interpolation accuracy."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

import pdjax  # noqa: F401
from pdjax._validate import PdjaxInputError
from pdjax.model.excitation import BandLimitedRandom, Harmonic, Impulse, SweptSine


@pytest.fixture(scope="module")
def random_force():
    return BandLimitedRandom(10.0, 6400.0, duration=0.5, seed=3)


def test_random_level_band_and_seed(random_force):
    v = np.asarray(random_force.values[:-1])
    assert math.isclose(np.sqrt(np.mean(v**2)), 10.0, rel_tol=1e-12)
    spectrum = np.abs(np.fft.rfft(v))
    freqs = np.fft.rfftfreq(v.size, 1.0 / float(random_force.sample_rate))
    inband = (freqs > 0) & (freqs <= 6400.0)
    assert np.ptp(spectrum[inband]) < 1e-9 * spectrum[inband].max()  # flat amplitude
    assert spectrum[~inband].max() < 1e-9 * spectrum[inband].max()  # nothing outside the band
    again = BandLimitedRandom(10.0, 6400.0, duration=0.5, seed=3)
    other = BandLimitedRandom(10.0, 6400.0, duration=0.5, seed=4)
    assert np.array_equal(np.asarray(again.values), v.tolist() + [v[0]])  # bit-identical
    assert not np.allclose(np.asarray(other.values), np.asarray(random_force.values))


def test_random_interpolation_matches_the_exact_multisine(random_force):
    """Between samples the Hermite interpolant equals the band-limited signal itself,
    evaluated directly as its Fourier series (independent of the FFT synthesis)."""
    v = np.asarray(random_force.values[:-1])
    n, fs = v.size, float(random_force.sample_rate)
    coeffs = np.fft.rfft(v)
    k = np.arange(coeffs.size)
    t = np.random.default_rng(0).uniform(0, n / fs, 50)
    phase = 2j * math.pi * np.outer(t * fs / n, k)
    weights = np.where((k == 0) | (k == n // 2), 1.0, 2.0)
    exact = np.real(np.exp(phase) @ (weights * coeffs)) / n
    got = np.asarray(jnp.vectorize(random_force)(jnp.asarray(t)))
    assert np.max(np.abs(got - exact)) < 2e-3 * 10.0 * math.sqrt(2)


def test_deterministic_forces():
    assert float(Harmonic(10.0, 100.0)(0.0025)) == pytest.approx(10.0)
    sweep = SweptSine(1.0, 100.0, 200.0, 1.0)
    # instantaneous frequency f0 + (f1 - f0) t: phase at t=1 is 2π·150
    assert float(sweep(1.0)) == pytest.approx(math.sin(2 * math.pi * 150.0), abs=1e-9)
    pulse = Impulse(5.0, 1e-3)
    assert float(pulse(0.5e-3)) == pytest.approx(5.0) and float(pulse(2e-3)) == 0.0 and float(pulse(-1e-3)) == 0.0


@pytest.mark.parametrize("build, needle", [
    (lambda: BandLimitedRandom(10.0, 30000.0), "band = 30000 Hz"),
    (lambda: BandLimitedRandom(-1.0), "rms = -1 N"),
    (lambda: Harmonic(10.0, 0.0), "frequency = 0 Hz"),
    (lambda: SweptSine(1.0, 10.0, 20.0, 0.0), "duration = 0 s"),
    (lambda: Impulse(1.0, -1e-3), "width = -0.001 s"),
])
def test_bad_excitation_input(build, needle):
    with pytest.raises(PdjaxInputError, match=needle):
        build()
