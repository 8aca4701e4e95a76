"""The paper's measurements shipped with pdjax, and the accuracy metric.

``pdjax/data/paper_beam.json`` holds what the reference shows (geometry, masses,
frequencies, Tables 1–4). Withheld values (the 0.3 mm experimental rows of Table 4) are
``None`` and are skipped by every function here.
"""

import json
import math
from importlib import resources

import numpy as np

from pdjax._validate import PdjaxInputError

#: The Table-4 grid: particle diameters (mm) and packing ratios tested, and their nine pairs.
DIAMETERS_MM = (0.1, 0.3, 0.5)
PACKINGS = (0.5, 0.9, 1.0)
KEYS = tuple((d, p) for d in DIAMETERS_MM for p in PACKINGS)


def configurations(keys):
    """Table-4 ``keys`` [(diameter_mm, Θ), …] as arrays (diameters in m, packing ratios), float64."""
    keys = list(keys)
    return np.array([k[0] * 1e-3 for k in keys], float), np.array([float(k[1]) for k in keys])


def load():
    """The paper's data as a dict (see the file's ``source`` notes)."""
    return json.loads(resources.files("pdjax").joinpath("data/paper_beam.json").read_text())


def table4(which="experiment"):
    """Visible Table 4 rows: {(diameter_mm, packing): [ζ modes 1–5]}; withheld rows omitted."""
    rows = load()["table4"][which]
    return {(float(d), int(p) / 100.0): v for d, by_p in rows.items() for p, v in by_p.items() if v is not None}


def log_error(predicted, measured):
    """Mean |log10(ζ_pred/ζ_exp)| over paired values (the accuracy metric)."""
    pairs = [(p, m) for p, m in zip(predicted, measured, strict=True)]
    if not pairs:
        raise PdjaxInputError("log_error needs at least one pair of values")
    for p, m in pairs:
        if not (p > 0 and m > 0):
            raise PdjaxInputError(f"damping ratios must be positive, got predicted {p} and measured {m}")
    return sum(abs(math.log10(p / m)) for p, m in pairs) / len(pairs)


def score(predictions, which="experiment"):
    """Metric per particle size and overall for ``predictions`` {(d_mm, Θ): [ζ1..ζ5]}.

    Only configurations with visible measurements count. **Returns** {"overall": …,
    "by_diameter": {d_mm: …}, "count": n}.
    """
    measured = table4(which)
    by_d, all_p, all_m = {}, [], []
    for key, exp in measured.items():
        if key not in predictions:
            continue
        by_d.setdefault(key[0], ([], []))
        by_d[key[0]][0].extend(predictions[key])
        by_d[key[0]][1].extend(exp)
        all_p.extend(predictions[key])
        all_m.extend(exp)
    return {"overall": log_error(all_p, all_m), "by_diameter": {d: log_error(p, m) for d, (p, m) in by_d.items()},
            "count": len(all_p)}
