"""Test-lab exchange: FRFs in universal files (UFF58) and the closure refitted to measured FRFs."""

import json
import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
import pyuff

from pdjax import uff
from pdjax._validate import PdjaxInputError
from pdjax.model.frf import modal_frf
from pdjax.tasks import measured

#: Five well-separated, lightly damped modes inside the paper's beam's search bands (modal
#: constants of alternating sign, so that the neighbours' residual terms nearly cancel: the
#: half-power bandwidth reads ζ within 0.5 % then).
F_N = np.array([330.0, 910.0, 1780.0, 3060.0, 4650.0])
ZETA = np.array([0.004, 0.006, 0.01, 0.008, 0.01])
FREQS = np.arange(80.0, 5600.0, 0.5)


def _frf(zeta=ZETA):
    """Accelerance of five modes (pdjax.model.frf.modal_frf)."""
    w = 2 * np.pi * F_N
    return np.asarray(modal_frf(FREQS, w, zeta, np.array([1.0, -1.0, 1.0, -1.0, 1.0]), np.ones(5)))


def test_write_read_round_trip_keeps_every_number(tmp_path):
    h = np.stack([_frf(), 2j * _frf()])
    coherence = np.full(h.shape, 0.97)
    path = tmp_path / "frf.uff"
    uff.write_frf(path, FREQS, h, coherence, names=["a", "b"], description="two points")
    sets = uff.read_frf(str(path))
    assert [(s.index, s.name, s.response_node) for s in sets] == [(1, "a", 1), (2, "b", 2)]  # coherence skipped
    for s, hk in zip(sets, h):
        np.testing.assert_allclose(s.freqs_hz, FREQS, rtol=1e-9)
        np.testing.assert_allclose(s.accelerance, hk, rtol=1e-10, atol=1e-12 * np.abs(hk).max())
    raw = pyuff.UFF(str(path)).read_sets()  # what another reader sees: SI units, then FRF and coherence per point
    assert [r["type"] for r in raw] == [164, 58, 58, 58, 58]
    assert [r["func_type"] for r in raw[1:]] == [4, 6, 4, 6]
    assert raw[1]["ordinate_spec_data_type"] == 12 and raw[1]["orddenom_spec_data_type"] == 13


def test_mobility_and_units_are_converted_to_si_accelerance(tmp_path):
    """A mobility set in mm per N from another package: read as accelerance jω·Y, m/s² per N."""
    mobility_mm = _frf() / (2j * np.pi * FREQS) * 1e3
    path = str(tmp_path / "mobility.uff")
    uff.write_frf(path, FREQS, mobility_mm[None])
    sets = pyuff.UFF(path).read_sets()
    sets[0]["length"] = 1e-3  # the file's length unit is the millimetre
    sets[1]["ordinate_spec_data_type"] = uff.VELOCITY
    pyuff.UFF(path).write_sets(sets, mode="overwrite")
    got = uff.read_frf(path)[0].accelerance
    np.testing.assert_allclose(got, _frf(), rtol=1e-9, atol=1e-12 * np.abs(_frf()).max())


def test_half_power_damping_of_a_measured_set_is_the_modal_damping():
    """Known modal ζ read back by the predictions' half-power fit (within 1 %)."""
    frf = uff.FrfSet(1, "synthetic", 1, 3, 0, 3, FREQS, _frf())
    bands = (tuple(np.r_[175.0, 0.5 * (F_N[1:] + F_N[:-1])]), tuple(np.r_[0.5 * (F_N[1:] + F_N[:-1]), 5400.0]))
    f, zeta = measured.measured_damping(frf, bands)
    np.testing.assert_allclose(zeta, ZETA, rtol=1e-2)
    np.testing.assert_allclose(f, F_N, rtol=1e-3)
    short = uff.FrfSet(1, "short", 1, 3, 0, 3, FREQS[:5000], _frf()[:5000])
    with pytest.raises(PdjaxInputError, match="'short'.*do not cover"):
        measured.measured_damping(short, bands)


@pytest.mark.parametrize("text, needle", [
    ("[[case]]\nset = 1\ndiameter_mm = 0.5\npacking = 0.9\nsize = 2\n", "case 1: unknown key 'size'"),
    ("[[case]]\nset = 1\nname = 'a'\ndiameter_mm = 0.5\npacking = 0.9\n", "case 1: give exactly one of set"),
    ("[[case]]\nset = 3\ndiameter_mm = 0.5\npacking = 0.9\n", "case 1: set = 3 is outside the allowed range [1, 2]"),
    ("[[case]]\nname = 'c'\ndiameter_mm = 0.5\npacking = 0.9\n", "name = 'c' is none of the file's FRF sets"),
    ("[[case]]\nset = 1\ndiameter_mm = 9\npacking = 0.9\n", "case 1: diameter_mm = 9 mm is outside the allowed"),
    ("[[case]]\nset = 1\ndiameter_mm = 0.5\npacking = 0\n", "case 1: packing = 0 is outside the allowed range"),
    ("[[case]]\nset = 1\ndiameter_mm = 0.5\npacking = 0.9\n[[case]]\nset = 2\ndiameter_mm = 0.5\npacking = 0.9\n",
     "case 2: diameter_mm = 0.5, packing = 0.9 is already measured"),
    ("title = 'x'\n", "unknown key 'title'"),
])
def test_bad_cases_name_the_case_and_key(tmp_path, text, needle):
    path = tmp_path / "cases.toml"
    path.write_text(text)
    sets = [uff.FrfSet(i, n, i, 3, 0, 3, FREQS, _frf()) for i, n in ((1, "a"), (2, "b"))]
    with pytest.raises(PdjaxInputError, match="^--cases .*" + needle.replace("[", r"\[").replace("]", r"\]")):
        measured.read_cases(str(path), sets)


def test_a_file_without_frfs_is_one_line(tmp_path):
    path = tmp_path / "empty.uff"
    path.write_text("not a universal file\n")
    with pytest.raises(PdjaxInputError, match="^--measured = .* (is not a readable universal file|holds no FRF)"):
        uff.read_frf(str(path), "--measured")


_ROUND_TRIP = """
import json, os, sys, jax, numpy as np, jax.numpy as jnp
jax.config.update("jax_enable_x64", True)
from pdjax import uff
from pdjax.app.cli import main
from pdjax.bed.material import TUNGSTEN_CARBIDE
from pdjax.bed.packing import ParticleBed
from pdjax.model.bands import lines
from pdjax.model.response import linear_fits
from pdjax.paper.specimens import paper_beam
from pdjax.tasks import calibration
truth = calibration.Closure(jnp.asarray(2.5e8), jnp.asarray(0.5), jnp.asarray(1.0))  # the shipped one perturbed
keys = [(0.1, 1.0), (0.5, 0.5), (0.5, 1.0)]
beam, s, d = paper_beam(), calibration.SETTINGS, sys.argv[1]
bands = calibration.beam_bands(beam)
freqs = lines(bands, s["resolution_hz"])

@jax.jit  # eagerly: minutes
def point1(c):
    def one(diameter, packing):
        sys_ = calibration.system(c, beam, ParticleBed(TUNGSTEN_CARBIDE, diameter, packing))
        return linear_fits(sys_, freqs, bands, iterations=s["iterations"], force_rms=s["force_rms_n"],
                           band_hz=s["band_hz"])[3][0]
    return jax.vmap(one)(jnp.array([k[0] * 1e-3 for k in keys]), jnp.array([k[1] for k in keys]))

uff.write_frf(os.path.join(d, "frf.uff"), np.asarray(freqs), np.asarray(point1(truth)),
              names=[f"{k[0]} mm, packing {k[1]}" for k in keys])
with open(os.path.join(d, "cases.toml"), "w") as f:
    for i, k in enumerate(keys):
        f.write(f"[[case]]\\n{'set = %d' % (i + 1) if i else 'name = %r' % '0.1 mm, packing 1.0'}\\n"
                f"diameter_mm = {k[0]}\\npacking = {k[1]}\\n")
main(["calibrate", "--measured", os.path.join(d, "frf.uff"), "--cases", os.path.join(d, "cases.toml"),
      "--out", os.path.join(d, "fit"), "--max-steps", "10", "--tol", "1e-12", "--quiet"])
"""


@pytest.mark.slow
def test_exported_frfs_at_a_known_closure_are_refitted_to_it(tmp_path):
    """The round trip: pdjax's accelerances at a closure away from the shipped one, written to a
    universal file, read back, their half-power damping fitted from the shipped closure by
    ``pdjax calibrate --measured``: the closure is recovered within 5 %, with its uncertainty.
    (In a fresh process, as pdjax runs every fit: see ``calibration.leave_one_out``.)"""
    proc = subprocess.run([sys.executable, "-c", _ROUND_TRIP, str(tmp_path)], capture_output=True, text=True,
                          timeout=1200, env={**os.environ, "EQX_ON_ERROR": "nan"})
    assert proc.returncode == 0, proc.stderr[-2000:]
    record = json.loads((tmp_path / "fit" / "calibration.json").read_text())
    for name, value in (("contact_modulus", 2.5e8), ("restitution", 0.5), ("pressure_scale", 1.0)):
        assert record["closure"][name] == pytest.approx(value, rel=0.05), name
        assert 0.0 < record["std"][name] < 0.05 * value, name
    assert record["loss"] < 1e-6 and record["score"] < 1e-3
    table = pd.read_csv(tmp_path / "fit" / "measured.csv")
    assert list(table.columns) == ["set", "diameter_mm", "packing", "mode", "frequency_hz", "zeta_measured",
                                   "zeta_fitted"]
    assert len(table) == 15 and table.zeta_measured.gt(0).all()
    np.testing.assert_allclose(table.zeta_fitted, table.zeta_measured, rtol=5e-3)
    provenance = json.loads((tmp_path / "fit" / "provenance.json").read_text())
    assert len(provenance["config"]["measured_sha256"]) == 64
