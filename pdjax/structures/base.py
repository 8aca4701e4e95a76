"""The structure interface: what the particle coupling needs of a drilled structure.

A structure (``AbstractStructure``; ``Beam`` and ``Plate`` are its final classes) gives

* its **modes**: ``modes(count)`` → ``Modes``, the ``rigid_modes`` rigid-body modes first
  (omega 0), then ``count`` elastic ones, ascending, all mass-normalised with the empty
  drilled structure's mass (so the modal mass matrix is the identity);
* **deflection at points** (``deflection``; a point is x in m along a beam, (x, y) in m
  from a plate's corner) and the **values and slopes along a hole's axis**
  (``along_hole``, at axial coordinates s measured from the hole's start);
* its **holes** (``holes``, a fixed order) and the axis each runs along (``hole_axes``);
* the **bed volume** each filled hole carries (``bed_volumes``: a plate's crossing holes
  share their common volume);
* its **empty mass**, its **structural damping** ratio per elastic mode and its wall
  ``material``.

Code that needs a structure takes ``AbstractStructure`` and never asks which one it is.
"""

import abc

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from pdjax._validate import PdjaxInputError, check_range
from pdjax.bed.material import Material

#: Structural damping ratio of a structure whose own damping is not given: the order of the
#: paper's empty drilled beam (Table 3, 0.0006–0.003). Give measured values where known.
DEFAULT_STRUCTURAL_DAMPING = 1e-3


class Modes(eqx.Module):
    """The modes of a structure (``AbstractStructure.modes``).

    **Fields:** ``omega`` (rigid + elastic,) natural frequencies in rad/s, the rigid modes
    first with 0; ``shapes`` the structure's description of the mode shapes (a plate's Ritz
    coefficients (N², modes); ``None`` where the shapes are analytic, as a beam's);
    ``next_omega`` the first elastic mode left out (rad/s): a mode set that keeps one
    member of a repeated pair is rejected by the coupling.
    """

    omega: Float[Array, " k"]
    shapes: Array | None
    next_omega: Float[Array, ""]

    @property
    def count(self):
        return self.omega.shape[0]


class TestSetup(eqx.Module):
    """Where a test drives and measures a structure: an ``excitation`` point and the
    ``measurement`` points (beam: x in m, shapes () and (p,); plate: (x, y) in m, shapes
    (2,) and (p, 2))."""

    __test__ = False  # not a pytest class

    excitation: Array
    measurement: Array


class AbstractStructure(eqx.Module):
    """A drilled structure with longitudinal holes (see the module docstring)."""

    #: Rigid-body modes of the free structure (beam 2, plate 3).
    rigid_modes: eqx.AbstractClassVar[int]
    #: The structure's material (the particles' wall).
    material: eqx.AbstractVar[Material]
    #: Structural damping ratios given for the first elastic modes, (m,) (the last one
    #: holds for higher modes).
    damping: eqx.AbstractVar[Float[Array, " m"]]

    @abc.abstractmethod
    def holes(self) -> tuple:
        """Every hole (``Hole``), in the structure's fixed order."""

    @abc.abstractmethod
    def hole_axes(self) -> tuple:
        """One bool per hole (``holes`` order): True where the hole runs along x."""

    @abc.abstractmethod
    def modes(self, count: int) -> Modes:
        """The rigid modes and the first ``count`` (static) elastic modes."""

    @abc.abstractmethod
    def deflection(self, modes: Modes, points) -> Float[Array, "k p"]:
        """Deflection of each mode at ``points`` (m per √kg of modal coordinate), (modes, p)."""

    @abc.abstractmethod
    def along_hole(self, modes: Modes, hole, along_x, s) -> tuple:
        """Values and slopes (per m) of each mode on a hole's axis at axial coordinates
        ``s`` (m, (n,)); ``along_x`` the hole's axis flag (traced under ``vmap``).
        **Returns** ``(values, slopes)``, each (modes, n)."""

    @abc.abstractmethod
    def bed_volumes(self, holes, along_x, packings) -> Float[Array, " h"]:
        """Particle volume (m³) each of the filled ``holes`` carries at its packing ratio."""

    @abc.abstractmethod
    def check_points(self, points, name):
        """``points`` as an array after a range check (raises ``PdjaxInputError``)."""

    @abc.abstractmethod
    def default_setup(self) -> TestSetup:
        """The test points used when none are given."""

    @property
    @abc.abstractmethod
    def empty_mass(self):
        """Mass of the drilled structure without particles, kg."""

    def structural_damping(self, count: int):
        """Structural damping ratio of each of the first ``count`` elastic modes: the given
        values, the last one repeated for higher modes, (count,)."""
        given = jnp.atleast_1d(jnp.asarray(self.damping, jnp.float64))
        pad = jnp.full(max(count - given.shape[0], 0), given[-1])
        return jnp.concatenate([given, pad])[:count]


def spread_points(coords, score, count, spacing):
    """Indices of ``count`` candidate points (``coords``, (n, d) NumPy), taken in descending
    ``score``, each at least ``spacing`` (Euclidean, ``coords``' unit) from those taken before:
    test points off the modes' nodes and apart from each other."""
    coords = np.asarray(coords, dtype=float).reshape(len(score), -1)
    chosen = []
    for i in np.argsort(-np.asarray(score)):
        if all(np.linalg.norm(coords[i] - coords[j]) >= spacing for j in chosen):
            chosen.append(int(i))
            if len(chosen) == count:
                break
    return chosen


def check_damping(damping, name="structural_damping"):
    """Structural damping ratios in [0, 1), as a float64 array (1-D)."""
    value = jnp.atleast_1d(jnp.asarray(damping, jnp.float64))
    if value.ndim != 1 or value.shape[0] == 0:
        raise PdjaxInputError(f"{name} must be a number or a list of numbers, one per elastic mode")
    return check_range(value, name, 0.0, 1.0, hi_open=True)
