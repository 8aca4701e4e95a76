"""From response to damping, as the experiment did: H1 FRF, half-power bandwidth, ring-down.

All functions are jnp and differentiable in the signal values (``half_power``'s line selection
is piecewise constant, its interpolated crossings carry the gradient; ``half_power_fit``'s
selection is smooth).
"""

import math

import jax
import jax.numpy as jnp
from jax.scipy.signal import csd, welch

from pdjax._linalg import lstsq3
from pdjax._smooth import smoothstep, undefined_unless
from pdjax._validate import PdjaxInputError, check_range

_POWERS = {"displacement": 0, "velocity": 1, "acceleration": 2}


def _power(kind):
    """Power of iω between the FRF ``kind`` and the receptance."""
    if kind not in _POWERS:
        raise PdjaxInputError(f"kind = {kind!r} is not one of 'displacement', 'velocity', 'acceleration'")
    return _POWERS[kind]


def welch_h1(response, force, sample_rate, segment_length, overlap=0.5, window="hann"):
    """H1 estimate S_xf/S_ff from windowed, ``overlap``-overlapping Welch segments.

    **Arguments:** ``response`` (..., T) and ``force`` (T,) sampled at ``sample_rate`` Hz;
    ``segment_length`` samples (static); ``window`` "hann" (random excitation) or
    "boxcar" (periodic excitation, segments of whole periods, overlap 0: leakage-free; or
    one transient record, a hammer test). **Returns** ``(freqs, H, coherence)``: frequencies
    in Hz, the complex FRF (response unit per N) and the ordinary coherence γ².

    The spectra are ``jax.scipy.signal.csd`` and ``welch``, the estimates ``scipy.signal``'s
    functions of the same names give with ``detrend=False``: segments are not detrended, and
    a trailing part of the record shorter than a segment is left out. Jit- and grad-friendly,
    with ``segment_length``, ``overlap`` and ``window`` static.
    """
    segment = int(segment_length)
    if response.shape[-1] != force.shape[-1]:
        raise PdjaxInputError(f"response has {response.shape[-1]} samples and force {force.shape[-1]}: "
                              "the records must be the same length")
    if not 2 <= segment <= force.shape[-1]:
        raise PdjaxInputError(f"segment_length = {segment} samples is outside the allowed range "
                              f"[2, {force.shape[-1]}] samples (the record length)")
    if window not in ("hann", "boxcar"):
        raise PdjaxInputError(f"window = {window!r} is not one of 'hann', 'boxcar'")
    step = max(1, int(round(segment * (1.0 - overlap))))
    force = jnp.reshape(force, (1,) * (response.ndim - 1) + force.shape[-1:])
    options = dict(fs=sample_rate, window=window, nperseg=segment, noverlap=segment - step, detrend=False)
    freqs, s_xf = csd(force, response, **options)  # conj(F)·X
    s_ff = welch(force, **options)[1]
    s_xx = welch(response, **options)[1]
    h = s_xf / jnp.where(s_ff > 0, s_ff, 1.0)
    coherence = jnp.abs(s_xf) ** 2 / jnp.where(s_ff * s_xx > 0, s_ff * s_xx, 1.0)
    return freqs, h, coherence


def modal_frf(freqs, omega, zeta, phi_out, phi_in, kind="acceleration"):
    """Analytic modal FRF Σ_k φ_k(out)φ_k(in)/(ω_k² − ω² + 2iζ_kω_kω), times (iω)^p.

    ``kind``: "displacement" (receptance), "velocity" (mobility) or "acceleration"
    (accelerance). ``omega`` rad/s, ``freqs`` Hz; modes with ω_k = 0 are rigid-body modes.
    """
    w = 2.0 * math.pi * jnp.asarray(freqs)[..., None]
    receptance = jnp.sum(phi_out * phi_in / (omega**2 - w**2 + 2j * zeta * omega * w), axis=-1)
    return receptance * (1j * w[..., 0]) ** _power(kind)


def half_power(freqs, frf, f_lo, f_hi):
    """Natural frequency and damping ratio of the peak of |frf| inside [f_lo, f_hi] Hz.

    The peak is refined by a parabola through the three highest lines; the half-power
    frequencies f₁ < f_n < f₂ where |H| = |H|_max/√2 are interpolated linearly between
    lines; ζ = (f₂ − f₁)/(2 f_n), the paper's ζ = Δω/2ω_n. A crossing missing inside the
    band returns NaN (check with ``jnp.isfinite``). **Returns** ``(f_n, zeta)``.
    """
    mag = jnp.abs(frf)
    df = freqs[1] - freqs[0]
    idx = jnp.arange(freqs.shape[0])
    band = (freqs >= f_lo) & (freqs <= f_hi)
    p = jnp.argmax(jnp.where(band, mag, -jnp.inf))
    pm, p0, pp = mag[jnp.maximum(p - 1, 0)], mag[p], mag[jnp.minimum(p + 1, freqs.shape[0] - 1)]
    curvature = pm - 2.0 * p0 + pp
    shift = jnp.where(curvature < 0, 0.5 * (pm - pp) / jnp.where(curvature < 0, curvature, -1.0), 0.0)
    shift = jnp.clip(shift, -0.5, 0.5)
    f_n = freqs[p] + shift * df
    peak = p0 - 0.25 * (pm - pp) * shift
    threshold = peak / math.sqrt(2.0)
    below = (mag < threshold) & band
    i_left = jnp.max(jnp.where(below & (idx < p), idx, -1))
    i_right = jnp.min(jnp.where(below & (idx > p), idx, freqs.shape[0]))
    il, ir = jnp.clip(i_left, 0, freqs.shape[0] - 2), jnp.clip(i_right, 1, freqs.shape[0] - 1)
    f1 = freqs[il] + (threshold - mag[il]) / (mag[il + 1] - mag[il]) * df
    f2 = freqs[ir - 1] + (mag[ir - 1] - threshold) / (mag[ir - 1] - mag[ir]) * df
    found = (i_left >= 0) & (i_right < freqs.shape[0])
    zeta = jnp.where(found, (f2 - f1) / (2.0 * f_n), jnp.nan)
    return f_n, zeta


#: Smooth line selection of ``half_power_fit``: the soft peak's temperature in ln|H| (lines
#: within a few % of the top share the peak), the width of the half-power threshold in |H|/peak,
#: and of the window of lines around the peak, in lines. Each is a fraction of the quantity it
#: smooths, so a line entering the fit changes ζ gradually, never by a jump (docs/MODEL.md §19).
PEAK_TEMPERATURE = 0.02
LEVEL_WIDTH = 0.02
NEAR_LINES, NEAR_WIDTH = 2.5, 0.25


def _single_mode_fit(freqs, frf, f_lo, f_hi, level, kind):
    """The least-squares fit of ``half_power_fit``: (f_n, ζ², whether the fitted quadratic is
    positive definite, a finite carrier), f_n and ζ² finite everywhere (safe values where not)."""
    power = _power(kind)
    w = 2.0 * math.pi * freqs
    receptance = jnp.abs(frf) / jnp.where(w > 0, w, 1.0) ** power
    band = (freqs >= f_lo) & (freqs <= f_hi)
    index = jnp.arange(freqs.shape[0], dtype=receptance.dtype)
    log_r = jnp.log(jnp.where(band & (receptance > 0), receptance, 1.0))
    share = jax.nn.softmax(jnp.where(band, log_r / PEAK_TEMPERATURE, -jnp.inf))
    peak = jnp.sum(share * jnp.where(band, receptance, 0.0))  # soft maximum (≤ the top line)
    centre = jnp.sum(share * index)  # its line, fractional
    relative = jnp.where(band, receptance, 0.0) / peak
    above = jax.nn.sigmoid((relative - level) / LEVEL_WIDTH)
    distance = jnp.sqrt((index - centre) ** 2 + NEAR_WIDTH**2)  # smooth |i - centre|
    near = jax.nn.sigmoid((NEAR_LINES - distance) / NEAR_WIDTH)
    use = jnp.where(band, 1.0 - (1.0 - above) * (1.0 - near), 0.0)
    x = (freqs / jnp.where(band, freqs, 1.0).max()) ** 2  # scaled f², conditioning
    # y = 1/relative² at weights |H|⁴ (every line alike) times the selection: √w = use·relative², y·√w = use
    basis = jnp.stack([x**2, x, jnp.ones_like(x)], axis=-1) * (use * relative**2)[:, None]
    a, b, c = lstsq3(basis, use)  # plain XLA: no LAPACK call to wedge a batched fit
    carrier = a + b + c
    definite = (a > 0) & (c > 0)
    a, c = jnp.where(definite, a, 1.0), jnp.where(definite, c, 1.0)
    zeta2 = 0.5 * (1.0 + b / (2.0 * jnp.sqrt(a * c)))
    f_n = jnp.where(band, freqs, 1.0).max() * (c / a) ** 0.25
    return f_n, zeta2, definite, carrier


def half_power_fit(freqs, frf, f_lo, f_hi, level=0.5, kind="acceleration"):
    """Half-power damping of a least-squares single-mode fit to |frf| inside [f_lo, f_hi].

    For one mode the inverse squared receptance is a quadratic in f²:
    1/|H_x|² ∝ f⁴ − 2f_n²(1 − 2ζ²) f² + f_n⁴. It is fitted by weighted linear least squares
    (weights |H_x|⁴, so every line counts alike) to the lines within ``level`` of the peak
    (at least the five lines around it), giving f_n and ζ of the fitted resonance, whose
    half-power bandwidth is 2ζf_n. Robust to the line-to-line scatter a non-linear
    (impacting) response puts in an H1 estimate, where line crossings (``half_power``) pick
    noise dips. ``kind`` says what ``frf`` is (accelerance and mobility are divided by (2πf)²
    or 2πf first).

    The selection is smooth, so that ζ is a smooth function of whatever the FRF depends on:
    the peak is a soft maximum (``PEAK_TEMPERATURE``), and a line's weight rises through
    ``level`` over ``LEVEL_WIDTH`` and through the window of ``NEAR_LINES`` lines around the
    soft peak over ``NEAR_WIDTH`` lines, instead of switching as it crosses them.

    **Returns** ``(f_n, zeta)``, both NaN where the fitted quadratic has no resonance in the
    band (not a, c > 0 with 0 < ζ < 1 and f_lo ≤ f_n ≤ f_hi): at a mode's node, or in a band
    holding only a neighbour's flank, the fit otherwise returns ζ ≈ 0 or ≥ 1. The gradient of
    a resolved fit is finite, and NaN where the fit is (``_smooth.undefined_unless``): an
    unresolved mode never passes on a finite gradient. Callers check ``jnp.isfinite``
    (``blended_fit`` hands such a mode over to another estimate).
    """
    f_n, zeta2, ok, carrier = _single_mode_fit(freqs, frf, f_lo, f_hi, level, kind)
    ok = ok & (zeta2 > 0) & (zeta2 < 1) & (f_n >= f_lo) & (f_n <= f_hi)
    return (undefined_unless(ok, f_n, carrier),
            undefined_unless(ok, jnp.sqrt(jnp.where(ok, zeta2, 0.25)), carrier))


#: ``blended_fit``'s hand-over: the point fit counts fully up to ζ = ``HANDOVER_ZETA[0]`` and
#: not at all from ``HANDOVER_ZETA[1]`` (short of 1/√2, where the fitted quadratic loses its
#: minimum: the peak has become a flank), smoothly in ln ζ; and fully from ``HANDOVER_LINES``
#: lines inside its band's edges.
HANDOVER_ZETA = (0.2, 0.5)
HANDOVER_LINES = 8.0


def blended_fit(freqs, frf, f_lo, f_hi, fallback, level=0.5, kind="acceleration"):
    """``half_power_fit`` where its resonance is clearly resolved, ``fallback`` = (f, ζ) where it
    is not, handed over smoothly: the fit's weight w falls from 1 to 0 as its ζ rises through
    ``HANDOVER_ZETA`` (a resonance widening into a flank: 1/|H|² loses its minimum at
    ζ = 1/√2) and as its f_n comes within ``HANDOVER_LINES`` lines of the band's edges, each
    by a C¹ smoothstep, so ζ stays a smooth function of the FRF where the fit degenerates.

    **Returns** ``(f, zeta, w)``: ``w`` f_fit + (1 − w) f_fallback and the same for ζ, NaN
    (with a NaN gradient) only where w < 1 and the fallback is undefined."""
    f_n, zeta2, definite, carrier = _single_mode_fit(freqs, frf, f_lo, f_hi, level, kind)
    lines = (f_n - f_lo) / (freqs[1] - freqs[0]), (f_hi - f_n) / (freqs[1] - freqs[0])
    zeta_fit = jnp.sqrt(jnp.clip(zeta2, 1e-12, 1.0))
    lo, hi = HANDOVER_ZETA
    weight = jnp.where(definite & (zeta2 > 0), smoothstep(jnp.log(hi / zeta_fit) / math.log(hi / lo))
                       * smoothstep(zeta2 / 1e-8) * smoothstep(lines[0] / HANDOVER_LINES)
                       * smoothstep(lines[1] / HANDOVER_LINES), 0.0)
    f_fit = jnp.clip(f_n, f_lo, f_hi)
    f_back, zeta_back = fallback
    known = jnp.isfinite(zeta_back) & jnp.isfinite(f_back)
    f_back, zeta_back = jnp.where(known, f_back, f_fit), jnp.where(known, zeta_back, zeta_fit)
    ok = (weight >= 1.0) | known
    blend = (weight * f_fit + (1.0 - weight) * f_back, weight * zeta_fit + (1.0 - weight) * zeta_back)
    return undefined_unless(ok, blend[0], carrier), undefined_unless(ok, blend[1], carrier), weight


def ring_down(signal, sample_rate, f_lo, f_hi, upper=0.5, lower=0.01, window=None):
    """Damping ratio from the free decay of one mode: Hilbert envelope, log-linear fit.

    The signal is band-passed to [f_lo, f_hi] Hz (ideal filter in the frequency domain) and
    its envelope |analytic signal| taken; ln(envelope) and the unwrapped phase are fitted by
    least squares over the samples after the envelope's peak where it lies between
    ``lower`` and ``upper`` times the peak (clear of the filter's start-up and of the noise
    floor), or over a fixed time ``window`` (t0, t1) in s — fixed windows keep the
    estimate smooth in the model's parameters, for gradients. **Returns** ``(f_n, zeta)``:
    σ = −d ln A/dt, ω_d = dφ/dt, ω_n = √(ω_d² + σ²),
    ζ = σ/ω_n.
    """
    check_range(f_hi - f_lo, "f_hi - f_lo", 0.0, lo_open=True, unit="Hz")
    n = signal.shape[-1]
    spectrum = jnp.fft.fft(signal)
    freqs = jnp.fft.fftfreq(n, 1.0 / sample_rate)
    keep = (freqs >= f_lo) & (freqs <= f_hi)
    analytic = jnp.fft.ifft(jnp.where(keep, 2.0 * spectrum, 0.0))
    t = jnp.arange(n) / sample_rate
    envelope = jnp.abs(analytic)
    peak_index = jnp.argmax(envelope)
    peak = envelope[peak_index]
    after = jnp.arange(n) > peak_index
    # The first time the envelope falls below `lower` ends the usable decay.
    end = jnp.min(jnp.where(after & (envelope < lower * peak), jnp.arange(n), n))
    sel = after & (jnp.arange(n) < end) & (envelope <= upper * peak)
    if window is not None:
        sel = (t >= window[0]) & (t <= window[1])
    w = sel.astype(t.dtype)
    log_env = jnp.log(envelope + 1e-300)
    phase = jnp.unwrap(jnp.angle(analytic))

    def slope(y):
        tm = jnp.sum(w * t) / jnp.sum(w)
        ym = jnp.sum(w * y) / jnp.sum(w)
        return jnp.sum(w * (t - tm) * (y - ym)) / jnp.sum(w * (t - tm) ** 2)

    sigma = -slope(log_env)
    omega_d = slope(phase)
    omega_n = jnp.sqrt(omega_d**2 + sigma**2)
    return omega_n / (2.0 * math.pi), sigma / omega_n
