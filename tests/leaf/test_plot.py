"""The FRF figure every command draws: its axes, its mode numbers, its legend off the data."""

import sys

import numpy as np
import pytest

from pdjax.plot import frf_figure


def accelerance(freqs, modes):
    """Sum of single-mode accelerances -ω²/(ω_n² - ω² + 2iζω_nω), (m/s²)/N per kg of modal mass."""
    w = 2 * np.pi * freqs
    return sum(-w**2 / ((2 * np.pi * fn) ** 2 - w**2 + 2j * z * (2 * np.pi * fn) * w) for fn, z in modes)


def test_frf_figure_axes_modes_and_legend(tmp_path):
    freqs = np.arange(100.0, 2000.0, 1.0)
    curves = [("empty holes", accelerance(freqs, [(300.0, 0.002), (1200.0, 0.003)])),
              ("filled", np.abs(accelerance(freqs, [(290.0, 0.02), (1150.0, 0.03)])))]  # magnitudes also do
    path = tmp_path / "frf.png"
    fig = frf_figure(freqs, curves, title="point #1, linear route, 0.5 N RMS", resonances_hz=[298.0, 1201.0, np.nan],
                     path=str(path))
    assert path.stat().st_size > 0 and not list(tmp_path.glob(".tmp-*"))
    (ax,) = fig.axes
    assert "re 1 (m/s²)/N" in ax.get_ylabel() and ax.get_xlabel() == "frequency (Hz)"
    assert "0.5 N RMS" in ax.get_title()
    labels = {t.get_text(): t for t in ax.texts}
    assert set(labels) == {"1", "2"}  # the NaN resonance is skipped
    peak = 20 * np.log10(np.abs(curves[0][1][np.argmin(np.abs(freqs - 300.0))]))
    assert labels["1"].xy[1] == pytest.approx(peak)  # on the highest peak near the resonance
    fig.draw_without_rendering()
    (legend,) = fig.legends
    assert ax.get_legend() is None
    assert [t.get_text() for t in legend.get_texts()] == ["empty holes", "filled"]
    box, data = legend.get_window_extent(), ax.get_window_extent()
    assert not box.overlaps(data)


def test_frf_figure_needs_no_pyplot_and_checks_lengths():
    import subprocess

    code = ("import sys, numpy as np; from pdjax.plot import frf_figure; "
            "frf_figure(np.arange(1.0, 10.0), [('a', np.ones(9))], title='t'); "
            "assert 'matplotlib.pyplot' not in sys.modules")
    assert subprocess.run([sys.executable, "-c", code], capture_output=True).returncode == 0
    with pytest.raises(ValueError, match="3 values for 9 frequencies"):
        frf_figure(np.arange(1.0, 10.0), [("a", np.ones(3))], title="t")
