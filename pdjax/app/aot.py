"""Ahead-of-time compiled commands (docs/MODEL.md §16): a command's whole traced computation,
exported with ``jax.export`` and kept in the compilation cache's folder beside a small JSON
record of the concrete values the command computed around it.

Tracing pdjax's routes (the fixed point, its implicit derivative, the delta method) takes
seconds, more than XLA's compilation, which the persistent cache already keeps; an exported
function is StableHLO and is only compiled (from the persistent cache) when called. An entry
is keyed by the command's options and a fingerprint of pdjax's own source and data files and
of the jax and jaxlib versions, so any change to either makes a new entry; a missing,
unreadable or damaged entry is rebuilt, never trusted. Entries are written atomically.
"""

import functools
import hashlib
import json
import os

#: Bump when the layout of an entry changes.
SCHEMA = 1


@functools.cache
def fingerprint():
    """SHA-256 of pdjax's ``.py`` and ``.json`` files (paths and bytes) and the jax and jaxlib
    versions: an entry made by other code or another JAX is never used."""
    import jax
    import jaxlib

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    digest = hashlib.sha256(f"{jax.__version__} {jaxlib.__version__} {SCHEMA}".encode())
    for folder, subfolders, files in os.walk(root):
        subfolders.sort()
        for name in sorted(files):
            if name.endswith((".py", ".json")):
                path = os.path.join(folder, name)
                digest.update(os.path.relpath(path, root).encode())
                with open(path, "rb") as f:
                    digest.update(f.read())
    return digest.hexdigest()


def entry(folder, name, config):
    """The path stem (no suffix) of command ``name``'s entry for ``config`` (a JSON-able dict) in ``folder``."""
    text = json.dumps({"config": config, "source": fingerprint()}, sort_keys=True, default=repr)
    return os.path.join(folder, f"{name}-{hashlib.sha256(text.encode()).hexdigest()[:32]}")


def load(stem):
    """``(record, exported)`` of the entry at ``stem``, or None if it is missing or cannot be
    read back whole (it is then rebuilt by ``save``)."""
    import jax

    try:
        with open(stem + ".json", encoding="utf-8") as f:
            record = json.load(f)
        with open(stem + ".jaxexport", "rb") as f:
            exported = jax.export.deserialize(bytearray(f.read()))
    except Exception:  # missing, truncated or foreign bytes: whatever the deserialiser raises
        return None
    return record, exported


def save(stem, record, fn, *args):
    """Export ``jax.jit(fn)`` at ``args``, write it and ``record`` at ``stem`` (atomically, the
    function first, so a record never names a missing function); **returns** the exported
    function, or None if ``fn`` cannot be exported (a host callback in it: the caller then
    compiles it as usual). A folder that cannot be written leaves the command to run without
    an entry."""
    import jax

    from pdjax import io

    try:
        exported = jax.export.export(jax.jit(fn))(*args)
    except Exception:  # noqa: BLE001 (an error of fn itself comes back when the caller traces it)
        return None
    try:
        with io.atomic_path(stem + ".jaxexport") as tmp, open(tmp, "wb") as f:
            f.write(exported.serialize())
        io.write_json(stem + ".json", record)
    except OSError:
        pass
    return exported
