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


@contextlib.contextmanager
def folder_lock(path, wait=True, what="pdjax"):
    """Hold an exclusive advisory lock on the folder ``path`` itself (created; released when the
    block or the process ends). ``wait`` False: **raises** ``PdjaxInputError`` at once if another
    process holds it (``what`` names the holder)."""
    import fcntl

    from pdjax._validate import PdjaxInputError

    os.makedirs(path, exist_ok=True)
    fd = os.open(path, os.O_RDONLY)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except BlockingIOError:
            raise PdjaxInputError(f"--out = {str(path)!r} is in use by another {what}: wait for it or choose "
                                  "another folder") from None
        yield
    finally:
        os.close(fd)  # releases the lock


@contextlib.contextmanager
def staged_folder(path):
    """Yield a temporary folder inside ``path`` (created); on success move every file written
    there into ``path`` under its lock (``folder_lock``), on failure remove it: a set of result
    files appears whole or not at all (a full disk leaves the previous set, never part of a new
    one), and two processes writing the same folder leave one whole set, the later one."""
    import shutil

    os.makedirs(path, exist_ok=True)
    stage = tempfile.mkdtemp(prefix=".incomplete-", dir=path)
    try:
        yield stage
        with folder_lock(path):
            for name in sorted(os.listdir(stage)):
                os.replace(os.path.join(stage, name), os.path.join(path, name))
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def writable_folder(path, option="--out"):
    """Check, before any work, that ``path`` is or can become a folder this process may write:
    **raises** ``PdjaxInputError`` naming ``option`` and the reason."""
    from pdjax._validate import PdjaxInputError

    if not str(path).strip():
        raise PdjaxInputError(f"{option} = {path!r} must name a folder")
    if os.path.exists(path) and not os.path.isdir(path):
        raise PdjaxInputError(f"{option} = {path!r} is a file, not a folder")
    parent = os.path.abspath(path)
    while not os.path.exists(parent):
        parent = os.path.dirname(parent)
    if not os.path.isdir(parent):
        raise PdjaxInputError(f"{option} = {path!r}: {parent!r} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise PdjaxInputError(f"{option} = {path!r}: folder {parent!r} is not writable")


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


#: The JSON sidecar beside a folder's CSV files: the pdjax version, configuration and hash.
PROVENANCE = "provenance.json"


def write_csv(path, header, columns):
    """Write equal-length ``columns`` (sequence of 1-D arrays) under ``header``: one header line
    and numbers only, so a bare ``pandas.read_csv(path)`` reads it (units go in the names; the
    pdjax version, configuration and hash go beside it, ``write_provenance``).
    """
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(header)
    for row in zip(*[np.asarray(c) for c in columns]):
        writer.writerow([f"{v:.10g}" for v in row])
    write_text(path, buf.getvalue())


def write_provenance(folder, config):
    """``folder``/``PROVENANCE``: ``provenance(config)`` as JSON (atomically)."""
    write_json(os.path.join(folder, PROVENANCE), provenance(config))


#: Largest configuration file read, bytes: configurations are a few hundred bytes.
MAX_CONFIG_BYTES = 1 << 20


def read_toml(path):
    """The table of the TOML file ``path``; ``PdjaxInputError`` (a ``ValueError``) naming the
    file (and, for malformed TOML, the line and column) if it cannot be read, is larger than
    ``MAX_CONFIG_BYTES``, is not UTF-8 or cannot be parsed, nesting too deep for the parser
    included."""
    import tomllib

    from pdjax._validate import PdjaxInputError

    try:
        with open(path, "rb") as f:
            data = f.read(MAX_CONFIG_BYTES + 1)  # a bounded read: /dev/zero or a huge file stop here
    except OSError as exc:
        raise PdjaxInputError(f"config {path}: cannot read ({exc.strerror or exc})") from None
    if len(data) > MAX_CONFIG_BYTES:
        raise PdjaxInputError(f"config {path}: larger than the allowed {MAX_CONFIG_BYTES} bytes")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise PdjaxInputError(f"config {path}: not UTF-8 text (byte {exc.start}); a TOML file is expected") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise PdjaxInputError(f"config {path}: malformed TOML: {exc}") from None
    except RecursionError:  # tomllib recurses once per nested array or inline table
        raise PdjaxInputError(f"config {path}: malformed TOML: arrays or tables nested too deeply") from None


def short(value, limit=80):
    """``repr(value)`` cut to ``limit`` characters (with its length) for error messages."""
    text = repr(value)
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


def save_figure(fig, path):
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, format=os.path.splitext(path)[1].lstrip(".") or "png")


def _jsonable(x):
    if isinstance(x, np.generic | np.ndarray):
        return x.tolist()
    if hasattr(x, "tolist"):
        return np.asarray(x).tolist()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")
