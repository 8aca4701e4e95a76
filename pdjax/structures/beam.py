"""Free–free Euler–Bernoulli beam with longitudinal holes (paper Sections 6.1 and 7).

Analytic free–free modes (two rigid-body modes and the bending modes), section properties
of the drilled rectangular section, an effective modulus calibrated to measured
frequencies, and the particles as mass without stiffness.
"""

import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from pdjax._validate import check_range, concrete
from pdjax.bed.material import STEEL, Material
from pdjax.structures.base import DEFAULT_STRUCTURAL_DAMPING, AbstractStructure, Modes, TestSetup, check_damping


def _free_free_roots(count):
    """β_n L of cos(βL) cosh(βL) = 1, n = 1…count (Newton on the exact equation)."""
    roots = []
    for n in range(1, count + 1):
        z = (n + 0.5) * math.pi
        for _ in range(50):
            # f = cos z − 1/cosh z (same roots, well scaled)
            f = math.cos(z) - 1.0 / math.cosh(z)
            df = -math.sin(z) + math.tanh(z) / math.cosh(z)
            z -= f / df
        roots.append(z)
    return np.array(roots)


class Section(eqx.Module):
    """Rectangular section ``width`` × ``height`` (m) with circular ``holes`` removed.

    ``holes`` is a tuple of ``Hole`` (their ``offset`` is the height of the hole's axis
    above the mid-plane, ``lateral`` its position from the centre line).
    """

    width: Float[Array, ""]
    height: Float[Array, ""]
    holes: tuple

    def __init__(self, width, height, holes=(), min_wall=0.5e-3):
        self.width = check_range(width, "section width", 0.0, lo_open=True, unit="m")
        self.height = check_range(height, "section height", 0.0, lo_open=True, unit="m")
        self.holes = tuple(holes)
        for i, h in enumerate(self.holes):
            check_range(0.5 * self.height - (jnp.abs(h.offset) + h.radius), f"hole {i} wall (top/bottom)",
                        min_wall, unit="m")
            check_range(0.5 * self.width - (jnp.abs(h.lateral) + h.radius), f"hole {i} wall (side)",
                        min_wall, unit="m")
            for j in range(i):
                o = self.holes[j]
                gap = jnp.hypot(h.offset - o.offset, h.lateral - o.lateral) - h.radius - o.radius
                check_range(gap, f"wall between holes {j} and {i}", min_wall, unit="m")

    @property
    def area(self):
        return self.width * self.height - sum(math.pi * h.radius**2 for h in self.holes)

    @property
    def neutral_axis(self):
        """Height of the drilled section's centroid above the mid-plane, m."""
        return -sum(math.pi * h.radius**2 * h.offset for h in self.holes) / self.area

    @property
    def second_moment(self):
        """Second moment of area about the drilled section's own neutral axis, m⁴."""
        zn = self.neutral_axis
        solid = self.width * self.height**3 / 12.0 + self.width * self.height * zn**2
        return solid - sum(math.pi * h.radius**4 / 4.0 + math.pi * h.radius**2 * (h.offset - zn) ** 2
                           for h in self.holes)


class Beam(AbstractStructure):
    """A free–free beam of constant section.

    **Fields:** ``length`` (m); ``section``; ``material``; ``modulus_scale`` the factor
    on Young's modulus that calibrates Euler–Bernoulli theory to measured frequencies
    (1 = nominal; see ``calibrated_modulus_scale``); ``damping`` the structural damping
    ratio of the elastic modes (one value, or one per mode from the first, the last holding
    for higher modes; default ``DEFAULT_STRUCTURAL_DAMPING``).
    """

    length: Float[Array, ""]
    section: Section
    material: Material
    modulus_scale: Float[Array, ""]
    damping: Float[Array, " m"]
    rigid_modes = 2

    def __init__(self, length, section, material=STEEL, modulus_scale=1.0, damping=DEFAULT_STRUCTURAL_DAMPING):
        self.length = check_range(length, "beam length", 0.0, lo_open=True, unit="m")
        self.section = section
        self.material = material
        self.modulus_scale = check_range(modulus_scale, "modulus_scale", 0.0, lo_open=True)
        self.damping = check_damping(damping)

    @property
    def mass_per_length(self):
        return self.material.density * self.section.area

    @property
    def empty_mass(self):
        return self.mass_per_length * self.length

    @property
    def bending_stiffness(self):
        return self.modulus_scale * self.material.youngs_modulus * self.section.second_moment

    def bending_frequencies(self, count, added_mass_per_length=0.0):
        """First ``count`` elastic natural frequencies with a uniform added mass, Hz."""
        beta = jnp.asarray(_free_free_roots(count)) / self.length
        mu = self.mass_per_length + added_mass_per_length
        return beta**2 * jnp.sqrt(self.bending_stiffness / mu) / (2.0 * math.pi)

    def holes(self):
        return self.section.holes

    def hole_axes(self):
        return (True,) * len(self.section.holes)

    def modes(self, count):
        omega = 2.0 * math.pi * self.bending_frequencies(count + 1)
        return Modes(jnp.concatenate([jnp.zeros(2), omega[:count]]), None, omega[count])

    def _shapes(self, modes, x):
        """Mass-normalised rigid (2) and bending shapes and slopes at ``x`` (m)."""
        x = jnp.asarray(x, jnp.float64)
        length = self.length
        phi, dphi, _ = free_free_shapes(x, length, modes.count - 2)
        norm = 1.0 / jnp.sqrt(self.empty_mass)
        one = jnp.ones_like(x)
        rot = jnp.sqrt(12.0) / length
        shapes = jnp.concatenate([jnp.stack([one, rot * (x - 0.5 * length)]), phi]) * norm
        slopes = jnp.concatenate([jnp.stack([0.0 * one, rot * one]), dphi]) * norm
        return shapes, slopes

    def deflection(self, modes, points):
        return self._shapes(modes, points)[0]

    def along_hole(self, modes, hole, along_x, s):
        return self._shapes(modes, s)

    def bed_volumes(self, holes, along_x, packings):
        return jnp.stack([p * math.pi * h.radius**2 * h.fill_length for h, p in zip(holes, packings)])

    def check_points(self, points, name):
        length = concrete(self.length)  # None when the beam is built under tracing (design optimisation)
        points = jnp.asarray(points, jnp.float64)
        check_range(points, name, 0.0, math.inf if length is None else float(length), unit="m")
        return points

    def default_setup(self):
        """The paper's points as fractions of the length: force 2 % from one end, response at
        98 %, 74 % and 26 % (off the nodes of modes 1–5)."""
        return TestSetup(0.02 * self.length, jnp.asarray([0.98, 0.74, 0.26]) * self.length)


def free_free_shapes(x, length, count):
    """Free–free bending mode shapes and their first two derivatives at ``x``.

    Classical normalisation ∫₀ᴸ φ² dx = L (φ = 2 at the free ends), written in a form that
    stays accurate for high modes (no cosh − sinh cancellation). **Returns**
    ``(phi, dphi, ddphi)``, each of shape (count, *x.shape), in 1, 1/m and 1/m².
    """
    bl = jnp.asarray(_free_free_roots(count))
    bL = bl.reshape((-1,) + (1,) * jnp.ndim(x))
    beta = bL / length
    sigma = (jnp.cosh(bL) - jnp.cos(bL)) / (jnp.sinh(bL) - jnp.sin(bL))
    one_minus_sigma = (-jnp.exp(-bL) - jnp.sin(bL) + jnp.cos(bL)) / (jnp.sinh(bL) - jnp.sin(bL))
    bx = beta * x
    grow = 0.5 * one_minus_sigma * jnp.exp(bx)  # (1 − σ)/2 e^{βx}, bounded
    decay = 0.5 * (1.0 + sigma) * jnp.exp(-bx)
    c, s = jnp.cos(bx), jnp.sin(bx)
    phi = c - sigma * s + decay + grow
    dphi = beta * (-s - sigma * c - decay + grow)
    ddphi = beta**2 * (-c + sigma * s + decay + grow)
    return phi, dphi, ddphi


def calibrated_modulus_scale(beam: Beam, measured_hz, solid_section: Section):
    """Least-squares (in log frequency) modulus factor matching measured solid-beam modes.

    Euler–Bernoulli frequencies scale as √E, so the factor is exp(2·mean ln(f_meas/f_EB))
    over the given modes, computed on the solid section. **Returns** the dimensionless scale.
    """
    solid = Beam(beam.length, solid_section, beam.material, 1.0)
    measured = jnp.asarray(measured_hz)
    nominal = solid.bending_frequencies(measured.shape[0])
    return jnp.exp(2.0 * jnp.mean(jnp.log(measured / nominal)))
