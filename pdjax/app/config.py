"""The one checker of pdjax's TOML configurations: the design studies' (``read_config``) and
the command line's ``--config FILE.toml`` (``read_options``).

A configuration is a flat TOML table. Every error is one line (``PdjaxInputError``, a
``ValueError``) naming the file, the key, the value and what is allowed; a file that cannot
be read, malformed TOML or TOML nested too deeply for the parser is reported the same way
(``pdjax.io.read_toml``).
"""

import math

from pdjax import io
from pdjax._validate import PdjaxInputError


def _range(lo, hi, unit):
    return f"[{lo:g}, {hi:g}]" + (f" {unit}" if unit else "")


def _typed(where, key, value, kind):
    """``value`` as ``kind`` (an int where a float is expected becomes a float); bool is no number."""
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if not isinstance(value, kind) or (kind is not bool and isinstance(value, bool)):
        raise PdjaxInputError(f"{where}: key {key!r} must be {kind.__name__}, got {io.short(value)}")
    return value


def read_config(path, overrides, defaults, choices):
    """``defaults`` ({key: (default, type, lo, hi, unit)}) updated by the TOML file at ``path``
    and ``overrides``, every value checked (``choices`` {key: allowed values}; ``materials``,
    ``modes`` and ``band_hz`` by their meaning; ``band_hz`` may be [] where its default is).
    **Returns** ``(config, where)``. **Raises** ``PdjaxInputError`` (a ``ValueError``): one line
    naming the file, the key, the value, the allowed range and the unit."""
    from pdjax.bed.material import PARTICLE_MATERIALS

    where = f"config {path}" if path else "config"
    table = io.read_toml(path) if path is not None else {}
    table.update(overrides or {})
    config = {k: v[0] for k, v in defaults.items()}
    for key, value in table.items():
        if key not in defaults:
            raise PdjaxInputError(f"{where}: unknown key {key!r} (allowed: {', '.join(sorted(defaults))})")
        default, kind, lo, hi, unit = defaults[key]
        value = _typed(where, key, value, kind)
        if kind in (int, float) and not (lo <= value <= hi):
            raise PdjaxInputError(f"{where}: key {key!r} = {io.short(value)} is outside the allowed range "
                                  f"{_range(lo, hi, unit)}")
        if key in choices and value not in choices[key]:
            raise PdjaxInputError(f"{where}: key {key!r} = {io.short(value)} is not one of {list(choices[key])}")
        if key == "materials" and (not value or not all(isinstance(m, str) for m in value)
                                   or len(set(value)) < len(value) or any(m not in PARTICLE_MATERIALS for m in value)):
            raise PdjaxInputError(f"{where}: key 'materials' = {io.short(value)} must be a non-empty list of distinct "
                                  f"{sorted(PARTICLE_MATERIALS)}")
        if key in ("modes", "band_hz") and not (key == "band_hz" and value == [] == default):
            number = int if key == "modes" else int | float
            bad = [x for x in value if isinstance(x, bool) or not isinstance(x, number) or not lo <= x <= hi]
            too_many = key == "modes" and not bad and (len(value) > hi - lo + 1 or len(set(value)) < len(value))
            if bad or not value or too_many or (key == "band_hz" and (len(value) != 2 or value[0] >= value[1])):
                shape = "[lo, hi] with lo < hi" if key == "band_hz" else "a non-empty list of distinct mode numbers"
                raise PdjaxInputError(f"{where}: key {key!r} = {io.short(value)} must be {shape} in "
                                      f"{_range(lo, hi, unit)}")
        config[key] = value
    if "diameter_mm_min" in config and "diameter_mm_max" in config \
            and config["diameter_mm_min"] >= config["diameter_mm_max"]:
        raise PdjaxInputError(f"{where}: key 'diameter_mm_min' = {config['diameter_mm_min']!r} must be below "
                              f"'diameter_mm_max' = {config['diameter_mm_max']!r}")
    return config, where


def read_options(path, options, table=None):
    """The TOML file at ``path`` (or its parsed ``table``) as values of a command's options:
    ``options`` is {key: (type, choices)}, key the long option with ``_`` for ``-``, type
    ``bool`` for a flag, choices ``None`` or the allowed values. **Returns** {key: value} of
    the keys in the file (an int where a float is expected becomes a float). **Raises**
    ``PdjaxInputError``: one line naming the file and the key."""
    where = f"config {path}"
    table = io.read_toml(path) if table is None else table
    values = {}
    for key, value in table.items():
        if key not in options:
            raise PdjaxInputError(f"{where}: unknown key {key!r} (allowed: {', '.join(sorted(options))})")
        kind, allowed = options[key]
        value = _typed(where, key, value, kind)
        if kind is float and not math.isfinite(value):
            raise PdjaxInputError(f"{where}: key {key!r} = {io.short(value)} must be finite")
        if allowed is not None and value not in allowed:
            raise PdjaxInputError(f"{where}: key {key!r} = {io.short(value)} is not one of {list(allowed)}")
        values[key] = value
    return values
