"""The frequency-response figure of every command: accelerance in dB against frequency.

One look for all of them (``pdjax simulate``'s ``frf.png``, ``pdjax reproduce``'s Figs. 17–20,
the notebooks): 20·log10|H| of accelerances H in (m/s²)/N, the reference unit on the y axis,
the modes numbered above their peaks and the legend outside the data. Figures are built as
``matplotlib.figure.Figure`` objects without ``pyplot``, so no display or backend is needed to
write them; a notebook shows one by ending a cell with it. matplotlib is imported on the first
call, not with this module.
"""

import numpy as np

#: The y axis of every FRF figure: accelerance level, the reference unit named.
ACCELERANCE_DB = "accelerance, dB re 1 (m/s²)/N"
#: The x axis.
FREQUENCY = "frequency (Hz)"


def accelerance_db(h):
    """20·log10|``h``| of accelerances (complex or magnitudes) in (m/s²)/N; a zero gives -inf."""
    with np.errstate(divide="ignore"):
        return 20.0 * np.log10(np.abs(np.asarray(h)))


def frf_figure(freqs_hz, curves, *, title, resonances_hz=None, path=None):
    """The accelerance figure: each of ``curves`` = [(label, H), …] (H complex or magnitudes, in
    (m/s²)/N, one value per line of ``freqs_hz``) as 20·log10|H| against frequency, y axis
    "accelerance, dB re 1 (m/s²)/N", x axis "frequency (Hz)", under ``title`` (name the route
    and the force level there, e.g. "linear route, 0.5 N RMS").

    **Arguments:** ``resonances_hz`` (optional, Hz): the modes' frequencies, numbered "1", "2", …
    in small text just above the highest peak within 2 % of each (a non-finite or out-of-range
    frequency is skipped; its number is kept by the others); ``path``: also write the figure
    there (``pdjax.io.save_figure``, atomically; the format from the suffix). A long title wraps
    at 90 characters; the legend sits below the axes, never on the data.
    **Returns** the ``matplotlib.figure.Figure``.
    """
    import textwrap

    from matplotlib.figure import Figure

    freqs = np.asarray(freqs_hz, dtype=float).ravel()
    fig = Figure(figsize=(8.0, 4.8), layout="constrained")
    ax = fig.add_subplot()
    levels = []
    for label, h in curves:
        level = accelerance_db(h).ravel()
        if level.shape != freqs.shape:
            raise ValueError(f"curve {label!r} has {level.size} values for {freqs.size} frequencies")
        ax.plot(freqs, level, lw=0.8, label=label)
        levels.append(np.where(np.isfinite(level), level, np.nan))
    if resonances_hz is not None and levels and freqs.size:
        with np.errstate(invalid="ignore"):
            top = np.nanmax(np.stack(levels), axis=0) if len(levels) > 1 else levels[0]
        spacing = float(np.median(np.diff(freqs))) if freqs.size > 1 else 0.0
        for k, f in enumerate(np.asarray(resonances_hz, dtype=float).ravel()):
            if not (np.isfinite(f) and freqs[0] <= f <= freqs[-1]):
                continue
            near = np.abs(freqs - f) <= max(0.02 * f, 2.0 * spacing)  # the peak may sit a few lines off
            if not near.any() or np.all(np.isnan(top[near])):
                continue
            peak = np.flatnonzero(near)[np.nanargmax(top[near])]
            ax.annotate(str(k + 1), (freqs[peak], top[peak]), xytext=(0, 3), textcoords="offset points",
                        ha="center", va="bottom", fontsize=7)
    if freqs.size > 1:
        ax.set_xlim(freqs[0], freqs[-1])
    ax.margins(y=0.08)  # room for the mode numbers above the highest peak
    ax.set(xlabel=FREQUENCY, ylabel=ACCELERANCE_DB)
    ax.set_title("\n".join(textwrap.fill(line, 90) for line in str(title).splitlines()), fontsize=11)
    ax.grid(True, alpha=0.3)
    if curves:
        fig.legend(loc="outside lower center", ncols=min(len(curves), 4), fontsize=8, frameon=False)
    if path is not None:
        from pdjax import io

        io.save_figure(fig, path)
    return fig
