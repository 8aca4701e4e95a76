"""The closure fitted to a user's own measured FRFs: ``pdjax calibrate --measured FILE.uff
--cases CASES.toml --out DIR``.

The universal file holds the measured accelerances (dataset 58; mobility and receptance are
converted, ``pdjax.uff.read_frf``); ``CASES.toml`` says which configuration each set measures:

.. code-block:: toml

    [[case]]
    set = 1              # the set's position among the file's FRFs (1-based), or
    # name = "run 12"    # its first ID line
    diameter_mm = 0.5    # tungsten-carbide spheres in every hole of the paper's beam
    packing = 0.9

Each set is read as the paper reads its test (and pdjax its predictions): the half-power
bandwidth of a single-mode least-squares fit in each of modes 1–5's search bands
(``pdjax.model.response.fit_bands``). The measurement is the paper's: the beam free–free,
driven 10 mm from one end, the response at point #1 (``paper.BEAM_SETUP``). The closure is
then fitted to those ζ exactly as to Table 4 (``calibration.calibrate``), with its Laplace
covariance.
"""

import math
import os

import jax
import numpy as np

from pdjax import io, paper, uff
from pdjax._validate import PdjaxInputError, check_range
from pdjax.bed.material import DIAMETER_RANGE
from pdjax.model.bands import as_static
from pdjax.model.response import fit_bands
from pdjax.tasks import calibration

#: The predictions' half-power fits, compiled once per line count and bands (static).
_fit_bands = jax.jit(fit_bands, static_argnums=2)
#: Keys of a ``[[case]]`` table.
CASE_KEYS = ("set", "name", "diameter_mm", "packing")
MODES = 5


def read_cases(path, sets):
    """The ``[[case]]`` tables of the TOML file ``path``, each checked (one line naming the
    key, the value and the allowed range) and matched to one of ``sets`` (``uff.FrfSet``).
    **Returns** a list of ``(key, FrfSet)`` with key = (diameter_mm, packing)."""
    table = io.read_toml(path)
    unknown = sorted(set(table) - {"case"})
    if unknown:
        raise PdjaxInputError(f"--cases {path}: unknown key {unknown[0]!r}; allowed: [[case]] tables")
    cases = table.get("case")
    if not isinstance(cases, list) or not cases or not all(isinstance(c, dict) for c in cases):
        raise PdjaxInputError(f"--cases {path}: needs one or more [[case]] tables (set or name, diameter_mm, "
                              "packing)")
    by_name = {s.name: s for s in sets}
    out = []
    for i, case in enumerate(cases, 1):
        where = f"--cases {path}: case {i}"
        extra = sorted(set(case) - set(CASE_KEYS))
        if extra:
            raise PdjaxInputError(f"{where}: unknown key {extra[0]!r}; allowed: {', '.join(CASE_KEYS)}")
        if ("set" in case) == ("name" in case):
            raise PdjaxInputError(f"{where}: give exactly one of set (the FRF's position in the file, 1-{len(sets)}) "
                                  "or name (its first ID line)")
        for key in ("diameter_mm", "packing"):
            if not isinstance(case.get(key), (int, float)) or isinstance(case.get(key), bool):
                raise PdjaxInputError(f"{where}: {key} = {case.get(key)!r} must be a number")
        check_range(case["diameter_mm"], f"{where}: diameter_mm", DIAMETER_RANGE[0] * 1e3, DIAMETER_RANGE[1] * 1e3,
                    unit="mm")
        check_range(case["packing"], f"{where}: packing", 0.0, 1.0, lo_open=True)
        if "set" in case:
            index = case["set"]
            if not isinstance(index, int) or isinstance(index, bool) or not 1 <= index <= len(sets):
                raise PdjaxInputError(f"{where}: set = {index!r} is outside the allowed range [1, {len(sets)}] "
                                      "(the file's FRF sets)")
            frf = sets[index - 1]
        else:
            if case["name"] not in by_name:
                raise PdjaxInputError(f"{where}: name = {case['name']!r} is none of the file's FRF sets "
                                      f"({', '.join(map(repr, by_name))})")
            frf = by_name[case["name"]]
        key = (float(case["diameter_mm"]), float(case["packing"]))
        if key in [k for k, _ in out]:
            raise PdjaxInputError(f"{where}: diameter_mm = {key[0]:g}, packing = {key[1]:g} is already measured "
                                  "by another case (one set per configuration)")
        out.append((key, frf))
    return out


def measured_damping(frf: uff.FrfSet, bands):
    """(f Hz, ζ) of modes 1–5 of one measured set, by the predictions' half-power fit in
    ``bands`` (static (lo, hi)); ``PdjaxInputError`` naming the set and mode where the set
    does not cover a band or holds no resonance there."""
    f = frf.freqs_hz
    where = f"FRF set {frf.index} ({frf.name!r})"
    lo, hi = bands
    step = f[1] - f[0] if f.size > 1 else math.inf
    if f[0] > lo[0] + step or f[-1] < hi[-1] - step:  # within a line of each end
        raise PdjaxInputError(f"{where}: its lines {f[0]:g}-{f[-1]:g} Hz do not cover modes 1-{MODES}' search "
                              f"bands, {lo[0]:.0f}-{hi[-1]:.0f} Hz")
    freq, zeta = (np.asarray(a) for a in _fit_bands(f, frf.accelerance, bands))
    bad = [k + 1 for k in range(MODES) if not (np.isfinite(zeta[k]) and zeta[k] > 0)]
    if bad:
        raise PdjaxInputError(f"{where}: mode {bad[0]} ({lo[bad[0] - 1]:.0f}-{hi[bad[0] - 1]:.0f} Hz) shows no "
                              "resonance peak to fit a half-power bandwidth to")
    return freq, zeta


def _sha256(path):
    import hashlib

    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def run(measured_path, cases_path, out, max_steps=40, tol=1e-7, progress=None):
    """Fit the closure to the FRFs of ``measured_path`` (universal file) for the configurations
    of ``cases_path`` and write ``out``/calibration.json (the closure, its std and covariance,
    the loss and score), ``out``/measured.csv (per case and mode: the measured and fitted ζ)
    and ``out``/provenance.json, together. At most ``max_steps`` L-BFGS steps from the shipped
    closure, stopping when the loss improves by less than ``tol``; ``progress(text)`` gets
    progress lines. **Returns** the calibration record."""
    say = progress or (lambda text: None)
    sets = uff.read_frf(measured_path, "--measured")
    cases = read_cases(cases_path, sets)
    bands = as_static(calibration.beam_bands(paper.paper_beam()))
    extracted = {key: measured_damping(frf, bands) for key, frf in cases}
    measured = {key: [float(z) for z in zeta] for key, (_, zeta) in extracted.items()}
    keys = tuple(measured)
    say(f"{len(keys)} configurations, {len(keys) * MODES} damping ratios read from {measured_path}")
    fit = calibration.calibrate(keys, start=calibration.load(), max_steps=max_steps, tol=tol, measured=measured,
                                uncertainty=False,
                                progress=lambda s, v, t: say(f"  step {s:2d}  loss {v:.6f}  {t:.0f} s"))
    r, _, covariance = calibration.laplace_covariance(fit.theta, keys, measured)
    fit = calibration.Fit(fit.closure, fit.theta, fit.loss, covariance, fit.steps, keys)
    r = np.asarray(r).reshape(len(keys), MODES)
    fitted = {k: [float(z) * 10.0 ** float(e) for z, e in zip(measured[k], r[i])] for i, k in enumerate(keys)}
    closure = {n: float(getattr(fit.closure, n)) for n in calibration.NAMES}
    record = {
        "source": f"pdjax calibrate --measured {os.path.basename(measured_path)} --cases "
                  f"{os.path.basename(cases_path)}: the half-power damping of each case's FRF, modes 1-{MODES}",
        "settings": calibration.SETTINGS,
        "closure": closure,
        "std": fit.std(),
        "covariance": np.asarray(fit.covariance).tolist(),
        "units": calibration.UNITS,
        "loss": float(fit.loss),
        "steps": fit.steps,
        "score": float(np.mean(np.abs(r))),  # mean |log10(fitted / measured)|
        "cases": [{"set": frf.index, "name": frf.name, "diameter_mm": k[0], "packing": k[1],
                   "frequency_hz": [float(x) for x in extracted[k][0]], "zeta_measured": measured[k],
                   "zeta_fitted": fitted[k]} for k, frf in cases],
    }
    if not all(math.isfinite(v) for v in closure.values()):
        raise FloatingPointError(f"the fit ended at a non-finite closure {closure}")
    rows = [(frf.index, k[0], k[1], m + 1, extracted[k][0][m], measured[k][m], fitted[k][m])
            for k, frf in cases for m in range(MODES)]
    with io.staged_folder(out) as stage:  # the files appear together or not at all
        io.write_json(os.path.join(stage, "calibration.json"), record)
        io.write_csv(os.path.join(stage, "measured.csv"),
                     ["set", "diameter_mm", "packing", "mode", "frequency_hz", "zeta_measured", "zeta_fitted"],
                     list(zip(*rows)))
        io.write_provenance(stage, {"measured": os.path.abspath(measured_path),
                                    "measured_sha256": _sha256(measured_path), "cases": os.path.abspath(cases_path),
                                    "max_steps": max_steps, "tol": tol})
    say(f"closure {closure}  std {record['std']}  score {record['score']:.4f}")
    return record
