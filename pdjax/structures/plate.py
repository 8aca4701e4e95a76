"""Plate with longitudinal holes, Kirchhoff (thin) or Mindlin (with transverse shear and rotary
inertia): modes by Rayleigh–Ritz (paper Section 8), each edge free (the paper's test), clamped
or simply supported.

**Coordinates.** The plate occupies 0 ≤ x ≤ a (``length``), 0 ≤ y ≤ b (``width``), with
thickness h; z is measured from the mid-plane. A hole's ``lateral`` position is measured
from the plate's centre (an x-hole lies on the line y = b/2 + lateral, a y-hole on
x = a/2 + lateral) and its ``offset`` is the depth of its axis above the mid-plane. Each
hole starts at the edge (x = 0 or y = 0) and runs ``hole.length`` along its axis; its fill
extent [fill_start, fill_end] is measured from that edge.

**Basis.** w(x, y) = Σ c_mn X_m(x) Y_n(y), m, n = 0…N−1 (N = ``basis_size``, static), where
the X_m are the beam functions of a beam with the plate's end conditions at x = 0 and x = a
(``beam_basis``; Y_n likewise in y): the rigid motions those ends allow (free–free:
X_0 = 1, X_1 = √3(2x/a − 1); simply supported–free: the rotation about the support), then
the bending shapes of ``beam.bending_shapes`` (∫X² = a). Each satisfies its edges'
geometric conditions (w = 0 at a supported edge, and w_n = 0 at a clamped one). The products
of a rigid X and a rigid Y of total degree ≤ 1 have zero curvature: they are the plate's
rigid-body modes (three for a free plate, ``rigid_modes``), the same number of eigenvalues
being (numerically) zero. Rayleigh–Ritz frequencies are upper bounds that decrease as N grows.
Mindlin's rotations have their own functions (``rotation_basis``: the X′_m, with a free
edge's moment and twisting boundary-layer functions added).

**Energies.** Kirchhoff: U = (D/2)∫∫[w_xx² + w_yy² + 2ν w_xx w_yy + 2(1−ν) w_xy²] dA with
D = Eh³/(12(1−ν²)) and T = (ω²/2)∫∫ρh w² dA; Mindlin: ``_mindlin_energy``. Both are
separable, so K and M are Kronecker products of 1-D Gauss–Legendre integrals.

**Holes: line models (an approximation).** A hole of radius R is not resolved across the
plate: it is a line along its axis carrying what its material carried, removed:
  * Kirchhoff (the strip model): the mass ρπR² per length, T_hole = −(ω²/2) ρπR² ∫ w² ds,
    and the bending stiffness for curvature along its axis only, with the hole's second
    moment about the plate's mid-plane I_h = πR⁴/4 + πR²·offset²:
    U_hole = −(E/2) I_h ∫ w_ss² ds (s = x for x-holes, y for y-holes; beam-like, E rather
    than E/(1−ν²), no twisting or transverse-curvature loss);
  * Mindlin: the mass, the bending energy in every curvature (E I_h/(1 − ν²) on Mindlin's
    bending form), the shear stiffness κGπR² (the drilled section's shear area, as in the
    Timoshenko beam) and the rotary inertia ρI_h.
Where an x-hole crosses a y-hole the volume they share (16R³/3 for equal radii at one depth,
``crossings``; 16 crossings in the paper's plate, 0.2 % of its mass) is put back once. The
model is accurate when the holes are small and far apart compared with the modal wavelengths
(6 mm holes at 60 mm pitch versus ≥ 100 mm half-wavelengths for the first modes); it leaves
out a hole's compliance across its axis, in series with the plate's (docs/MODEL.md §20).

**Particles** are an added line mass (kg/m) on each hole over its fill extent, without
stiffness.

**Eigenproblem.** K v = ω² M v is reduced with M = LLᵀ to the symmetric eigenproblem of
L⁻¹KL⁻ᵀ and solved with ``eigh``. Eigenvalues (frequencies) are differentiable in every
physical parameter, also for repeated frequencies (the square plate's pairs). Mode shapes
of a repeated frequency are any orthonormal basis of its eigenspace: they, and their
gradients, are not unique, so differentiate only quantities invariant within such a pair
(e.g. the sum of the pair's frequencies).
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.linalg import solve_triangular
from jaxtyping import Array, Float

from pdjax._smooth import safe_sqrt
from pdjax._validate import PdjaxInputError, check_range, concrete
from pdjax.bed.material import STEEL, Material
from pdjax.bed.packing import fill_height
from pdjax.structures.base import (
    DEFAULT_STRUCTURAL_DAMPING,
    AbstractStructure,
    Modes,
    TestSetup,
    check_damping,
    spread_points,
)
from pdjax.structures.beam import bending_shapes

#: Number of rigid-body modes of a free plate (translation and two rotations).
RIGID_BODY_MODES = 3
#: Plate theories: Kirchhoff (thin) or Mindlin (with transverse shear and rotary inertia).
THEORIES = ("kirchhoff", "mindlin")
#: Mindlin's transverse shear coefficient (Reissner's 5/6).
SHEAR_COEFFICIENT = 5.0 / 6.0
#: A plate edge's condition, and the beam end its beam functions take.
EDGES = {"free": "free", "clamped": "clamped", "simply-supported": "pinned"}
#: Minimum wall between a hole and a plate face or edge, or between parallel holes, m.
MIN_WALL = 0.5e-3


def _rigid_degrees(ends):
    """Degrees (0: translation, 1: rotation) of the rigid motions a beam with ``ends`` allows."""
    return {("free", "free"): (0, 1), ("pinned", "free"): (1,), ("free", "pinned"): (1,)}.get(tuple(ends), ())


def beam_basis(x, length, count, ends=("free", "free")):
    """The 1-D Ritz functions X_0…X_{count−1} on [0, length] and their derivatives.

    The rigid motions that beam ends ``ends`` (a pair of "free", "clamped", "pinned")
    allow — free–free: X_0 = 1, X_1 = √3(2x/L − 1); pinned at one end, free at the other:
    the rotation about the pin, √3 x/L or √3(1 − x/L) — then the bending shapes of
    ``beam.bending_shapes``; all with ∫₀ᴸ X² dx = L. **Arguments:** ``x`` positions (m, any
    shape); ``length`` L (m); ``count`` (static, ≥ 3). **Returns** ``(X, X', X'')``, each
    (count, *x.shape), in 1, 1/m, 1/m².
    """
    x = jnp.asarray(x, jnp.float64)
    ones, zeros = jnp.ones_like(x), jnp.zeros_like(x)
    root3 = math.sqrt(3.0)
    ends = tuple(ends)
    rigid = {("free", "free"): ([ones, root3 * (2.0 * x / length - 1.0)], [zeros, 2.0 * root3 / length * ones]),
             ("pinned", "free"): ([root3 * x / length], [root3 / length * ones]),
             ("free", "pinned"): ([root3 * (1.0 - x / length)], [-root3 / length * ones])}.get(ends, ([], []))
    elastic = bending_shapes(x, length, count - len(rigid[0]), ends)
    if not rigid[0]:
        return elastic
    rigid = (jnp.stack(rigid[0]), jnp.stack(rigid[1]), jnp.zeros((len(rigid[0]),) + x.shape))
    return tuple(jnp.concatenate([r, e]) for r, e in zip(rigid, elastic))


def _gauss_nodes(start, end, order):
    """Gauss–Legendre nodes and weights on [start, end] (differentiable in the ends)."""
    xi, wi = np.polynomial.legendre.leggauss(order)
    half = 0.5 * (end - start)
    return start + half * (jnp.asarray(xi) + 1.0), half * jnp.asarray(wi)


class Plate(AbstractStructure):
    """A rectangular plate with longitudinal holes along x and along y.

    **Fields:** ``length`` a along x and ``width`` b along y (m); ``thickness`` h (m);
    ``material``; ``holes_x``, ``holes_y`` tuples of ``Hole`` (see the module docstring
    for their coordinates); ``line_mass_x``, ``line_mass_y`` the particles' added mass per
    length on each hole over its fill extent (kg/m, one per hole, default 0);
    ``basis_size`` N (static: N² Ritz functions); ``quadrature_order`` Gauss points per
    1-D integral (static, default 6N + 40); ``damping`` the structural damping ratio of the
    elastic modes (one value, or one per mode, the last holding for higher modes; default
    ``DEFAULT_STRUCTURAL_DAMPING``); ``edges`` the conditions of the edges x = 0, x = a,
    y = 0, y = b, each one of ``EDGES`` (static; default all free).

    As an ``AbstractStructure`` its holes are ``holes_x + holes_y`` (x-holes first), its
    modes those of ``mode_coefficients``; particles enter through the coupling
    (``pdjax.model.system.modal_system``), not through ``line_mass_x``/``line_mass_y``,
    which must then be 0.
    """

    length: Float[Array, ""]
    width: Float[Array, ""]
    thickness: Float[Array, ""]
    material: Material
    holes_x: tuple
    holes_y: tuple
    line_mass_x: Float[Array, " nx"]
    line_mass_y: Float[Array, " ny"]
    damping: Float[Array, " m"]
    basis_size: int = eqx.field(static=True, default=10)
    quadrature_order: int = eqx.field(static=True, default=100)
    edges: tuple = eqx.field(static=True, default=("free",) * 4)
    theory: str = eqx.field(static=True, default="kirchhoff")

    def __init__(self, length, width, thickness, material=STEEL, holes_x=(), holes_y=(), line_mass_x=None,
                 line_mass_y=None, basis_size=10, quadrature_order=None, min_wall=MIN_WALL,
                 damping=DEFAULT_STRUCTURAL_DAMPING, edges=("free",) * 4, theory="kirchhoff"):
        if theory not in THEORIES:
            raise PdjaxInputError(f"theory = {theory!r} is not one of {', '.join(map(repr, THEORIES))}")
        self.theory = theory
        edges = (edges,) * 4 if isinstance(edges, str) else tuple(edges)
        if len(edges) != 4:
            raise PdjaxInputError(f"edges = {edges!r} must give the edges x = 0, x = a, y = 0, y = b (4 values)")
        for name, edge in zip(("x = 0", "x = a", "y = 0", "y = b"), edges):
            if edge not in EDGES:
                raise PdjaxInputError(f"edge {name} = {edge!r} is not one of {', '.join(map(repr, EDGES))}")
        self.edges = edges
        self.length = check_range(length, "plate length", 0.0, lo_open=True, unit="m")
        self.width = check_range(width, "plate width", 0.0, lo_open=True, unit="m")
        self.thickness = check_range(thickness, "plate thickness", 0.0, lo_open=True, unit="m")
        check_range(material.poisson_ratio, "plate poisson_ratio", 0.0, 0.5, lo_open=True, hi_open=True)
        self.material = material
        check_range(basis_size, "basis_size", 3.0)  # static ints: checked, kept as Python ints
        self.basis_size = int(basis_size)
        order = 6 * self.basis_size + 40 if quadrature_order is None else quadrature_order
        check_range(order, "quadrature_order", 2.0)
        self.quadrature_order = int(order)
        self.holes_x, self.holes_y = tuple(holes_x), tuple(holes_y)
        for axis, holes, along, across, side in (("x", self.holes_x, self.length, self.width, "length"),
                                                 ("y", self.holes_y, self.width, self.length, "width")):
            for i, h in enumerate(holes):
                check_range(0.5 * self.thickness - (jnp.abs(h.offset) + h.radius),
                            f"hole {axis}{i} wall (top/bottom)", min_wall, unit="m")
                check_range(0.5 * across - (jnp.abs(h.lateral) + h.radius), f"hole {axis}{i} wall (side)",
                            min_wall, unit="m")
                check_range(along - h.length, f"plate {side} - hole {axis}{i} length", 0.0, unit="m")
                for j in range(i):
                    o = holes[j]
                    gap = jnp.hypot(h.offset - o.offset, h.lateral - o.lateral) - h.radius - o.radius
                    check_range(gap, f"wall between holes {axis}{j} and {axis}{i}", min_wall, unit="m")
        self.line_mass_x = check_range(jnp.zeros(len(self.holes_x)) if line_mass_x is None else line_mass_x,
                                       "line_mass_x", 0.0, unit="kg/m").reshape(len(self.holes_x))
        self.line_mass_y = check_range(jnp.zeros(len(self.holes_y)) if line_mass_y is None else line_mass_y,
                                       "line_mass_y", 0.0, unit="kg/m").reshape(len(self.holes_y))
        self.damping = check_damping(damping)

    @property
    def ends(self):
        """The beam ends of the x- and y-functions: ((x = 0, x = a), (y = 0, y = b))."""
        e = tuple(EDGES[k] for k in self.edges)
        return e[:2], e[2:]

    @property
    def rigid_functions(self):
        """Basis indices m·N + n of the rigid-body modes: X_mY_n with both rigid, degree ≤ 1."""
        dx, dy = (_rigid_degrees(e) for e in self.ends)
        pairs = [(i, j) for i in range(len(dx)) for j in range(len(dy)) if dx[i] + dy[j] <= 1]
        return tuple(i * self.basis_size + j for i, j in sorted(pairs, key=lambda p: (dx[p[0]] + dy[p[1]], -p[0])))

    @property
    def rigid_modes(self):
        """Rigid-body modes the edges allow (three for a free plate, none with a clamped edge)."""
        return len(self.rigid_functions)

    @property
    def flexural_rigidity(self):
        """D = Eh³/(12(1 − ν²)), N·m."""
        m = self.material
        return m.youngs_modulus * self.thickness**3 / (12.0 * (1.0 - m.poisson_ratio**2))

    @property
    def mass(self):
        """Total mass in the strip model: ``empty_mass`` + the line masses' particles, kg."""
        particles = sum(mu * h.fill_length for mu, h in zip(self.line_mass_x, self.holes_x)) + sum(
            mu * h.fill_length for mu, h in zip(self.line_mass_y, self.holes_y))
        return self.empty_mass + particles

    @property
    def empty_mass(self):
        """Mass without particles: solid plate − ρπR²·length per hole + ρ × each crossing's
        shared volume (``crossings``), kg."""
        rho = self.material.density
        holes = sum(rho * math.pi * h.radius**2 * h.length for h in self.holes_x + self.holes_y)
        shared = sum(rho * volume for _, volume in crossings(self))
        return rho * self.length * self.width * self.thickness - holes + shared

    def holes(self):
        return self.holes_x + self.holes_y

    def hole_axes(self):
        return (True,) * len(self.holes_x) + (False,) * len(self.holes_y)

    def modes(self, count):
        max_count = self.basis_size**2 - self.rigid_modes - 1
        check_range(count, "num_modes", 1.0, float(max_count))
        lm = concrete(jnp.concatenate([self.line_mass_x, self.line_mass_y]))
        if lm is not None and np.any(lm != 0.0):
            raise PdjaxInputError("plate line_mass_x/line_mass_y must be 0 when particles are coupled: they enter "
                                  "through the beds (as equivalent spheres)")
        f, coefficients = _mode_coefficients(self, count + 1)  # one more: to check a pair is not split
        return Modes(2.0 * math.pi * f[:-1], coefficients[:, :-1], 2.0 * math.pi * f[-1])

    def deflection(self, modes, points):
        points = jnp.asarray(points, jnp.float64)
        return evaluate(self, modes.shapes, points[..., 0], points[..., 1])[0]

    def _on_axis(self, hole, s, along_x):
        across_x = 0.5 * self.length + hole.lateral  # a y-hole's x
        across_y = 0.5 * self.width + hole.lateral  # an x-hole's y
        return jnp.where(along_x, s, across_x), jnp.where(along_x, across_y, s)

    def along_hole(self, modes, hole, along_x, s):
        x, y = self._on_axis(hole, s, along_x)
        wx, wy = evaluate_slopes(self, modes.shapes, x, y)
        return evaluate(self, modes.shapes, x, y)[0], jnp.where(along_x, wx, wy)

    def bed_volumes(self, holes, along_x, packings):
        """Θ π R² × fill length of each filled hole, less half of the bed volume it shares
        with each crossing hole (``crossing_volume``; x-holes and y-holes must lie at the
        same depth or at least a diameter apart). Differentiable in the fill extents and
        packings."""
        xs = [i for i, a in enumerate(along_x) if a]
        ys = [i for i, a in enumerate(along_x) if not a]
        for i in xs:
            for j in ys:
                d = concrete(holes[i].offset - holes[j].offset)
                r = concrete(holes[i].radius + holes[j].radius)
                if d is not None and r is not None and 0.0 < abs(float(d)) < float(r):
                    raise PdjaxInputError(
                        f"holes x{i} and y{j - len(xs)} cross at different depths (offset difference "
                        f"{float(d):g} m): crossing holes must lie at the same depth or at least a diameter apart")
        packings = jnp.stack([jnp.asarray(p, jnp.float64) for p in packings])
        own = jnp.stack([math.pi * h.radius**2 * h.fill_length for h in holes]) * packings
        if not xs or not ys:
            return own

        def stack(idx):
            return jax.tree.map(lambda *v: jnp.stack([jnp.asarray(x, jnp.float64) for x in v]),
                                *[holes[i] for i in idx])

        def one(hx, px, hy, py):  # the crossing of one x-hole with one y-hole
            apart = jnp.abs(hx.offset - hy.offset) >= hx.radius + hy.radius
            return jnp.where(apart, 0.0, crossing_volume(hx, hy, self, px, packing_y=py))

        xs_, ys_ = jnp.asarray(xs), jnp.asarray(ys)
        shared = jax.vmap(jax.vmap(one, (None, None, 0, 0)), (0, 0, None, None))(
            stack(xs), packings[xs_], stack(ys), packings[ys_])  # (x-holes, y-holes)
        return own.at[xs_].add(-0.5 * jnp.sum(shared, axis=1)).at[ys_].add(-0.5 * jnp.sum(shared, axis=0))

    def check_points(self, points, name):
        points = np.asarray(points, dtype=float)
        if points.ndim == 0 or points.shape[-1] != 2:
            raise PdjaxInputError(f"{name} must be (x, y) pairs in m, got shape {points.shape}")
        check_range(points[..., 0], f"{name} x", 0.0, float(self.length), unit="m")
        check_range(points[..., 1], f"{name} y", 0.0, float(self.width), unit="m")
        return points  # concrete (NumPy), also under jit

    def default_setup(self):
        """Test points off the nodal lines of the first eight elastic modes: for a free plate
        the paper's, as fractions of the plan (force at (1/15, 1/6), response at #1–#4);
        otherwise the force and four responses where the smallest of the eight modes'
        normalised |w| is largest on a 5 %-grid (``_off_node_points``; the paper's where the
        plate is built under tracing)."""
        if self.edges != ("free",) * 4 and concrete(self.length) is not None:
            force, points = _off_node_points(self)
            return TestSetup(jnp.asarray(force), jnp.asarray(points))
        fx = jnp.asarray([0.280, 0.205, 0.020, 0.280]) / 0.3
        fy = jnp.asarray([0.045, 0.280, 0.255, 0.255]) / 0.3
        return TestSetup(jnp.stack([0.02 / 0.3 * self.length, 0.05 / 0.3 * self.width]),
                         jnp.stack([fx * self.length, fy * self.width], axis=1))


def _off_node_points(plate: Plate, modes=8, points=4, spacing=0.15):
    """(force (2,), responses (points, 2)) in m: on a 5 %-grid of the plan, the force where
    the smallest of the first ``modes`` elastic modes' |w| (each over its grid maximum) is
    largest, then ``points`` responses likewise, each at least ``spacing`` of the plan from
    the force and from each other."""
    grid = np.linspace(0.05, 0.95, 19)
    fx, fy = (a.ravel() for a in np.meshgrid(grid, grid, indexing="ij"))
    _, coefficients = _mode_coefficients(plate, modes)
    w = np.abs(np.asarray(_evaluate(plate, coefficients[:, plate.rigid_modes:], fx * plate.length,
                                    fy * plate.width)[0]))
    chosen = spread_points(np.stack([fx, fy], axis=1), (w / w.max(axis=1, keepdims=True)).min(axis=0), points + 1,
                           spacing)
    xy = np.stack([fx[chosen] * float(plate.length), fy[chosen] * float(plate.width)], axis=1)
    return xy[0], xy[1:]


def rotation_basis(x, length, count, ends, layer):
    """The 1-D functions of Mindlin's rotations on [0, length], and their derivatives.

    Along its own coordinate a rotation is *normal* (ψ_x in x): the slopes X′_m of
    ``beam_basis`` (without the constant's zero slope) and, at each free end, a parabola that
    vanishes with zero slope at the other end ((1 − s)² for x = 0, s² for x = L, s = x/L). A
    moment-free edge needs ψ_x,x = −ν ψ_y,y ≠ 0 there, which every X′_m forbids (X″_m = 0 at a
    free end). Across it a rotation is *tangential* (ψ_y in x): the X_m and, at each free end,
    the twisting boundary layer e^(−d/ℓ) of Mindlin's free edge (d the distance from the end,
    ℓ = ``layer``, times (1 − d/L) where the other end holds the rotation). Without these the
    free plate's frequencies are up to 0.9 % high at N = 16; with them at most 0.1 %.
    **Returns** ``(normal, d normal, tangential, d tangential)``, each (functions, *x.shape).
    """
    x = jnp.asarray(x, jnp.float64)
    w, dw, ddw = beam_basis(x, length, count, ends)
    skip = 1 if tuple(ends) == ("free", "free") else 0  # X_0 = 1 has no slope
    s = x / length
    normal, d_normal, tangential, d_tangential = [dw[skip:]], [ddw[skip:]], [w], [dw]
    for end, free in enumerate(e == "free" for e in ends):
        if not free:
            continue
        d, sign = (s, 1.0) if end == 0 else (1.0 - s, -1.0)  # the distance from this end / L, and L·∂d/∂x
        held = float(ends[1 - end] != "free")  # the other end holds the tangential rotation: vanish there
        decay, hold = jnp.exp(-d * length / layer), 1.0 - held * d
        normal.append((1.0 - d)[None] ** 2)
        d_normal.append((-2.0 * sign * (1.0 - d) / length)[None])
        tangential.append((decay * hold)[None])
        d_tangential.append((sign * decay * (-hold / layer - held / length))[None])
    return tuple(jnp.concatenate(v) for v in (normal, d_normal, tangential, d_tangential))


def _rotation_counts(count, ends):
    """Numbers of normal and tangential functions of ``rotation_basis``."""
    free = sum(e == "free" for e in ends)
    return count - (tuple(ends) == ("free", "free")) + free, count + free


def _family(x, plate: Plate, count, ends, length):
    """The deflection's and (Mindlin) the rotations' 1-D functions at ``x``: a dict of
    (functions, *x.shape)."""
    w, dw, ddw = beam_basis(x, length, count, ends)
    family = {"w": w, "dw": dw, "ddw": ddw}
    if plate.theory == "mindlin":
        layer = plate.thickness / math.sqrt(12.0 * SHEAR_COEFFICIENT)
        family.update(zip(("n", "dn", "t", "dt"), rotation_basis(x, length, count, ends, layer)))
    return family


def _grams(values, weights=None):
    """G(u, v) = Σ values[u]·weights·values[v]ᵀ: a 1-D integral over quadrature nodes, or (no
    weights) the outer product of the functions' values at one point."""
    cache = {}

    def gram(u, v):
        if (u, v) not in cache:
            cache[u, v] = (jnp.outer(values[u], values[v]) if weights is None else
                           (values[u] * weights) @ values[v].T)
        return cache[u, v]

    return gram


def _mindlin_energy(gx, gy, rigidity, shear, rotary, mass):
    """Mindlin's K and M over one region from its 1-D Gram maps ``gx``, ``gy`` (``_grams``).

    Unknowns (a, b, c): w = Σ a w_m(x) w_n(y), ψ_x = Σ b n_k(x) t_l(y), ψ_y = Σ c t_k(x) n_l(y)
    (``rotation_basis``). U = (D/2)∫[ψ_x,x² + ψ_y,y² + 2ν ψ_x,x ψ_y,y + (1−ν)/2 (ψ_x,y + ψ_y,x)²]
    + (κGh/2)∫[(w_x − ψ_x)² + (w_y − ψ_y)²], T = (ω²/2)∫[ρh w² + ρh³/12 (ψ_x² + ψ_y²)], with
    ``rigidity`` (D, ν), ``shear`` κGh, ``rotary`` ρh³/12 and ``mass`` ρh per area.
    """
    k = jnp.kron
    d, nu = rigidity
    twist = 0.5 * (1.0 - nu) * d
    k_aa = shear * (k(gx("dw", "dw"), gy("w", "w")) + k(gx("w", "w"), gy("dw", "dw")))
    k_ab = -shear * k(gx("dw", "n"), gy("w", "t"))
    k_ac = -shear * k(gx("w", "t"), gy("dw", "n"))
    k_bb = d * k(gx("dn", "dn"), gy("t", "t")) + twist * k(gx("n", "n"), gy("dt", "dt")) + shear * k(gx("n", "n"),
                                                                                                      gy("t", "t"))
    k_cc = d * k(gx("t", "t"), gy("dn", "dn")) + twist * k(gx("dt", "dt"), gy("n", "n")) + shear * k(gx("t", "t"),
                                                                                                      gy("n", "n"))
    k_bc = d * nu * k(gx("dn", "t"), gy("t", "dn")) + twist * k(gx("n", "dt"), gy("dt", "n"))
    m_aa, m_bb, m_cc = mass * k(gx("w", "w"), gy("w", "w")), rotary * k(gx("n", "n"), gy("t", "t")), rotary * k(
        gx("t", "t"), gy("n", "n"))
    z = jnp.zeros
    (na, nb, nc) = (m.shape[0] for m in (m_aa, m_bb, m_cc))
    stiffness = jnp.block([[k_aa, k_ab, k_ac], [k_ab.T, k_bb, k_bc], [k_ac.T, k_bc.T, k_cc]])
    inertia = jnp.block([[m_aa, z((na, nb)), z((na, nc))], [z((nb, na)), m_bb, z((nb, nc))],
                         [z((nc, na)), z((nc, nb)), m_cc]])
    return stiffness, inertia


def crossings(plate: Plate):
    """Where an x-hole and a y-hole cross: ((x, y) m, shared volume m³) per pair — at one depth
    the two cylinders' common volume, 16R³/3 for equal radii, less where a hole ends within it;
    0 for holes a diameter apart in depth. The line models remove it with both holes; this puts
    it back once."""
    out = []
    for hx in plate.holes_x:
        for hy in plate.holes_y:
            apart = jnp.abs(hx.offset - hy.offset) >= hx.radius + hy.radius  # (also traced)
            volume = _shared_volume(hx, hy, plate, 2.0 * jnp.minimum(hx.radius, hy.radius), (0.0, hx.length),
                                    (0.0, hy.length))
            out.append(((0.5 * plate.length + hy.lateral, 0.5 * plate.width + hx.lateral),
                        jnp.where(apart, 0.0, volume)))
    return out


def stiffness_and_mass(plate: Plate):
    """Ritz stiffness K (N/m) and mass M (kg) matrices.

    Kirchhoff, (N², N²): index m·N + n is the function X_m(x)Y_n(y); w = Σ c X_mY_n,
    U = ½cᵀKc, T = ½ω²cᵀMc. Mindlin: on (w, ψ_x, ψ_y)'s coefficients (``_mindlin_energy``),
    each hole removing on its line what its material carried — mass ρπR², bending E I_h/(1 − ν²)
    in every curvature, shear κGπR² (the drilled section's shear area, as in the Timoshenko
    beam) and rotary inertia ρI_h. Both theories put back the volume crossing holes share.
    """
    n, q = plate.basis_size, plate.quadrature_order
    a, b, h = plate.length, plate.width, plate.thickness
    mat = plate.material
    nu, rho, E = mat.poisson_ratio, mat.density, mat.youngs_modulus
    ends_x, ends_y = plate.ends
    mindlin = plate.theory == "mindlin"

    def grams(start, end, length, ends):  # over [start, end] ⊂ [0, length]
        x, w = _gauss_nodes(start, end, q)
        return _grams(_family(x, plate, n, ends, length), w)

    def at(position, length, ends):
        return _grams(jax.tree.map(lambda v: v[..., 0], _family(jnp.reshape(position, (1,)), plate, n, ends, length)))

    gx, gy = grams(0.0, a, a, ends_x), grams(0.0, b, b, ends_y)
    if mindlin:
        shear_modulus = SHEAR_COEFFICIENT * E / (2.0 * (1.0 + nu))
        K, M = _mindlin_energy(gx, gy, (plate.flexural_rigidity, nu), shear_modulus * h, rho * h**3 / 12.0, rho * h)
    else:
        cross = jnp.kron(gx("ddw", "w"), gy("ddw", "w").T)
        K = plate.flexural_rigidity * (jnp.kron(gx("ddw", "ddw"), gy("w", "w")) + jnp.kron(gx("w", "w"), gy(
            "ddw", "ddw")) + nu * (cross + cross.T) + 2.0 * (1.0 - nu) * jnp.kron(gx("dw", "dw"), gy("dw", "dw")))
        M = rho * h * jnp.kron(gx("w", "w"), gy("w", "w"))
    na = n * n

    def on_w(matrix):  # an (N², N²) mass on the deflection's coefficients
        return M.at[:na, :na].add(matrix)

    for holes, masses, along_is_x in ((plate.holes_x, plate.line_mass_x, True), (plate.holes_y, plate.line_mass_y,
                                                                                 False)):
        along_ends, across_ends = (ends_x, ends_y) if along_is_x else (ends_y, ends_x)
        along_length, across_length = (a, b) if along_is_x else (b, a)
        for hole, mu in zip(holes, masses):
            point = at(0.5 * across_length + hole.lateral, across_length, across_ends)
            full = grams(0.0, hole.length, along_length, along_ends)
            fill = grams(hole.fill_start, hole.fill_end, along_length, along_ends)
            order = (lambda u, v: jnp.kron(u, v)) if along_is_x else (lambda u, v: jnp.kron(v, u))
            second_moment = math.pi * hole.radius**4 / 4.0 + math.pi * hole.radius**2 * hole.offset**2
            area = math.pi * hole.radius**2
            M = on_w(order(mu * fill("w", "w"), point("w", "w")))  # the particles (line_mass)
            if mindlin:
                lx, ly = (full, point) if along_is_x else (point, full)
                dK, dM = _mindlin_energy(lx, ly, (-E * second_moment / (1.0 - nu**2), nu), -shear_modulus * area,
                                         -rho * second_moment, -rho * area)
                K, M = K + dK, M + dM
            else:  # Kirchhoff's strip model: the bending stiffness along the hole's axis only
                K = K + order(-E * second_moment * full("ddw", "ddw"), point("w", "w"))
                M = on_w(order(-rho * area * full("w", "w"), point("w", "w")))
    for (xc, yc), volume in crossings(plate):
        M = on_w(rho * volume * jnp.kron(at(xc, a, ends_x)("w", "w"), at(yc, b, ends_y)("w", "w")))
    return 0.5 * (K + K.T), 0.5 * (M + M.T)


def _reduced(plate):
    """L⁻¹KL⁻ᵀ with M = LLᵀ, and L."""
    K, M = stiffness_and_mass(plate)
    L = jnp.linalg.cholesky(M)
    LinvK = solve_triangular(L, K, lower=True)
    A = solve_triangular(L, LinvK.T, lower=True)
    return 0.5 * (A + A.T), L


def _hertz(eigenvalues):
    """f = √max(ω², 0)/2π, with zero gradient for the (round-off) rigid-body eigenvalues."""
    return safe_sqrt(eigenvalues) / (2.0 * math.pi)


def natural_frequencies(plate: Plate):
    """All N² Ritz natural frequencies, ascending, Hz (the first ``rigid_modes`` ≈ 0)."""
    A, _ = _reduced(plate)
    return _hertz(jnp.linalg.eigvalsh(A))


def modes(plate: Plate):
    """Natural frequencies and mass-normalised mode shapes.

    **Returns** ``(frequencies, coefficients)``: (N²,) in Hz ascending, and (N², N²) whose
    column k holds the Ritz coefficients of mode k, normalised cᵀMc = 1 (so w is in
    m per √kg of modal coordinate). Shapes of repeated frequencies are not unique.
    """
    A, L = _reduced(plate)
    eigenvalues, u = jnp.linalg.eigh(A)
    coefficients = solve_triangular(L.T, u, lower=False)
    return _hertz(eigenvalues), coefficients


def elastic_frequencies(plate: Plate, count):
    """The first ``count`` (static) elastic natural frequencies (rigid modes dropped), Hz."""
    r = plate.rigid_modes
    return natural_frequencies(plate)[r:r + count]


def elastic_modes(plate: Plate, count):
    """``modes`` without the rigid-body modes: (count,) Hz and (N², count) coefficients."""
    f, c = modes(plate)
    r = plate.rigid_modes
    return f[r:r + count], c[:, r:r + count]


def evaluate(plate: Plate, coefficients, x, y):
    """Deflection and curvatures of Ritz fields at points (x, y) (m, from the corner).

    **Arguments:** ``coefficients`` (N²,) or (N², K) (e.g. columns of ``modes``); ``x``,
    ``y`` broadcastable point arrays. **Returns** ``(w, w_xx, w_yy, w_xy)`` in the unit of
    the coefficients times 1, 1/m², 1/m², 1/m²; shape (*points) for (N²,) coefficients,
    (K, *points) for (N², K).
    """
    # (w, w_xx, w_yy, w_xy): (derivative order in x, in y) of each field
    return _fields(plate, coefficients, x, y, ((0, 0), (2, 0), (0, 2), (1, 1)))


def evaluate_slopes(plate: Plate, coefficients, x, y):
    """Slopes of Ritz fields at points (x, y) (m, from the corner), as ``evaluate``.

    **Returns** ``(w_x, w_y)`` in the unit of the coefficients per m; shape (*points) for
    (N²,) coefficients, (K, *points) for (N², K).
    """
    return _fields(plate, coefficients, x, y, ((1, 0), (0, 1)))


def _fields(plate: Plate, coefficients, x, y, orders):
    """Σ c_mn X_m^(p)(x) Y_n^(q)(y) for each derivative order (p, q) in ``orders``; for a Mindlin
    plate the slopes and curvatures are those of its rotations (ψ_x, ψ_y)."""
    n = plate.basis_size
    x, y = jnp.broadcast_arrays(jnp.asarray(x, jnp.float64), jnp.asarray(y, jnp.float64))
    ends_x, ends_y = plate.ends
    c = jnp.asarray(coefficients)
    vector = c.ndim == 1
    c = c.reshape(c.shape[0], -1)

    def field(coefficient, fx, fy):
        return jnp.einsum("mnk,m...,n...->k...", coefficient.reshape(fx.shape[0], fy.shape[0], -1), fx, fy)

    if plate.theory == "mindlin":  # w on a; ψ_x on b, ψ_y on c (``_mindlin_energy``)
        fx, fy = _family(x, plate, n, ends_x, plate.length), _family(y, plate, n, ends_y, plate.width)
        nb = fx["n"].shape[0] * fy["t"].shape[0]
        a, b, cc = c[:n * n], c[n * n:n * n + nb], c[n * n + nb:]
        fields = {(0, 0): lambda: field(a, fx["w"], fy["w"]), (1, 0): lambda: field(b, fx["n"], fy["t"]),
                  (0, 1): lambda: field(cc, fx["t"], fy["n"]), (2, 0): lambda: field(b, fx["dn"], fy["t"]),
                  (0, 2): lambda: field(cc, fx["t"], fy["dn"]),
                  (1, 1): lambda: 0.5 * (field(b, fx["n"], fy["dt"]) + field(cc, fx["dt"], fy["n"]))}
        out = tuple(fields[o]() for o in orders)
    else:
        bx = beam_basis(x, plate.length, n, ends_x)
        by = beam_basis(y, plate.width, n, ends_y)
        out = tuple(field(c, bx[p], by[q]) for p, q in orders)
    return tuple(o[0] for o in out) if vector else out


def mode_coefficients(plate: Plate, num_modes):
    """Ritz coefficients of the rigid-body modes and the first ``num_modes`` elastic modes.

    The rigid modes are the M-orthonormalised functions ``rigid_functions`` (exact zero
    curvature: no eigensolver noise; a free plate's X_0Y_0, X_1Y_0, X_0Y_1); the elastic ones
    are ``modes``' columns after the ``rigid_modes`` (numerically) zero eigenvalues.
    **Returns** ``(frequencies_hz, coefficients)``, (r + num_modes,) with zeros first and
    (N², r + num_modes), cᵀMc = I.
    """
    n, r = plate.basis_size, plate.rigid_modes
    f, c = modes(plate)
    elastic = slice(r, r + num_modes)
    if not r:
        return f[elastic], c[:, elastic]
    _, mass = stiffness_and_mass(plate)
    select = jnp.eye(n * n)[:, jnp.array(plate.rigid_functions)]
    if plate.theory == "mindlin":  # a rigid motion turns the sections with it: ψ = ∇w
        select = jnp.concatenate([select, _rigid_rotations(plate)])
    lower = jnp.linalg.cholesky(select.T @ mass @ select)
    rigid = select @ jnp.linalg.inv(lower).T
    return jnp.concatenate([jnp.zeros(r), f[elastic]]), jnp.concatenate([rigid, c[:, elastic]], axis=1)


def _rigid_rotations(plate: Plate):
    """The (ψ_x, ψ_y) coefficients of ∇(X_mY_n) for each of ``rigid_functions`` (b, c layout of
    ``_mindlin_energy``): ψ_x = X′_m Y_n, X′_m being normal function m − (1 if the x-ends are
    free–free, whose X_0 = 1 has no slope) and Y_n tangential function n; ψ_y likewise."""
    n = plate.basis_size
    (ends_x, ends_y) = plate.ends
    (nx_n, nx_t), (ny_n, ny_t) = _rotation_counts(n, ends_x), _rotation_counts(n, ends_y)
    skip_x, skip_y = int(tuple(ends_x) == ("free", "free")), int(tuple(ends_y) == ("free", "free"))
    rows = np.zeros((nx_n * ny_t + nx_t * ny_n, plate.rigid_modes))
    for j, index in enumerate(plate.rigid_functions):
        m, k = divmod(index, n)
        if m >= skip_x:
            rows[(m - skip_x) * ny_t + k, j] = 1.0
        if k >= skip_y:
            rows[nx_n * ny_t + m * ny_n + (k - skip_y), j] = 1.0
    return jnp.asarray(rows)


def _overlap(lo1, hi1, lo2, hi2):
    return jnp.maximum(jnp.minimum(hi1, hi2) - jnp.maximum(lo1, lo2), 0.0)


def crossing_volume(hole_x, hole_y, plate: Plate, packing, order=16, packing_y=None):
    """Volume shared by the particle beds of an x-hole and a y-hole crossing at the same depth, m³.

    With z the height from the common axis and r(z) = √(R² − z²), both beds fill
    −R ≤ z ≤ H − R (H the fill height at ``packing``; with a different ``packing_y`` in the
    y-hole, the overlap reaches the lower of the two fill heights, that of min(Θ_x, Θ_y));
    at height z the x-hole's cross section covers |x − x_c| ≤ r(z) of its fill extent and
    the y-hole's |y − y_c| ≤ r(z), so V = ∫ L_x(z) L_y(z) dz by Gauss–Legendre (exact, a
    polynomial, when the crossing lies inside both extents or is cut at its centre: 16R³/3
    at full packing). Differentiable in the fill extents and packings.
    """
    radius = jnp.minimum(hole_x.radius, hole_y.radius)
    if packing_y is not None:
        packing = jnp.minimum(packing, packing_y)
    return _shared_volume(hole_x, hole_y, plate, fill_height(packing, radius), (hole_x.fill_start, hole_x.fill_end),
                          (hole_y.fill_start, hole_y.fill_end), order)


def _shared_volume(hole_x, hole_y, plate: Plate, height, extent_x, extent_y, order=16):
    """∫ L_x(z) L_y(z) dz over −R ≤ z ≤ height − R (R the smaller radius): the volume two crossing
    cylinders share within the extents (start, end) along each (``crossing_volume``)."""
    radius = jnp.minimum(hole_x.radius, hole_y.radius)
    xi, wi = np.polynomial.legendre.leggauss(order)
    half = 0.5 * height
    z = -radius + half * (jnp.asarray(xi) + 1.0)
    r = jnp.sqrt(jnp.maximum(radius**2 - z**2, 0.0))
    xc = 0.5 * plate.length + hole_y.lateral  # along the x-hole
    yc = 0.5 * plate.width + hole_x.lateral  # along the y-hole
    lx = _overlap(xc - r, xc + r, *extent_x)
    ly = _overlap(yc - r, yc + r, *extent_y)
    return jnp.sum(half * jnp.asarray(wi) * lx * ly)


_mode_coefficients = eqx.filter_jit(mode_coefficients)  # one compiled function, not many small eager ones
_evaluate = eqx.filter_jit(evaluate)
