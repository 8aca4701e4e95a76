"""Euler–Bernoulli beam with longitudinal holes (paper Sections 6.1 and 7), free–free (the
paper's test), clamped–free, pinned–pinned or clamped–clamped.

Analytic modes (the rigid-body modes a free–free beam has, and the bending modes of any pair
of end conditions), section properties of the drilled rectangular section, an effective
modulus calibrated to measured frequencies, and the particles as mass without stiffness.
"""

import functools
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from pdjax._validate import PdjaxInputError, check_range, concrete
from pdjax.bed.material import STEEL, Material
from pdjax.structures.base import (
    DEFAULT_STRUCTURAL_DAMPING,
    AbstractStructure,
    Modes,
    TestSetup,
    check_damping,
    spread_points,
)

#: The beam's boundary conditions, as (end at x = 0, end at x = L): a free end carries no
#: moment and no shear force, a clamped one neither deflects nor turns, a pinned one does not
#: deflect and carries no moment.
BOUNDARIES = {"free-free": ("free", "free"), "clamped-free": ("clamped", "free"),
              "pinned-pinned": ("pinned", "pinned"), "clamped-clamped": ("clamped", "clamped")}
#: Which derivatives of the deflection vanish at each kind of end.
_END_CONDITIONS = {"free": (2, 3), "clamped": (0, 1), "pinned": (0, 2)}
#: Beam theories: Euler–Bernoulli (plane sections stay normal to the axis) or Timoshenko
#: (with shear deformation and rotary inertia, by Rayleigh–Ritz on the beam functions).
THEORIES = ("euler-bernoulli", "timoshenko")
#: Beam functions beyond the modes kept in a Timoshenko beam's Ritz basis.
TIMOSHENKO_EXTRA = 12


def shear_coefficient(poisson_ratio):
    """Timoshenko shear coefficient κ of a rectangular section, 10(1 + ν)/(12 + 11ν) (Cowper,
    J. Appl. Mech. 33, 1966)."""
    return 10.0 * (1.0 + poisson_ratio) / (12.0 + 11.0 * poisson_ratio)


def _derivatives(xi, big):
    """Rows d^p/dξ^p (p = 0…3) of the basis cos ξ, sin ξ, e^{−ξ}, e^{ξ−B} at ξ (4 × 4)."""
    c, s, decay, grow = math.cos(xi), math.sin(xi), math.exp(-xi), math.exp(xi - big)
    return np.array([[c, s, decay, grow], [-s, c, -decay, grow], [-c, -s, decay, grow], [s, -c, -decay, grow]])


def _end_matrix(big, ends):
    """The four end conditions on the coefficients of φ(ξ) = a cos ξ + b sin ξ + c e^{−ξ} +
    d e^{ξ−B} (ξ = βx, B = βL): bounded entries at any B, unlike the cosh/sinh form."""
    at_start, at_end = _derivatives(0.0, big), _derivatives(big, big)
    return np.concatenate([at_start[list(_END_CONDITIONS[ends[0]])], at_end[list(_END_CONDITIONS[ends[1]])]])


@functools.cache
def beam_functions(ends, count):
    """β_n L (n = 1…count) of the bending modes with end conditions ``ends`` (a pair of
    "free", "clamped", "pinned") and each mode's coefficients (a, b, c, d) in φ(ξ) = a cos ξ
    + b sin ξ + c e^{−ξ} + d e^{ξ−B}, normalised to ∫₀ᴸ φ² dx = L and signed so that the
    first of φ, φ′, φ″ not zero at x = 0 is positive. The roots of the end conditions'
    determinant are bracketed on a fine grid and refined by Brent's method (to 1e-13).
    **Returns** ``(roots (count,), coefficients (count, 4))``, NumPy."""
    from scipy.optimize import brentq  # (here: importing scipy.optimize costs ~0.2 s)

    def det(big):
        return np.linalg.det(_end_matrix(big, ends))

    roots, big, step = [], 0.3, 0.02  # above βL = 0, the rigid motions' root
    value = det(big)
    while len(roots) < count:
        following = det(big + step)
        if value * following < 0:
            roots.append(brentq(det, big, big + step, xtol=1e-13))
        big, value = big + step, following
    xi_q, w_q = np.polynomial.legendre.leggauss(160)
    coefficients = []
    for big in roots:
        null = np.linalg.svd(_end_matrix(big, ends))[2][-1]
        xi = 0.5 * big * (xi_q + 1.0)
        values = np.stack([_derivatives(x, big)[0] for x in xi]) @ null
        null = null / math.sqrt(0.5 * np.sum(w_q * values**2))  # (1/B)∫₀^B φ² dξ = 1
        start = _derivatives(0.0, big)[:3] @ null
        null = null * np.sign(start[np.argmax(np.abs(start) > 1e-8 * np.abs(start).max())])
        coefficients.append(null)
    return np.array(roots), np.array(coefficients)


def bending_shapes(x, length, count, ends=("free", "free")):
    """Bending mode shapes with end conditions ``ends`` and their first two derivatives at
    ``x`` (m), normalised ∫₀ᴸ φ² dx = L (φ = 2 at a free end of a free–free beam), in a form
    that stays accurate for high modes (no cosh − sinh cancellation). **Returns**
    ``(phi, dphi, ddphi)``, each of shape (count, *x.shape), in 1, 1/m and 1/m²."""
    roots, coefficients = beam_functions(tuple(ends), count)
    shape = (-1,) + (1,) * jnp.ndim(x)
    bl = jnp.asarray(roots).reshape(shape)
    a, b, c, d = (jnp.asarray(coefficients[:, i]).reshape(shape) for i in range(4))
    beta = bl / length
    bx = beta * x
    cos, sin = jnp.cos(bx), jnp.sin(bx)
    decay, grow = c * jnp.exp(-bx), d * jnp.exp(bx - bl)
    phi = a * cos + b * sin + decay + grow
    dphi = beta * (-a * sin + b * cos - decay + grow)
    ddphi = beta**2 * (-a * cos - b * sin + decay + grow)
    return phi, dphi, ddphi


def free_free_shapes(x, length, count):
    """``bending_shapes`` of a free–free beam."""
    return bending_shapes(x, length, count, ("free", "free"))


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
    """A beam of constant section.

    **Fields:** ``length`` (m); ``section``; ``material``; ``modulus_scale`` the factor
    on Young's modulus that calibrates Euler–Bernoulli theory to measured frequencies
    (1 = nominal; see ``calibrated_modulus_scale``); ``damping`` the structural damping
    ratio of the elastic modes (one value, or one per mode from the first, the last holding
    for higher modes; default ``DEFAULT_STRUCTURAL_DAMPING``); ``boundary`` one of
    ``BOUNDARIES`` (default "free-free": two rigid-body modes; the others have none);
    ``theory`` one of ``THEORIES`` (default "euler-bernoulli"; "timoshenko" adds shear
    deformation, κGA with the drilled area and ``shear_coefficient``, and rotary inertia ρI:
    a few per cent at the higher modes of a stocky beam, docs/MODEL.md §6).
    """

    length: Float[Array, ""]
    section: Section
    material: Material
    modulus_scale: Float[Array, ""]
    damping: Float[Array, " m"]
    boundary: str = eqx.field(static=True)
    theory: str = eqx.field(static=True)

    def __init__(self, length, section, material=STEEL, modulus_scale=1.0, damping=DEFAULT_STRUCTURAL_DAMPING,
                 boundary="free-free", theory="euler-bernoulli"):
        if boundary not in BOUNDARIES:
            raise PdjaxInputError(f"boundary = {boundary!r} is not one of {', '.join(map(repr, BOUNDARIES))}")
        if theory not in THEORIES:
            raise PdjaxInputError(f"theory = {theory!r} is not one of {', '.join(map(repr, THEORIES))}")
        self.theory = theory
        self.length = check_range(length, "beam length", 0.0, lo_open=True, unit="m")
        self.section = section
        self.material = material
        self.modulus_scale = check_range(modulus_scale, "modulus_scale", 0.0, lo_open=True)
        self.damping = check_damping(damping)
        self.boundary = boundary

    @property
    def rigid_modes(self):
        """Rigid-body modes: translation and rotation of a free–free beam, none otherwise."""
        return 2 if self.boundary == "free-free" else 0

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
        beta = jnp.asarray(beam_functions(BOUNDARIES[self.boundary], count)[0]) / self.length
        mu = self.mass_per_length + added_mass_per_length
        return beta**2 * jnp.sqrt(self.bending_stiffness / mu) / (2.0 * math.pi)

    def holes(self):
        return self.section.holes

    def hole_axes(self):
        return (True,) * len(self.section.holes)

    def modes(self, count):
        if self.theory == "timoshenko":
            return self._timoshenko_modes(count)
        omega = 2.0 * math.pi * self.bending_frequencies(count + 1)
        return Modes(jnp.concatenate([jnp.zeros(self.rigid_modes), omega[:count]]), None, omega[count])

    def _ritz_basis(self, x, count):
        """The Timoshenko Ritz functions at ``x``: deflection W (the rigid motions and
        ``count`` + ``TIMOSHENKO_EXTRA`` beam functions) and rotation Ψ (the functions' slopes,
        which satisfy a clamped end's ψ = 0), with their derivatives: (W, W', Ψ, Ψ')."""
        length, r = self.length, self.rigid_modes
        phi, dphi, ddphi = bending_shapes(x, length, count + TIMOSHENKO_EXTRA, BOUNDARIES[self.boundary])
        if not r:
            return phi, dphi, dphi, ddphi
        one, zero = jnp.ones_like(x), jnp.zeros_like(x)
        w = jnp.concatenate([jnp.stack([one, x - 0.5 * length]), phi])
        dw = jnp.concatenate([jnp.stack([zero, one]), dphi])
        return w, dw, dw[1:], jnp.concatenate([zero[None], ddphi])  # the translation turns nothing

    def _timoshenko_modes(self, count):
        """Rayleigh–Ritz modes of the Timoshenko beam: U = ½∫[EI ψ′² + κGA (w′ − ψ)²] dx,
        T = ½ω²∫[ρA w² + ρI ψ²] dx, on ``_ritz_basis``; the rigid modes (free–free: w = 1 and
        w = x − L/2 with ψ = 1) M-orthonormalised exactly. ``Modes.shapes`` holds the
        coefficients of (W, Ψ), (functions, modes)."""
        n, r = count + TIMOSHENKO_EXTRA, self.rigid_modes
        xi, wi = np.polynomial.legendre.leggauss(4 * n + 40)
        x = 0.5 * self.length * (jnp.asarray(xi) + 1.0)
        weight = 0.5 * self.length * jnp.asarray(wi)
        w, dw, psi, dpsi = self._ritz_basis(x, count)
        mat, sec = self.material, self.section
        e = self.modulus_scale * mat.youngs_modulus
        shear = shear_coefficient(mat.poisson_ratio) * e / (2.0 * (1.0 + mat.poisson_ratio)) * sec.area
        ei, rho_a, rho_i = e * sec.second_moment, mat.density * sec.area, mat.density * sec.second_moment

        def gram(f, g):
            return (f * weight) @ g.T

        k_ww, k_wp, k_pp = shear * gram(dw, dw), -shear * gram(dw, psi), shear * gram(psi, psi) + ei * gram(dpsi, dpsi)
        stiffness = jnp.block([[k_ww, k_wp], [k_wp.T, k_pp]])
        mass = jnp.block([[rho_a * gram(w, w), jnp.zeros((w.shape[0], psi.shape[0]))],
                          [jnp.zeros((psi.shape[0], w.shape[0])), rho_i * gram(psi, psi)]])
        lower = jnp.linalg.cholesky(0.5 * (mass + mass.T))
        a = jax.scipy.linalg.solve_triangular(lower, jax.scipy.linalg.solve_triangular(lower, stiffness, lower=True).T,
                                              lower=True)
        eigenvalues, u = jnp.linalg.eigh(0.5 * (a + a.T))
        vectors = jax.scipy.linalg.solve_triangular(lower.T, u, lower=False)
        omega = jnp.sqrt(jnp.maximum(eigenvalues[r:r + count + 1], 0.0))
        if r:
            rigid = jnp.zeros((stiffness.shape[0], 2)).at[0, 0].set(1.0).at[1, 1].set(1.0).at[w.shape[0], 1].set(1.0)
            rigid = rigid @ jnp.linalg.inv(jnp.linalg.cholesky(rigid.T @ mass @ rigid)).T
            vectors = jnp.concatenate([rigid, vectors[:, r:]], axis=1)
        shapes = vectors[:, :r + count]
        return Modes(jnp.concatenate([jnp.zeros(r), omega[:count]]), shapes, omega[count])

    def _shapes(self, modes, x):
        """Mass-normalised rigid and bending shapes and slopes at ``x`` (m); for a Timoshenko
        beam the slope is the section's rotation ψ, which carries the axial strain of a hole
        off the neutral axis."""
        x = jnp.asarray(x, jnp.float64)
        if self.theory == "timoshenko":
            w, _, psi, _ = self._ritz_basis(x.ravel(), modes.count - self.rigid_modes)
            nw = w.shape[0]
            shape = (modes.count,) + x.shape
            return ((modes.shapes[:nw].T @ w).reshape(shape), (modes.shapes[nw:].T @ psi).reshape(shape))
        length = self.length
        r = self.rigid_modes
        phi, dphi, _ = bending_shapes(x, length, modes.count - r, BOUNDARIES[self.boundary])
        norm = 1.0 / jnp.sqrt(self.empty_mass)
        if r:
            one = jnp.ones_like(x)
            rot = jnp.sqrt(12.0) / length
            phi = jnp.concatenate([jnp.stack([one, rot * (x - 0.5 * length)]), phi])
            dphi = jnp.concatenate([jnp.stack([0.0 * one, rot * one]), dphi])
        return phi * norm, dphi * norm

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
        """Test points as fractions of the length, off the nodes of modes 1–5: free–free, the
        paper's (force 2 % from one end, response at 98 %, 74 % and 26 %); otherwise the force
        and three responses where the smallest of modes 1–5's |φ| is largest (``_setup_fractions``)."""
        if self.boundary == "free-free":
            return TestSetup(0.02 * self.length, jnp.asarray([0.98, 0.74, 0.26]) * self.length)
        force, points = _setup_fractions(BOUNDARIES[self.boundary])
        return TestSetup(force * self.length, jnp.asarray(points) * self.length)


@functools.cache
def _setup_fractions(ends, modes=5, points=3):
    """(force, responses) as fractions of the length on a 1 %-grid: the force where the
    smallest |φ_k| of modes 1–``modes`` is largest, then ``points`` responses likewise, each
    at least 10 % of the length from the force and from each other."""
    grid = np.linspace(0.01, 0.99, 99)
    phi = np.asarray(bending_shapes(jnp.asarray(grid), 1.0, modes, ends)[0])
    chosen = spread_points(grid, np.abs(phi).min(axis=0), points + 1, 0.1 - 1e-9)
    return float(grid[chosen[0]]), tuple(float(grid[i]) for i in chosen[1:])


def calibrated_modulus_scale(beam: Beam, measured_hz, solid_section: Section):
    """Least-squares (in log frequency) modulus factor matching measured solid-beam modes.

    Euler–Bernoulli frequencies scale as √E, so the factor is exp(2·mean ln(f_meas/f_EB))
    over the given modes, computed on the solid section. **Returns** the dimensionless scale.
    """
    solid = Beam(beam.length, solid_section, beam.material, 1.0, boundary=beam.boundary)
    measured = jnp.asarray(measured_hz)
    nominal = solid.bending_frequencies(measured.shape[0])
    return jnp.exp(2.0 * jnp.mean(jnp.log(measured / nominal)))
