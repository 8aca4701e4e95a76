"""Result files: written atomically (temporary file in the same folder, then rename), so an
interrupted run leaves the old file or the new one, never a torn one. Every JSON result
records the pdjax version, the full configuration and its hash."""

import contextlib
import csv
import hashlib
import io
import json
import os
import tempfile

import numpy as np


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path next to ``path``; on success rename it over ``path``."""
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=os.path.splitext(path)[1], dir=folder)
    os.close(fd)
    try:
        yield tmp
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def write_text(path, text):
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8") as f:
        f.write(text)


def config_hash(config):
    """SHA-256 (first 16 hex digits) of the configuration's canonical JSON."""
    return hashlib.sha256(json.dumps(config, sort_keys=True).encode()).hexdigest()[:16]


def version():
    """pdjax's version: the installed distribution's (``pyproject.toml`` is the one place it is set)."""
    import importlib.metadata

    try:
        return importlib.metadata.version("pdjax")
    except importlib.metadata.PackageNotFoundError:  # source tree on the path, not installed
        return "unknown"


def provenance(config):
    return {"pdjax_version": version(), "config": config, "config_hash": config_hash(config)}


def write_json(path, obj):
    write_text(path, json.dumps(obj, indent=1, default=_jsonable) + "\n")


def write_csv(path, header, columns, config=None):
    """Write equal-length ``columns`` (sequence of 1-D arrays) under ``header``.

    With ``config``, a first comment line ``# {provenance JSON}`` records the pdjax version,
    the configuration and its hash (read with ``comment="#"`` in pandas or numpy).
    """
    buf = io.StringIO()
    if config is not None:
        buf.write("# " + json.dumps(provenance(config), sort_keys=True) + "\n")
    writer = csv.writer(buf)
    writer.writerow(header)
    for row in zip(*[np.asarray(c) for c in columns]):
        writer.writerow([f"{v:.10g}" for v in row])
    write_text(path, buf.getvalue())


def read_toml(path):
    """The table of the TOML file ``path``; ``PdjaxInputError`` (a ``ValueError``) naming the
    file (and, for malformed TOML, the line and column) if it cannot be read or parsed,
    nesting too deep for the parser included."""
    import tomllib

    from pdjax._validate import PdjaxInputError

    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except OSError as exc:
        raise PdjaxInputError(f"config {path}: cannot read ({exc.strerror or exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise PdjaxInputError(f"config {path}: malformed TOML: {exc}") from None
    except RecursionError:  # tomllib recurses once per nested array or inline table
        raise PdjaxInputError(f"config {path}: malformed TOML: arrays or tables nested too deeply") from None


def save_figure(fig, path):
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, format=os.path.splitext(path)[1].lstrip(".") or "png")


def _jsonable(x):
    if isinstance(x, np.generic | np.ndarray):
        return x.tolist()
    if hasattr(x, "tolist"):
        return np.asarray(x).tolist()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")
