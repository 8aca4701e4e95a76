"""Excitation forces: harmonic, swept sine, band-limited random and impulse.

Each is an ``eqx.Module`` callable ``force(t) -> N`` with array parameters, so the level and
frequencies are differentiable. The random signal is synthesised once from a seed (flat
spectrum with random phases, inverse FFT) and interpolated with C¹ cubic Hermite splines so
the adaptive solver sees a smooth forcing.
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from pdjax._validate import check_range

#: The contact closure's level: random force RMS over 0–``TEST_BAND_HZ``, N. It was
#: calibrated here, where the beds stay seated (docs/MODEL.md §13), and holds only here.
TEST_FORCE_RMS = 0.5
#: The paper's test level (its §7.1, "an excitation force amplitude of 10 N"), read as the
#: random force's RMS over 0–``TEST_BAND_HZ``, N: the granular closure's (docs/MODEL.md §18).
PAPER_FORCE_RMS = 10.0
TEST_BAND_HZ = 6400.0
#: Force levels the command line accepts (random RMS or peak), N: from a tap to a large shaker.
FORCE_RANGE = (1e-3, 1e3)


class Harmonic(eqx.Module):
    """F(t) = amplitude · sin(2π f t). ``amplitude`` N, ``frequency`` Hz."""

    amplitude: Float[Array, ""]
    frequency: Float[Array, ""]

    def __init__(self, amplitude, frequency):
        self.amplitude = check_range(amplitude, "amplitude", 0.0, unit="N")
        self.frequency = check_range(frequency, "frequency", 0.0, lo_open=True, unit="Hz")

    def __call__(self, t):
        return self.amplitude * jnp.sin(2.0 * math.pi * self.frequency * t)


class SweptSine(eqx.Module):
    """Linear chirp from ``f0`` to ``f1`` (Hz) over ``duration`` (s), ``amplitude`` N."""

    amplitude: Float[Array, ""]
    f0: Float[Array, ""]
    f1: Float[Array, ""]
    duration: Float[Array, ""]

    def __init__(self, amplitude, f0, f1, duration):
        self.amplitude = check_range(amplitude, "amplitude", 0.0, unit="N")
        self.f0 = check_range(f0, "f0", 0.0, unit="Hz")
        self.f1 = check_range(f1, "f1", 0.0, unit="Hz")
        self.duration = check_range(duration, "duration", 0.0, lo_open=True, unit="s")

    def __call__(self, t):
        rate = (self.f1 - self.f0) / self.duration
        return self.amplitude * jnp.sin(2.0 * math.pi * (self.f0 * t + 0.5 * rate * t**2))


class Impulse(eqx.Module):
    """Half-sine pulse of peak ``amplitude`` N and ``width`` s starting at t = 0 (a hammer).

    For an FRF from sampled data the pulse must span several samples (width ≥ 4/fs).
    """

    amplitude: Float[Array, ""]
    width: Float[Array, ""]

    def __init__(self, amplitude, width=2e-5):
        self.amplitude = check_range(amplitude, "amplitude", 0.0, unit="N")
        self.width = check_range(width, "width", 0.0, lo_open=True, unit="s")

    def __call__(self, t):
        inside = (t >= 0.0) & (t <= self.width)
        return jnp.where(inside, self.amplitude * jnp.sin(math.pi * jnp.clip(t / self.width, 0.0, 1.0)), 0.0)


class BandLimitedRandom(eqx.Module):
    """Random force with a flat spectrum over (0, ``band``] Hz and ``rms`` N, from ``seed``.

    Synthesised once by inverse FFT (unit amplitudes, uniform random phases) at
    ``sample_rate`` Hz for ``duration`` s (so it is periodic with that period and its lines
    are 1/duration apart), and evaluated between samples by cubic Hermite interpolation
    with the exact spectral derivative (error O((ωΔt)⁴): 3e-4 at 4.6 kHz for the default
    51.2 kHz). Same seed, same signal, bit for bit.
    """

    values: Float[Array, " n"]
    slopes: Float[Array, " n"]
    sample_rate: Float[Array, ""]

    def __init__(self, rms=10.0, band=6400.0, duration=1.0, sample_rate=51200.0, seed=0):
        check_range(rms, "rms", 0.0, unit="N")
        check_range(band, "band", 0.0, float(sample_rate) / 2.0, lo_open=True, unit="Hz")
        check_range(duration, "duration", 0.0, lo_open=True, unit="s")
        n = int(round(float(duration) * float(sample_rate)))
        freqs = jnp.fft.rfftfreq(n, 1.0 / sample_rate)
        phases = jax.random.uniform(jax.random.PRNGKey(seed), (freqs.shape[0],), maxval=2.0 * math.pi)
        spectrum = jnp.where((freqs > 0.0) & (freqs <= band), jnp.exp(1j * phases), 0.0)
        signal = jnp.fft.irfft(spectrum, n)
        scale = rms / jnp.sqrt(jnp.mean(signal**2))
        slope = jnp.fft.irfft(2j * math.pi * freqs * spectrum, n)
        self.values = jnp.concatenate([signal, signal[:1]]) * scale
        self.slopes = jnp.concatenate([slope, slope[:1]]) * scale
        self.sample_rate = jnp.asarray(sample_rate, jnp.float64)

    @property
    def period(self):
        return (self.values.shape[0] - 1) / self.sample_rate

    def __call__(self, t):
        n = self.values.shape[0] - 1
        x = jnp.mod(t, self.period) * self.sample_rate
        i = jnp.clip(jnp.floor(x).astype(int), 0, n - 1)
        s = x - i
        h = 1.0 / self.sample_rate
        y0, y1 = self.values[i], self.values[i + 1]
        m0, m1 = self.slopes[i] * h, self.slopes[i + 1] * h
        s2, s3 = s * s, s * s * s
        return ((2 * s3 - 3 * s2 + 1) * y0 + (s3 - 2 * s2 + s) * m0 + (-2 * s3 + 3 * s2) * y1
                + (s3 - s2) * m1)
