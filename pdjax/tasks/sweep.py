"""A labelled sweep of the linear route over the design (``pdjax sweep``): ζ, its uncertainty and
the resonance frequency at every measurement point and mode, for every combination of particle
diameter, packing and force level, under the shipped calibrated contact closure.

Each design is one compiled program (the structure's search bands are static, so the beam
compiles once; the plate's bands follow its coupled resonances and may recompile). ζ and f come
from ``response.point_fits`` at each point; ``zeta_std`` is the closure's Laplace covariance
propagated by the delta method (``calibration.delta_std``).
"""

import functools
import itertools
import time

import jax
import jax.numpy as jnp
import numpy as np

from pdjax.bed.material import PARTICLE_MATERIALS
from pdjax.bed.packing import ParticleBed
from pdjax.model.bands import lines, search_bands
from pdjax.model.linear import linear_responses
from pdjax.model.response import point_fits
from pdjax.paper.specimens import PROTOCOLS, specimen, specimen_system
from pdjax.tasks import calibration

#: The variables of a sweep, each over (diameter, packing, force, point, mode).
VARIABLES = ("zeta", "zeta_std", "frequency_hz")
#: Line spacing (Hz) and shear fixed-point passes: those of ``pdjax damping``'s linear route.
RESOLUTION_HZ, ITERATIONS = 0.5, 4
#: Largest number of designs in one sweep.
MAX_DESIGNS = 10_000


@functools.cache
def _predictor(structure, material, bands):
    """The jitted prediction of one design on ``structure`` with particles of ``material`` (a
    name): (d m, Θ, force N RMS) → (value, std) of (ζ, f), each (points, modes), with ``bands``
    static."""
    protocol = PROTOCOLS[structure]
    material = PARTICLE_MATERIALS[material]
    freqs = lines(bands, RESOLUTION_HZ)
    theta, covariance = calibration.shipped_covariance()
    built = specimen(structure)  # concrete: its checks run while tracing

    def predict(closure_theta, diameter, packing, force):
        closure = calibration.from_unconstrained(closure_theta)
        sys = specimen_system(structure, ParticleBed(material, diameter, packing), structure=built,
                              **closure.parameters())
        acc, xq = linear_responses(sys, freqs, force_rms=force, iterations=ITERATIONS)
        fits = [point_fits(sys, freqs, bands, acc, xq, p) for p in range(protocol.points)]
        return jnp.stack([z for _, z, _ in fits]), jnp.stack([f for f, _, _ in fits])

    @jax.jit
    def run(diameter, packing, force):
        return calibration.delta_std(lambda t: predict(t, diameter, packing, force), theta, covariance)

    return run


def sweep(structure, diameters_mm, packings, forces_n, material, progress=None):
    """ζ, ``zeta_std`` and ``frequency_hz`` over the grid, as arrays of shape (diameters,
    packings, forces, points, modes). ``material`` a name of ``PARTICLE_MATERIALS``;
    ``progress(done, total, seconds)`` after each design."""
    protocol = PROTOCOLS[structure]
    shape = (len(diameters_mm), len(packings), len(forces_n), protocol.points, protocol.reported_modes)
    out = {name: np.full(shape, np.nan) for name in VARIABLES}
    start = time.time()
    total, done = len(diameters_mm) * len(packings) * len(forces_n), 0
    for (i, d), (j, packing) in itertools.product(enumerate(diameters_mm), enumerate(packings)):
        bed = ParticleBed(PARTICLE_MATERIALS[material], d * 1e-3, packing)
        system = specimen_system(structure, bed)  # concrete: the search bands (the force does not move them)
        predict = _predictor(structure, material, search_bands(system, protocol.reported_modes, protocol.band_rule))
        for k, force in enumerate(forces_n):
            (zeta, freq), (zeta_std, _) = predict(jnp.asarray(d * 1e-3), jnp.asarray(float(packing)),
                                                  jnp.asarray(float(force)))
            out["zeta"][i, j, k], out["zeta_std"][i, j, k], out["frequency_hz"][i, j, k] = (
                np.asarray(zeta), np.asarray(zeta_std), np.asarray(freq))
            done += 1
            if progress is not None:
                progress(done, total, time.time() - start)
    return out


def dataset(values, diameters_mm, packings, forces_n, attrs, swept_force):
    """The sweep as an ``xarray.Dataset`` over (``diameter_mm``, ``packing``[, ``force_rms_n``],
    ``point``, ``mode``) with ``attrs`` (the provenance)."""
    import xarray as xr

    points, modes = values["zeta"].shape[-2:]
    coords = {"diameter_mm": np.asarray(diameters_mm, float), "packing": np.asarray(packings, float),
              "force_rms_n": np.asarray(forces_n, float), "point": np.arange(1, points + 1),
              "mode": np.arange(1, modes + 1)}
    dims = ("diameter_mm", "packing", "force_rms_n", "point", "mode")
    data = {name: (dims, values[name]) for name in VARIABLES}
    ds = xr.Dataset(data, coords=coords, attrs=attrs)
    ds["zeta"].attrs.update(long_name="modal damping ratio (half-power)", units="1")
    ds["zeta_std"].attrs.update(long_name="1-sigma uncertainty of zeta from the calibrated closure", units="1")
    ds["frequency_hz"].attrs.update(long_name="resonance frequency", units="Hz")
    return ds if swept_force else ds.isel(force_rms_n=0)
