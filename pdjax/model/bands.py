"""Where each mode's damping is looked for: search bands around the resonances and the
frequency lines that cover them (one place for every route and structure)."""

import math

import jax.numpy as jnp
import numpy as np

from pdjax._validate import PdjaxInputError
from pdjax.model.linear import matrices
from pdjax.model.system import ModalSystem


def mode_bands(frequencies_hz, merge=5e-3):
    """Search bands around each resonance: from the midpoints to the neighbouring modes.

    Ascending frequencies within a relative ``merge`` of their predecessor are one resonance
    (a square plate's repeated pair): each member gets the group's band, so the group is
    fitted once and its members report the same frequency and damping. **Returns**
    ``(lo, hi)``, one entry per frequency, Hz.
    """
    f = np.asarray(frequencies_hz, dtype=float)
    group = np.concatenate([[0], np.cumsum(f[1:] > f[:-1] * (1.0 + merge))])
    centre = np.array([f[group == g].mean() for g in range(group[-1] + 1)])
    if centre.size == 1:  # a single resonance: an octave around it
        return np.full(f.size, 0.5 * centre[0]), np.full(f.size, 1.5 * centre[0])
    edges = np.concatenate([[0.5 * centre[0]], 0.5 * (centre[1:] + centre[:-1]),
                            [centre[-1] + 0.5 * (centre[-1] - centre[-2])]])
    return edges[:-1][group], edges[1:][group]


def as_static(bands):
    """``(lo, hi)`` as tuples of Python floats: static data for ``jit`` (the search windows)."""
    return tuple(tuple(float(x) for x in b) for b in bands)


def lines(bands, resolution_hz):
    """Evenly spaced frequency lines (Hz) from half the lowest band's start to the top of the
    highest band, ``resolution_hz`` apart: the lines every linearised prediction solves."""
    lo, hi = bands
    return jnp.arange(0.5 * float(lo[0]), float(hi[-1]), resolution_hz)


def resonances(sys: ModalSystem, modes=8):
    """Undamped natural frequencies of the coupled structure–sphere system that track the
    first ``modes`` elastic modes, Hz (concrete; for placing the search bands).

    The coupled system's mass and stiffness are those of the linearised route (spheres on
    their gravity-preloaded contacts). Each elastic mode k is assigned the coupled mode with
    the largest share of its kinetic energy in modal coordinate k: the spheres shift the
    resonances (added mass, absorber coupling) by more than the half-spacing of close modes
    (a square plate's), so bands from the empty structure's frequencies would miss them.
    """
    mass, stiffness, _ = (np.asarray(a) for a in matrices(sys))
    scale = 1.0 / np.sqrt(np.diag(mass))  # the mass matrix is diagonal
    w2, v = np.linalg.eigh(stiffness * scale[:, None] * scale[None, :])
    r = sys.rigid_modes
    pick = np.argmax(v[r:r + modes] ** 2, axis=1)
    return np.sqrt(np.maximum(w2[pick], 0.0)) / (2.0 * math.pi)


def search_bands(sys: ModalSystem, modes, rule="modes", merge=None):
    """Search bands of a system's first ``modes`` elastic modes by ``rule``: ``"modes"``, on
    the system's own (uncoupled) natural frequencies, merging within 0.5 % (the beam's);
    ``"resonances"``, on the coupled ``resonances``, merging within 1 % (the plate's close
    pairs, which the spheres split and shift). **Returns** static ``(lo, hi)``."""
    if rule == "modes":
        return as_static(mode_bands(sys.elastic_frequencies_hz(modes), 5e-3 if merge is None else merge))
    if rule == "resonances":
        return as_static(mode_bands(resonances(sys, modes), 0.01 if merge is None else merge))
    raise PdjaxInputError(f"band rule = {rule!r} is not one of 'modes', 'resonances'")
