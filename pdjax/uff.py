"""Frequency-response functions in the universal file format (UFF, dataset 58), the exchange
format of test-lab software, through the ``pyuff`` package.

``write_frf`` writes one type-58 accelerance set per measurement point (and a coherence set
per point where there is one) after a type-164 set declaring SI units; ``read_frf`` reads
every FRF set of a file back as accelerance in (m/s²)/N, converting mobility and receptance
sets and the file's units (its type-164 set) to it.
"""

import dataclasses

import numpy as np

from pdjax import io
from pdjax._validate import PdjaxInputError

#: Dataset-58 function types.
FRF, COHERENCE = 4, 6
#: Dataset-58 specific data types: of the ordinate (response) and of its denominator.
DISPLACEMENT, VELOCITY, ACCELERATION, FORCE = 8, 11, 12, 13
#: The power of jω that turns each response type per unit force into accelerance.
_TO_ACCELERANCE = {DISPLACEMENT: 2, VELOCITY: 1, ACCELERATION: 0}
_UNITS = {DISPLACEMENT: ("m", 1), VELOCITY: ("m/s", 1), ACCELERATION: ("m/s^2", 1)}


@dataclasses.dataclass(frozen=True)
class FrfSet:
    """One FRF of a universal file: its position among the file's FRF sets (``index``,
    1-based), first ID line ``name``, response and reference node and direction, the
    frequencies ``freqs_hz`` and the ``accelerance`` (complex, (m/s²)/N)."""

    index: int
    name: str
    response_node: int
    response_direction: int
    reference_node: int
    reference_direction: int
    freqs_hz: np.ndarray
    accelerance: np.ndarray


def _set(name, description, function, data, freqs_hz, node, reference_node, direction, ordinate):
    label, length = _UNITS.get(ordinate, ("NONE", 0))
    return {
        "type": 58, "binary": 0, "id1": name[:80], "id2": description[:80], "id3": "pdjax " + io.version(),
        "id4": "", "id5": "", "func_type": function, "func_id": 0, "ver_num": 0, "load_case_id": 0,
        "rsp_ent_name": "pdjax", "rsp_node": int(node), "rsp_dir": direction,
        "ref_ent_name": "pdjax", "ref_node": int(reference_node), "ref_dir": direction,
        "ord_data_type": 6 if np.iscomplexobj(data) else 4, "abscissa_spacing": 1, "z_axis_value": 0.0,
        "data": np.asarray(data), "x": np.asarray(freqs_hz, dtype=float),
        "abscissa_spec_data_type": 18, "abscissa_len_unit_exp": 0, "abscissa_force_unit_exp": 0,
        "abscissa_temp_unit_exp": 0, "abscissa_axis_lab": "Frequency", "abscissa_axis_units_lab": "Hz",
        "ordinate_spec_data_type": ordinate, "ordinate_len_unit_exp": length, "ordinate_force_unit_exp": 0,
        "ordinate_temp_unit_exp": 0, "ordinate_axis_lab": "Acceleration" if function == FRF else "Coherence",
        "ordinate_axis_units_lab": label,
        "orddenom_spec_data_type": FORCE if function == FRF else 0, "orddenom_len_unit_exp": 0,
        "orddenom_force_unit_exp": 1 if function == FRF else 0, "orddenom_temp_unit_exp": 0,
        "orddenom_axis_lab": "Force" if function == FRF else "NONE",
        "orddenom_axis_units_lab": "N" if function == FRF else "NONE",
        "z_axis_spec_data_type": 0, "z_axis_len_unit_exp": 0, "z_axis_force_unit_exp": 0,
        "z_axis_temp_unit_exp": 0, "z_axis_axis_lab": "NONE", "z_axis_axis_units_lab": "NONE",
    }


def write_frf(path, freqs_hz, accelerance, coherence=None, names=None, description="", reference_node=0,
              direction=3):
    """Write the accelerance (complex, (m/s²)/N, shape (points, lines)) at ``freqs_hz``
    (evenly spaced, Hz) to the universal file ``path``, atomically: a type-164 set (SI
    units), then per point a type-58 FRF set (response node = the point's number, 1-based;
    ``names`` its first ID line, default "point K") and, with ``coherence`` (points, lines),
    a type-58 coherence set. ``description`` goes to every set's second ID line;
    ``reference_node`` is the excitation's node and ``direction`` the UFF direction code
    of response and force (3: +Z)."""
    import pyuff

    h = np.atleast_2d(np.asarray(accelerance))
    f = np.asarray(freqs_hz, dtype=float)
    if h.shape[1] != f.size:
        raise PdjaxInputError(f"accelerance has {h.shape[1]} lines but freqs_hz has {f.size}")
    steps = np.diff(f)
    if f.size < 2 or not np.allclose(steps, steps[0], rtol=1e-9, atol=0.0):
        raise PdjaxInputError("freqs_hz must be evenly spaced (the universal file's abscissa)")
    names = [f"point {k + 1}" for k in range(h.shape[0])] if names is None else list(names)
    sets = [{"type": 164, "units_code": 1, "units_description": "SI", "temp_mode": 1, "length": 1.0,
             "force": 1.0, "temp": 1.0, "temp_offset": 273.15}]
    for k in range(h.shape[0]):
        sets.append(_set(names[k], description, FRF, h[k].astype(complex), f, k + 1, reference_node, direction,
                         ACCELERATION))
        if coherence is not None:
            sets.append(_set(names[k] + " coherence", description, COHERENCE,
                             np.asarray(coherence[k], dtype=float), f, k + 1, reference_node, direction, 0))
    with io.atomic_path(path) as tmp:
        pyuff.UFF(tmp).write_sets(sets, mode="overwrite")


def _units(sets):
    """(length, force) factors from the file's units to SI (its type-164 set; 1 if none)."""
    for s in sets:
        if s.get("type") == 164:
            return float(s.get("length", 1.0)), float(s.get("force", 1.0))
    return 1.0, 1.0


def read_frf(path, option="path"):
    """Every FRF (dataset 58, function type 4) of the universal file ``path`` as a list of
    ``FrfSet``, in accelerance (m/s²)/N: mobility and receptance sets are multiplied by jω
    and (jω)², the file's length and force units (its type-164 set) converted to SI. A set
    whose ordinate is not a motion per unit force is an error naming it (and ``option``, the
    input that gave ``path``)."""
    import os

    import pyuff

    if not os.path.isfile(path):
        raise PdjaxInputError(f"{option} = {path!r}: no such file")
    try:
        sets = pyuff.UFF(path).read_sets()
    except Exception as err:  # pyuff raises bare Exceptions on malformed files
        raise PdjaxInputError(f"{option} = {path!r} is not a readable universal file ({err})") from None
    sets = [sets] if isinstance(sets, dict) else list(sets)
    length, force = _units(sets)
    out = []
    for s in sets:
        if s.get("type") != 58 or s.get("func_type") != FRF:
            continue
        name = str(s.get("id1", "")).strip()
        ordinate, denominator = s.get("ordinate_spec_data_type"), s.get("orddenom_spec_data_type")
        if ordinate not in _TO_ACCELERANCE or denominator != FORCE:
            raise PdjaxInputError(f"{option} = {path!r}: FRF set {len(out) + 1} ({name!r}): ordinate data type "
                                  f"{ordinate} over {denominator}; allowed: displacement (8), velocity (11) "
                                  f"or acceleration (12) per force (13)")
        f = np.asarray(s["x"], dtype=float)
        h = np.asarray(s["data"]).astype(complex) * (2j * np.pi * f) ** _TO_ACCELERANCE[ordinate] * length / force
        out.append(FrfSet(len(out) + 1, name, int(s.get("rsp_node", 0)), int(s.get("rsp_dir", 0)),
                          int(s.get("ref_node", 0)), int(s.get("ref_dir", 0)), f, h))
    if not out:
        raise PdjaxInputError(f"{option} = {path!r} holds no FRF (dataset 58, function type 4)")
    return out
