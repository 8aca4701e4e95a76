"""pdjax: differentiable particle-damping models for beams and plates.

**Float64.** Every physical quantity in pdjax is SI and double precision, so pdjax needs
JAX's float64 mode. Importing pdjax changes no global state: switch it on yourself, before
importing pdjax's modules or creating any array:

    import jax
    jax.config.update("jax_enable_x64", True)   # or set JAX_ENABLE_X64=1 in the environment

    from pdjax import ParticleBed, TUNGSTEN_CARBIDE, paper

Without it, building a structure, a bed or a material (which pdjax's modules do on import)
raises ``PdjaxInputError`` naming the fix. The ``pdjax`` command line switches it on itself.

**Threads.** JAX's CPU eigen-decompositions and small inverses call SciPy's OpenBLAS, whose
threads compete with XLA's own for the cores: one prediction took 34–88 ms instead of
10–11 ms with another job running on a 2-core machine (docs/MODEL.md §16). The ``pdjax``
command line sets ``OPENBLAS_NUM_THREADS=1`` (unless it is set already) before NumPy loads;
in your own programs, set it in the environment before importing NumPy, SciPy or JAX.

The names re-exported here (``ParticleBed``, ``Hole``, the materials, ``PdjaxInputError``,
``__version__``) and the subpackages (``pdjax.paper``, ``pdjax.model``, …) are imported on
first access, so ``import pdjax`` alone loads neither JAX nor NumPy.

The package is laid out as the pipeline, each layer importing only the ones before it:
the leaf modules (``io``: atomic result files with provenance) < ``bed`` (the particles)
< ``structures`` (beam, plate) < ``model`` (coupling, linearised route, simulation, damping)
< ``paper`` (the reference paper's data and specimens) < ``tasks`` (calibration, the main
job, design, sweeps) < ``app`` (the command line).
"""

import importlib
import pkgutil

#: Re-exported name: the module that defines it (imported on first access).
_EXPORTS = {
    "PdjaxInputError": "pdjax._validate",
    "ALUMINIUM": "pdjax.bed.material",
    "STAINLESS_STEEL": "pdjax.bed.material",
    "STEEL": "pdjax.bed.material",
    "TUNGSTEN_CARBIDE": "pdjax.bed.material",
    "Material": "pdjax.bed.material",
    "internal_friction": "pdjax.bed.material",
    "Hole": "pdjax.bed.packing",
    "ParticleBed": "pdjax.bed.packing",
}

#: The public subpackages and modules, found on disk (nothing imported): ``__all__`` names
#: them, so the API reference (``python -m pdoc pdjax``) walks them.
_SUBPACKAGES = sorted(m.name for m in pkgutil.iter_modules(__path__) if not m.name.startswith("_"))

__all__ = [*_EXPORTS, *_SUBPACKAGES]


def __getattr__(name):
    if name == "__version__":  # pyproject.toml's, read from the installed distribution
        from pdjax.io import version

        value = version()
    elif name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
    elif name in _SUBPACKAGES:
        value = importlib.import_module(f"pdjax.{name}")
    else:
        raise AttributeError(f"module 'pdjax' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__) | {"__version__"})
