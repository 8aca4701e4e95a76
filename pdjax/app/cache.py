"""Persistent compilation cache of the ``pdjax`` command line (docs/MODEL.md §16).

The CLI keeps XLA executables between runs in ``cache_dir()``:
``$PDJAX_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/pdjax/jax``, else
``~/.cache/pdjax/jax``. ``PDJAX_NO_CACHE=1`` or ``pdjax --no-cache …`` turns it off.

JAX does not write executables that contain host callbacks to the cache, and
``eqx.error_if`` (pdjax's run-time range checks under ``jit``/``vmap``) is one. So when
``enable`` returns a folder (the cache is on), the CLI runs the command under
``pdjax._validate.traced_checks_as("nan")``: a failing traced check then returns NaN
instead of calling back to the host (the same as equinox's ``EQX_ON_ERROR=nan``, for
pdjax's checks only, and for that command only: nothing here sets a global). The CLI keeps its clear errors because it
validates every input eagerly, in Python, before anything is traced (``check_range`` on
concrete values, the bed's layer count in ``check_bed_in_hole``, the simulation's status
after an eager solve), and it reports any non-finite result.
"""

import os
import sys


def _private_folder(path):
    """Create ``path`` (and missing parents) readable by this user only, whatever the umask: it
    holds machine code. **Raises** ``OSError`` if it cannot be created or written."""
    missing = []
    head = os.path.abspath(path)
    while not os.path.exists(head):
        missing.append(head)
        head = os.path.dirname(head)
    for folder in reversed(missing):
        try:
            os.mkdir(folder, 0o700)
        except FileExistsError:  # another process made it meanwhile
            continue
        os.chmod(folder, 0o700)  # mkdir's mode is masked by the umask, never widened
    if not os.path.isdir(path) or not os.access(path, os.W_OK | os.X_OK):
        raise OSError(13, "not a writable folder")


def cache_dir():
    """The cache folder (not created)."""
    if os.environ.get("PDJAX_CACHE_DIR"):
        return os.environ["PDJAX_CACHE_DIR"]
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "pdjax", "jax")


def disabled(flag=False):
    """True if ``flag`` (``--no-cache``) or ``PDJAX_NO_CACHE`` is set to anything but 0/empty."""
    return bool(flag) or os.environ.get("PDJAX_NO_CACHE", "") not in ("", "0")


def active():
    """The cache folder JAX uses now (what ``enable`` set up), or None."""
    import jax

    return jax.config.jax_compilation_cache_dir if jax.config.jax_enable_compilation_cache else None


def enable(no_cache=False):
    """Switch the persistent cache on (unless ``disabled(no_cache)``); **returns** its folder
    or None. Call before the first compilation; it imports jax. With a folder, trace under
    ``traced_checks_as("nan")`` for the executables to be cached."""
    if disabled(no_cache):
        import jax

        jax.config.update("jax_enable_compilation_cache", False)
        return None
    import jax

    path = cache_dir()
    try:
        _private_folder(path)
    except OSError as exc:  # read-only or not creatable: run without it, say so once
        print(f"pdjax: warning: compilation cache {path} is not usable ({exc.strerror or exc}); running "
              "without it (set PDJAX_CACHE_DIR to a writable folder, or PDJAX_NO_CACHE=1)", file=sys.stderr)
        jax.config.update("jax_enable_compilation_cache", False)
        return None
    jax.config.update("jax_enable_compilation_cache", True)
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.1)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return path
