"""Batched evaluation of many designs on the calibrated linearised route: one ``jit``
of ``lax.map`` over a chunk, (bounded memory, one compilation) and sharded over every device (docs/MODEL.md §16).

A *design* is a particle diameter (m) and packing Θ of tungsten carbide in every hole of
the paper's beam; its prediction is ζ of modes 1–5 at each of the three measurement
points, shape (3, 5), from one linearised FRF solve (``pdjax.model.linear``) and
``half_power_fit`` per point and mode, under a ``Closure`` (default: the shipped fit).

* **Chunks.** Designs are evaluated ``chunk`` at a time by one compiled
  ``lax.map`` over a fixed-size chunk (one design after another: a ``vmap`` was ~1.6×
  slower per design on CPU, its batched systems do not stay in cache); the last chunk is padded (with copies of the last
  design, dropped afterwards), so every call has the same shapes and nothing recompiles.
  Peak memory is that of one design's lines (~30 MB on the full 1 Hz grid).
* **Devices.** The chunk's batch axis is laid out over a ``Mesh`` of every device with
  ``NamedSharding(mesh, P("batch"))`` and each device maps over its slice
  (``jax.shard_map``); ``chunk`` is rounded up to a multiple of the device count. On one
  CPU, ``XLA_FLAGS=--xla_force_host_platform_device_count=N`` (set before jax is
  imported) splits it into N host devices.
* **Hosts.** Several processes (one per host) call ``jax.distributed.initialize`` first;
  ``jax.devices()`` is then the global device list and ``evaluate(..., mesh=global_mesh())``
  runs each chunk across all of them, every process passing the same designs and getting
  all the results (docs/MODEL.md §16 says what was tested).
"""

import functools
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from pdjax import paper
from pdjax._validate import PdjaxInputError
from pdjax.bed.material import TUNGSTEN_CARBIDE
from pdjax.bed.packing import ParticleBed
from pdjax.model.frf import half_power_fit
from pdjax.model.linear import linear_frf
from pdjax.paper.specimens import paper_beam
from pdjax.tasks import calibration

#: The Table-4 sweep: 3 diameters (mm) × 3 packings, each at the 3 measurement points.
DIAMETERS_MM, PACKINGS, TABLE4_KEYS = paper.DIAMETERS_MM, paper.PACKINGS, paper.KEYS


class Problem(eqx.Module):
    """Static data of the prediction: the beam, the modes' search bands and the lines."""

    beam: object
    bands: tuple = eqx.field(static=True)  # ((lo…), (hi…)) Hz, static search windows
    freqs: jax.Array  # Hz
    top_hz: float = eqx.field(static=True)  # last line, Hz

    @staticmethod
    @functools.cache
    def paper(resolution_hz=None, top_hz=None):
        """The paper's beam at the calibration's 1 Hz lines (or ``resolution_hz``), up to the
        end of mode 5's band (or ``top_hz``: a reduced grid for quick runs, which keeps only the
        modes whose band ends below it). Cached: the same
        arguments give the same object, so its compiled functions are reused."""
        beam = paper_beam()
        lo, hi = (tuple(float(x) for x in b) for b in calibration.beam_bands(beam))
        res = calibration.SETTINGS["resolution_hz"] if resolution_hz is None else resolution_hz
        top = hi[-1] if top_hz is None else float(top_hz)
        keep = [i for i in range(len(hi)) if hi[i] <= top]  # modes whose whole band is on the grid
        lo, hi = tuple(lo[i] for i in keep), tuple(hi[i] for i in keep)
        freqs = np.arange(0.5 * lo[0], top, res)
        return Problem(beam, (lo, hi), jnp.asarray(freqs), float(freqs[-1]))


def predict_one(closure, problem: Problem, diameter, packing, spectral=True):
    """ζ of modes 1–5 (those of ``problem.bands``) at measurement points #1–#3, shape (3, 5),
    for one design (traceable); ``spectral`` (static): the lines by eigen-expansion
    (``pdjax.model.linear.modal_response``; ~3× faster than the LU route, the same ζ to ~1e-11)."""
    s = calibration.SETTINGS
    system = calibration.system(closure, problem.beam, ParticleBed(TUNGSTEN_CARBIDE, diameter, packing))
    frf = linear_frf(system, problem.freqs, force_rms=s["force_rms_n"], band_hz=s["band_hz"],
                     iterations=s["iterations"], spectral=spectral)
    return jnp.stack([jnp.stack([half_power_fit(problem.freqs, frf[m], a, b)[1] for a, b in zip(*problem.bands)])
                      for m in range(frf.shape[0])])


def batched(closure, problem, diameters, packings):
    """``predict_one`` over a batch, one design after another (``lax.map``): a ``vmap``
    holds every design's lines at once (~50 MB of 8×8 systems for 9 designs) and ran
    ~1.6× slower per design on CPU."""
    return jax.lax.map(lambda dp: predict_one(closure, problem, dp[0], dp[1]), (diameters, packings))


#: Compiled functions per (problem, mesh): the beam and its lines are constants of the
#: computation (the beam must be concrete), the closure and the designs its arguments.
_COMPILED = {}


def _compiled(problem, mesh=None):
    key = (id(problem), mesh)
    if key not in _COMPILED:
        if mesh is None:
            fn = jax.jit(lambda c, d, p: batched(c, problem, d, p))
        else:
            fn = jax.jit(jax.shard_map(lambda c, d, p: batched(c, problem, d, p), mesh=mesh,
                                       in_specs=(P(), P("batch"), P("batch")), out_specs=P("batch"),
                                       check_vma=False))  # eqx.error_if inside: no varying-axis typing
        _COMPILED[key] = (problem, fn)  # the problem is kept alive with its functions
    return _COMPILED[key][1]


def predict_batch(closure, problem, diameters, packings):
    """ζ (designs, 3, 5) of a batch in one compiled ``lax.map`` (the single-device, unchunked path)."""
    return _compiled(problem)(closure, jnp.asarray(diameters), jnp.asarray(packings))


def default_mesh():
    """A one-axis ``Mesh`` ("batch") over every device JAX sees (all hosts' after
    ``jax.distributed.initialize``)."""
    return Mesh(np.array(jax.devices()), ("batch",))


def _put(x, mesh):
    """Place a host array (the same on every process) on ``mesh``, split over "batch"."""
    sharding = NamedSharding(mesh, P("batch"))
    if jax.process_count() == 1:
        return jax.device_put(x, sharding)
    return jax.make_array_from_callback(x.shape, sharding, lambda index: x[index])


def _fetch(x):
    """A (possibly multi-host) array as one NumPy array on every process."""
    if jax.process_count() == 1 or x.is_fully_addressable:
        return np.asarray(x)
    from jax.experimental import multihost_utils

    return np.asarray(multihost_utils.process_allgather(x, tiled=True))


def evaluate(diameters, packings, closure=None, problem=None, chunk=8, mesh=None, sharded=True):
    """ζ, shape (designs, 3 points, 5 modes), of every design (diameters m, packings Θ).

    **Arguments:** ``closure`` (default the shipped calibration); ``problem`` (default
    ``Problem.paper()``); ``chunk`` designs per compiled call (rounded up to a multiple of
    the device count; the last chunk is padded); ``mesh`` a one-axis ("batch") ``Mesh``
    (default every device); ``sharded=False`` runs each chunk as a plain ``jit(lax.map)``
    on the default device. The result does not depend on ``chunk`` or the devices (tested).
    """
    closure = calibration.load() if closure is None else closure
    problem = Problem.paper() if problem is None else problem
    d = np.atleast_1d(np.asarray(diameters, np.float64))
    p = np.atleast_1d(np.asarray(packings, np.float64))
    if d.shape != p.shape or d.ndim != 1 or d.size == 0:
        raise PdjaxInputError(f"diameters and packings must be equal-length 1-D sequences, got {d.shape} and {p.shape}")
    for value in d:  # concrete validation here: clear messages before anything is traced
        ParticleBed(TUNGSTEN_CARBIDE, float(value), 1.0)
    for value in p:
        ParticleBed(TUNGSTEN_CARBIDE, float(d[0]), float(value))
    mesh = default_mesh() if (sharded and mesh is None) else mesh
    width = mesh.devices.size if sharded else 1
    chunk = int(math.ceil(max(1, int(chunk)) / width) * width)  # fixed: no recompiles
    count = int(math.ceil(d.size / chunk))
    pad = count * chunk - d.size
    d = np.concatenate([d, np.full(pad, d[-1])])
    p = np.concatenate([p, np.full(pad, p[-1])])
    out = []
    for i in range(count):
        dc, pc = d[i * chunk:(i + 1) * chunk], p[i * chunk:(i + 1) * chunk]
        if sharded:
            z = _compiled(problem, mesh)(closure, _put(dc, mesh), _put(pc, mesh))
        else:
            z = predict_batch(closure, problem, jnp.asarray(dc), jnp.asarray(pc))
        out.append(_fetch(z))
    return np.concatenate(out)[:d.size - pad]


def table4_sweep(closure=None, problem=None, **kwargs):
    """The Table-4 sweep: the 9 (diameter, Θ) configurations × 3 measurement points = 27
    predictions of ζ modes 1–5, shape (9, 3, 5), as one batched evaluation."""
    d, p = paper.configurations(TABLE4_KEYS)
    kwargs.setdefault("chunk", 10)  # 9 configurations in one chunk (10: divisible by 1 or 2 devices)
    return evaluate(d, p, closure, problem, **kwargs)
