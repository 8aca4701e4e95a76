"""Modal damping of a particle-filled beam, measured on the simulation as the paper measured
the specimen: band-limited random force, H1 accelerance at a measurement point, half-power
bandwidth of each resonance (Section 7.1).
"""


import equinox as eqx
import jax.numpy as jnp
import numpy as np

from pdjax.model.excitation import TEST_BAND_HZ, TEST_FORCE_RMS, BandLimitedRandom
from pdjax.model.frf import half_power, half_power_fit, welch_h1
from pdjax.model.simulate import ModalSystem, default_max_steps, simulate


def mode_bands(frequencies_hz, merge=5e-3):
    """Search bands around each resonance: from the midpoints to the neighbouring modes.

    Ascending frequencies within a relative ``merge`` of their predecessor are one resonance
    (a square plate's repeated pair): each member gets the group's band, so the group is
    fitted once and its members report the same frequency and damping. **Returns**
    ``(lo, hi)``, one entry per frequency, Hz.
    """
    f = np.asarray(frequencies_hz, dtype=float)
    group = np.concatenate([[0], np.cumsum(f[1:] > f[:-1] * (1.0 + merge))])
    centre = np.array([f[group == g].mean() for g in range(group[-1] + 1)])
    if centre.size == 1:  # a single resonance: an octave around it
        return np.full(f.size, 0.5 * centre[0]), np.full(f.size, 1.5 * centre[0])
    edges = np.concatenate([[0.5 * centre[0]], 0.5 * (centre[1:] + centre[:-1]),
                            [centre[-1] + 0.5 * (centre[-1] - centre[-2])]])
    return edges[:-1][group], edges[1:][group]


class DampingEstimate(eqx.Module):
    """Result of ``frf_damping``: per elastic mode ``frequency_hz`` and ``zeta``, plus the
    FRF (``freqs`` Hz, ``frf`` accelerance (m/s²)/N, ``coherence``) and the ``response``."""

    frequency_hz: jnp.ndarray
    zeta: jnp.ndarray
    freqs: jnp.ndarray
    frf: jnp.ndarray
    coherence: jnp.ndarray
    response: object


def frf_damping(sys: ModalSystem, modes=5, force_rms=TEST_FORCE_RMS, band_hz=TEST_BAND_HZ, resolution_hz=1.0,
                averages=2, transient=0.3, method="periodic", peak="fit", measurement=0, seed=0, sample_rate=16384.0,
                rtol=1e-6, max_steps=None, progress=False):
    """Simulate the paper's test and extract each mode's damping from the H1 accelerance.

    **Arguments:** ``modes`` elastic modes to report; ``force_rms`` N and ``band_hz`` of the
    random force (default: the modelled test's 0.5 N to 6.4 kHz,
    ``excitation.TEST_FORCE_RMS``); ``resolution_hz`` line spacing; ``averages`` segments;
    ``transient`` s discarded first; ``method`` "periodic" (random-phase multisine
    of period 1/resolution, whole periods, no window: no leakage, the default) or
    "random" (the experiment's continuous random force, Hann windows, 50 % overlap);
    ``peak`` "fit" (half-power bandwidth of a least-squares single-mode fit, robust to the
    line scatter of a non-linear response; default) or "lines" (interpolated line
    crossings, the paper's procedure on a clean spectrum);
    ``measurement`` index of the measurement point; ``seed`` of the force.
    **Returns** a ``DampingEstimate``.
    """
    if method not in ("periodic", "random"):
        raise ValueError(f"method = {method!r} is not one of 'periodic', 'random'")
    if peak not in ("fit", "lines"):
        raise ValueError(f"peak = {peak!r} is not one of 'fit', 'lines'")
    segment_s = 1.0 / resolution_hz
    periodic = method == "periodic"
    record = segment_s * (averages if periodic else (averages + 1) / 2.0)
    duration = transient + record
    force = BandLimitedRandom(force_rms, band_hz, duration=segment_s if periodic else duration + 0.01, seed=seed)
    if max_steps is None:
        max_steps = default_max_steps(sys, duration)
    response = simulate(sys, force, duration, sample_rate, rtol=rtol, max_steps=max_steps, progress=progress)
    start = int(round(transient * sample_rate))
    seg = int(round(segment_s * sample_rate))
    stop = start + (averages * seg if periodic else response.ts.shape[0])
    freqs, h, coh = welch_h1(response.acceleration[measurement, start:stop], response.force[start:stop],
                             sample_rate, seg, overlap=0.0 if periodic else 0.5,
                             window="boxcar" if periodic else "hann")
    lo, hi = mode_bands(sys.elastic_frequencies_hz(modes))
    extract = half_power_fit if peak == "fit" else half_power
    results = [extract(freqs, h, a, b) for a, b in zip(lo, hi)]
    return DampingEstimate(jnp.stack([r[0] for r in results]), jnp.stack([r[1] for r in results]), freqs, h, coh,
                           response)
