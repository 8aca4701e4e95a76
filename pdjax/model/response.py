"""The damping of a system, on a named route: one entry, ``damping``.

* ``"linear"``: the linearised frequency-domain model (``pdjax.model.linear``) at the test
  level, half-power fit of its accelerance (seconds; differentiable);
* ``"frf"``: the test the paper ran, simulated in the time domain (band-limited random force,
  H1 accelerance at a measurement point, half-power bandwidth of each resonance, Section
  7.1; tens of seconds).

Both return a ``Damping``: per elastic mode ``frequency_hz`` and ``zeta``, and the FRF they
were read from.
"""

import equinox as eqx
import jax.numpy as jnp

from pdjax._validate import PdjaxInputError
from pdjax.model.bands import lines, mode_bands
from pdjax.model.excitation import TEST_BAND_HZ, TEST_FORCE_RMS, BandLimitedRandom
from pdjax.model.frf import blended_fit, half_power, half_power_fit, welch_h1
from pdjax.model.linear import linear_responses
from pdjax.model.simulate import default_max_steps, simulate
from pdjax.model.system import ModalSystem

ROUTES = ("linear", "frf")


class Damping(eqx.Module):
    """Modal damping read from an FRF: per elastic mode ``frequency_hz`` (Hz) and ``zeta``
    (NaN where a band holds no resonance of its own), the FRF (``freqs`` Hz, ``frf``
    accelerance (m/s²)/N at the measurement point, ``coherence`` on the time-domain route),
    the ``route`` and, on the time-domain route, the simulated ``response``; on the linear
    route ``point_weight``, per mode the share of the measurement point's fit in the value
    (``linear_fits``); ``frfs`` (and ``coherences``) the same at every measurement point,
    (points, lines). Unpacks as ``frequency_hz, zeta = result``."""

    frequency_hz: jnp.ndarray
    zeta: jnp.ndarray
    freqs: jnp.ndarray
    frf: jnp.ndarray
    coherence: jnp.ndarray | None = None
    response: object = None
    point_weight: jnp.ndarray | None = None
    frfs: jnp.ndarray | None = None
    coherences: jnp.ndarray | None = None
    route: str = eqx.field(static=True, default="linear")

    def __iter__(self):
        return iter((self.frequency_hz, self.zeta))

    def __getitem__(self, index):
        return (self.frequency_hz, self.zeta)[index]


def fit_bands(freqs, frf, bands, extract=half_power_fit):
    """Resonance frequency and ζ of each mode, each fitted (``extract``, default the half-power
    least-squares fit) to ``frf`` on ``freqs`` in its search band of ``bands`` = (lows, highs)."""
    results = [extract(freqs, frf, a, b) for a, b in zip(*bands)]
    return jnp.stack([r[0] for r in results]), jnp.stack([r[1] for r in results])


def damping(sys: ModalSystem, route="linear", modes=5, measurement=0, bands=None, **options) -> Damping:
    """The damping of the first ``modes`` elastic modes of ``sys`` on ``route`` (``ROUTES``),
    from the accelerance at measurement point index ``measurement``, each mode fitted in its
    search band (``bands`` static ``(lo, hi)``; default ``mode_bands`` of the system's
    natural frequencies, see ``pdjax.model.bands.search_bands``). ``options`` go to
    ``linear_damping`` or ``frf_damping``."""
    if route not in ROUTES:
        raise PdjaxInputError(f"route = {route!r} is not one of {', '.join(map(repr, ROUTES))}")
    run = linear_damping if route == "linear" else frf_damping
    return run(sys, modes=modes, measurement=measurement, bands=bands, **options)


def linear_damping(sys: ModalSystem, modes=5, resolution_hz=0.5, measurement=0, bands=None, **kwargs) -> Damping:
    """The ``"linear"`` route: half-power fits of the linearised accelerance
    (``linear.linear_frf``; ``kwargs``: ``force_rms``, ``band_hz``, ``iterations``,
    ``spectral``) on ``bands.lines(bands, resolution_hz)``.

    The default bands come from the system's natural frequencies (concrete), so differentiate
    or ``vmap`` over the parameters of a system built under tracing only with ``bands`` given.
    """
    bands = mode_bands(sys.elastic_frequencies_hz(modes)) if bands is None else bands
    freqs = lines(bands, resolution_hz)
    f, zeta, weight, frf = linear_fits(sys, freqs, bands, measurement, **kwargs)
    return Damping(f, zeta, freqs, frf[measurement], point_weight=weight, frfs=frf, route="linear")


def linear_fits(sys: ModalSystem, freqs, bands, measurement=0, **kwargs):
    """Frequency and ζ of each mode of ``bands`` on the linearised route, the measurement
    point's fit's share in them, and the accelerance at every point (points, lines).

    Each mode is the half-power fit of the accelerance at point ``measurement`` in its band
    where that resolves a resonance, and of the mode's own coordinate (its modal
    displacement per unit force, which no neighbour's flank overlies, in the band widened by
    half its width each side: the beds can pull a mode below its band) where it does not —
    a mode the beds damp past having a peak at the point — handed over smoothly
    (``frf.blended_fit``), so ζ is finite and smooth there too (docs/MODEL.md §8).
    ``kwargs`` go to ``linear.linear_frf``. Member k of ``bands`` is elastic mode k; members
    with the same band (a repeated pair) fall back on their coordinates' root-sum-square."""
    acc, xq = linear_responses(sys, freqs, **kwargs)
    return (*point_fits(sys, freqs, bands, acc, xq, measurement), acc)


def point_fits(sys: ModalSystem, freqs, bands, acc, xq, measurement):
    """``linear_fits`` at point ``measurement`` of a solved response (``linear.linear_responses``'s
    accelerance ``acc`` and modal displacements ``xq``): (f, ζ, the point fit's weight)."""
    lo, hi = (jnp.stack([jnp.asarray(x, jnp.float64) for x in b]) for b in bands)
    # members of one band (a repeated pair) share their coordinates' root-sum-square, as they share the point's fit
    same = (lo[:, None] == lo[None, :]) & (hi[:, None] == hi[None, :])
    power = jnp.abs(xq[:, sys.rigid_modes:sys.rigid_modes + lo.shape[0]]) ** 2
    own = jnp.sqrt(power @ same.T.astype(power.dtype))

    def fallback(k, a, b):  # on its own coordinate a mode's peak dominates: a band half as wide again each side
        return half_power_fit(freqs, own[:, k], a - 0.5 * (b - a), b + 0.5 * (b - a), kind="displacement")

    out = [blended_fit(freqs, acc[measurement], a, b, fallback(k, a, b)) for k, (a, b) in enumerate(zip(*bands))]
    return tuple(jnp.stack([o[i] for o in out]) for i in range(3))


def frf_damping(sys: ModalSystem, modes=5, force_rms=TEST_FORCE_RMS, band_hz=TEST_BAND_HZ, resolution_hz=1.0,
                averages=2, transient=0.3, method="periodic", peak="fit", measurement=0, seed=0, sample_rate=16384.0,
                rtol=1e-6, max_steps=None, progress=False, bands=None) -> Damping:
    """The ``"frf"`` route: simulate the paper's test and extract each mode's damping from the H1 accelerance.

    **Arguments:** ``modes`` elastic modes to report; ``force_rms`` N and ``band_hz`` of the
    random force (default: the modelled test's 0.5 N to 6.4 kHz,
    ``excitation.TEST_FORCE_RMS``); ``resolution_hz`` line spacing; ``averages`` segments;
    ``transient`` s discarded first; ``method`` "periodic" (random-phase multisine
    of period 1/resolution, whole periods, no window: no leakage, the default) or
    "random" (the experiment's continuous random force, Hann windows, 50 % overlap);
    ``peak`` "fit" (half-power bandwidth of a least-squares single-mode fit, robust to the
    line scatter of a non-linear response; default) or "lines" (interpolated line
    crossings, the paper's procedure on a clean spectrum);
    ``measurement`` index of the measurement point; ``seed`` of the force; ``bands`` as in
    ``damping``. **Returns** a ``Damping`` with the ``coherence`` and the ``response``.
    """
    if method not in ("periodic", "random"):
        raise PdjaxInputError(f"method = {method!r} is not one of 'periodic', 'random'")
    if peak not in ("fit", "lines"):
        raise PdjaxInputError(f"peak = {peak!r} is not one of 'fit', 'lines'")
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
    freqs, h, coh = welch_h1(response.acceleration[:, start:stop], response.force[start:stop],
                             sample_rate, seg, overlap=0.0 if periodic else 0.5,
                             window="boxcar" if periodic else "hann")
    bands = mode_bands(sys.elastic_frequencies_hz(modes)) if bands is None else bands
    f, zeta = fit_bands(freqs, h[measurement], bands, half_power_fit if peak == "fit" else half_power)
    return Damping(f, zeta, freqs, h[measurement], coh[measurement], response, frfs=h, coherences=coh,
                   route=f"frf-{method}-{peak}")
