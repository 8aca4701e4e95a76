"""The design space of particle dampers in a plate (docs/MODEL.md §15, "Plate"; §20).

The plate's holes (the paper's eight, ``plate.paper_plate``: four each way, crossing on the
mid-plane; or those of a plate of your own, ``plate_space(host=)``) are inputs; designed are
one particle diameter and material for all holes and, **per hole**, the packing ratio Θ and
the fill extent [start, end] along the hole.
``PlateSpace`` (build with ``plate_space``) maps an unconstrained ``PlateDesign`` onto the
feasible set, so every iterate satisfies every constraint:

* diameter ``lo + (hi − lo)·sigmoid(u)`` on the space's box (calibrated range, ≤ D/5);
* Θ = Θ_min + (1 − Θ_min)·sigmoid(c) per hole;
* fill length ℓ = ℓ_min + (L − ℓ_min)·sigmoid(a) (ℓ_min may be 0: an empty hole is a
  design too, as in the paper's partial arrangement), start = (L − ℓ)·sigmoid(b),
  end = min(start + ℓ, L);
* particle mass ≤ budget: the excesses Θ − Θ_min and ℓ − ℓ_min of every hole are scaled by
  one s ∈ [0, 1] (``space.budget_scale``). With the crossings' shared volumes the mass is
  no longer a polynomial in s, but it is monotone (the beds grow nested as s grows), so s
  is found by bisection and differentiated implicitly.

**Traceable plate system** (``PlateSpace.system``): the one coupling
(``pdjax.model.system.modal_system``) with every design quantity an array: the modes of the empty drilled plate
(design-independent, computed once, ``PlateModes``), a fixed number of equivalent spheres
per hole (each stands for 1/n of its hole's bed, so its mass and contact stiffness scale
with the traced extent and Θ), the crossings' shared volumes from the traced extents and
packings, and fixed FRF search bands from the full arrangement's coupled resonances
(``plate_space``), so nothing needs a concrete value. The spheres and shear nodes of a fill
of length ℓ sit on the extent of length √(ℓ² + ℓ_f²), ℓ_f = 1 µm (``EXTENT_FLOOR``), and
carry that extent's mass: an empty hole keeps finite, negligible terms (0.3 mg) instead of
0/0, and a real fill changes by (ℓ_f/ℓ)²/2 < 1e-10. The reported particle mass
(``particle_mass``) uses the exact extents.
"""

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from pdjax._validate import PdjaxInputError
from pdjax.bed.closure import closure_defaults
from pdjax.bed.material import DIAMETER_RANGE, TUNGSTEN_CARBIDE
from pdjax.bed.packing import PSI_SETTLED, Hole, ParticleBed, fill_height
from pdjax.model.bands import mode_bands, resonances
from pdjax.model.linear import linear_frf
from pdjax.model.system import ModalSystem, modal_system
from pdjax.paper.specimens import PLATE_SETUP, POINT_2, arrangement_system, paper_plate
from pdjax.paper.specimens import arrangement as paper_arrangement
from pdjax.structures.base import Modes, TestSetup
from pdjax.structures.plate import Plate, mode_coefficients
from pdjax.tasks.calibration import SETTINGS
from pdjax.tasks.design.space import (
    EPS,
    AbstractDesignSpace,
    AbstractPhysical,
    as_material,
    budget_scale,
    closure_settings,
    fits,
)

#: Length floor of a fill in the sphere and shear terms (not in the mass), m.
EXTENT_FLOOR = 1e-6
#: Elastic modes reported (the paper's plate figures show the first eight). Modes 1–5 are
#: resolved peaks in every design and traced in ``Outputs``; 6–8 merge into the spheres'
#: 2.4 kHz hump (docs/MODEL.md §11), whose position moves with the design by more than a
#: band: they are reported by ``PlateSpace.report_damping`` only.
REPORTED_MODES = 8
#: The paper's tested bed on the plate: tungsten carbide, 0.5 mm, Θ = 1 (docs/MODEL.md §11).
PAPER_DIAMETER, PAPER_PACKING = 0.5e-3, 1.0


class PlateModes:
    """The empty drilled plate's modes, computed once: ``plate``, ``modes`` (``Modes``: rigid
    and ``num_modes`` elastic, Ritz coefficients (N², 3 + modes)), ``omega`` rad/s (NumPy),
    ``zeta`` the structural damping of the elastic modes."""

    def __init__(self, plate, num_modes):
        f, c = mode_coefficients(plate, num_modes + 1)
        f, c = np.asarray(f), np.asarray(c)
        if f[-1] - f[-2] < 1e-6 * f[-1]:
            raise PdjaxInputError(f"num_modes = {num_modes} keeps one mode of a repeated pair ({f[-2]:.1f} Hz): "
                                  f"use {num_modes - 1} or {num_modes + 1}")
        self.plate = plate
        self.omega = 2.0 * math.pi * f[:-1]
        self.modes = Modes(jnp.asarray(self.omega), jnp.asarray(c[:, :-1]), jnp.asarray(2.0 * math.pi * f[-1]))
        self.zeta = np.asarray(plate.structural_damping(num_modes))


class PlateDesign(eqx.Module):
    """Unconstrained design variables of the plate: ``diameter`` () and per hole (8,, x-holes
    first) ``packing``, ``fill_length``, ``fill_position``."""

    diameter: jax.Array
    packing: jax.Array
    fill_length: jax.Array
    fill_position: jax.Array

    @staticmethod
    def zeros(holes):
        """The centre of the box: mid diameter, Θ and length, centred fills."""
        z = jnp.zeros(holes)
        return PlateDesign(jnp.zeros(()), z, z, z)

    @staticmethod
    def random(holes, seed, scale=1.0):
        """A seeded random start: standard normal leaves times ``scale``."""
        rng = np.random.default_rng(seed)

        def g(*shape):
            return jnp.asarray(scale * rng.standard_normal(shape))

        return PlateDesign(g(), g(holes), g(holes), g(holes))


class PlatePhysical(AbstractPhysical):
    """A feasible plate design in SI units: ``diameter`` (m), per hole ``packing``,
    ``fill_start``, ``fill_end`` (m from the hole's edge), and the ``mass_scale`` s."""

    diameter: jax.Array
    packing: jax.Array
    fill_start: jax.Array
    fill_end: jax.Array
    mass_scale: jax.Array

    FIELDS = ("diameter", "packing", "fill_start", "fill_end", "mass_scale")


def _overlap(lo1, hi1, lo2, hi2):
    return jnp.maximum(jnp.minimum(hi1, hi2) - jnp.maximum(lo1, lo2), 0.0)


class PlateSpace(AbstractDesignSpace):
    """The plate's design space (SI units). Build with ``plate_space``.

    ``length`` L of the plate along x (the x-holes' length; ``width`` along y, the y-holes',
    0: square), ``hole_diameter``, ``laterals`` hole axes from the centre (x-holes first, the
    first ``x_holes`` of them; 0: half), ``offsets`` their depths (default the mid-plane); the
    test points ``setup_points`` ((x, y) of the force, ((x, y), …) of the responses, m; default
    the paper's); the design box (``diameter_range`` m,
    ``packing_min``, ``min_fill_length`` m); ``mass_budget`` kg, ``structure_mass`` kg (the
    empty drilled plate); the model (``basis_size``, ``num_modes``, ``spheres_per_hole``,
    ``shear_nodes``, ``force_rms`` N, ``band_hz`` Hz, ``resolution_hz``, ``iterations``,
    ``measurement`` point index), the fixed search ``bands`` (Hz) of the first eight modes
    and the lines' top ``lines_top_hz``; ``closure`` (restitution, contact modulus Pa,
    pressure scale) the shipped calibration; ``modes`` the precomputed ``PlateModes``;
    ``mass_iterations`` the bisection steps of the budget's scale.
    """

    length: float
    hole_diameter: float
    laterals: tuple
    diameter_range: tuple
    packing_min: float
    min_fill_length: float
    mass_budget: float
    structure_mass: float
    basis_size: int
    num_modes: int
    spheres_per_hole: int
    shear_nodes: int
    force_rms: float
    band_hz: float
    resolution_hz: float
    iterations: int
    measurement: int
    bands: tuple
    lines_top_hz: float
    closure: tuple
    modes: PlateModes = None
    mass_iterations: int = 64
    granular: tuple = ()
    # a plate of your own (``plate_space(host=)``), as hashable values; empty: the paper's plate
    width: float = 0.0
    x_holes: int = 0
    offsets: tuple = ()
    setup_points: tuple = ()

    design_class = PlateDesign
    physical_class = PlatePhysical
    budget_option = "mass_budget_g"
    spectral = False

    @property
    def holes(self):
        return len(self.laterals)

    @property
    def holes_per_direction(self):
        """The number of x-holes (they come first; the rest run along y)."""
        return self.x_holes or len(self.laterals) // 2

    @property
    def plan_width(self):
        """The plate's side along y, m."""
        return self.width or self.length

    @property
    def hole_lengths(self):
        """Each hole's length (an x-hole runs the plate's length, a y-hole its width), m."""
        n = self.holes_per_direction
        return (self.length,) * n + (self.plan_width,) * (self.holes - n)

    @property
    def hole_offsets(self):
        return self.offsets or (0.0,) * self.holes

    @property
    def setup(self):
        """The plate's ``TestSetup``: the paper's, or the structure file's."""
        if not self.setup_points:
            return PLATE_SETUP
        force, points = self.setup_points
        return TestSetup(np.asarray(force), np.asarray(points))  # concrete, also under tracing

    @property
    def radius(self):
        return 0.5 * self.hole_diameter

    @property
    def freqs(self):
        """FRF lines, Hz: from half the first band's lower edge (as ``linear_damping``) to
        ``lines_top_hz``, the top of the *empty* plate's mode-8 band, so the hump of every
        lighter design than the full arrangement lies inside the lines."""
        return np.arange(0.5 * float(self.bands[0][0]), self.lines_top_hz, self.resolution_hz)

    @property
    def hole_names(self):
        """``x0``…``x3``, ``y0``…``y3`` (as ``plate.Plate``'s messages)."""
        n = self.holes_per_direction
        return [f"x{i}" if i < n else f"y{i - n}" for i in range(self.holes)]

    def hole_volumes(self, packing, start, end, order=16):
        """Particle volume of each hole's bed (m³, x-holes first) with exact extents: Θ π R² ℓ
        less half of every crossing's shared volume. The same quantity as
        ``Plate.bed_volumes`` (tested equal), vectorised over the 4 × 4 crossings, and
        allowing empty holes (extent 0)."""
        n = self.holes_per_direction
        radius = self.radius
        lat = jnp.asarray(self.laterals)
        own = packing * math.pi * radius**2 * (end - start)
        # crossing (i, j): x-hole i, y-hole j; both beds fill up to the lower fill height
        height = fill_height(jnp.minimum(packing[:n, None], packing[None, n:]), radius)  # (n, n)
        xi, wi = np.polynomial.legendre.leggauss(order)
        half = 0.5 * height[..., None]
        z = -radius + half * (jnp.asarray(xi) + 1.0)  # (n, n, order)
        r = jnp.sqrt(jnp.maximum(radius**2 - z**2, 0.0))
        xc = 0.5 * self.length + lat[None, n:, None]  # along x-hole i: the y-hole's axis
        yc = 0.5 * self.plan_width + lat[:n, None, None]  # along y-hole j: the x-hole's axis
        lx = _overlap(xc - r, xc + r, start[:n, None, None], end[:n, None, None])
        ly = _overlap(yc - r, yc + r, start[None, n:, None], end[None, n:, None])
        depth = np.asarray(self.hole_offsets)
        crossing = np.abs(depth[:n, None] - depth[None, n:]) < 2.0 * radius  # same depth (else a diameter apart)
        shared = jnp.where(crossing, jnp.sum(half * jnp.asarray(wi) * lx * ly, axis=-1), 0.0)  # (x-holes, y-holes)
        return own - 0.5 * jnp.concatenate([jnp.sum(shared, axis=1), jnp.sum(shared, axis=0)])

    def particle_mass(self, physical: PlatePhysical, material):
        """Total particle mass of a physical plate design, kg (crossings counted once)."""
        v = self.hole_volumes(physical.packing, physical.fill_start, physical.fill_end)
        return PSI_SETTLED * material.density * jnp.sum(v)

    def lightest_mass(self, material):
        n, lmin = self.holes, self.min_fill_length
        if lmin <= 0:
            return 0.0
        return float(PSI_SETTLED * material.density * jnp.sum(self.hole_volumes(
            jnp.full(n, self.packing_min), jnp.zeros(n), jnp.full(n, lmin))))

    def to_physical(self, d: PlateDesign, material) -> PlatePhysical:
        """Map unconstrained ``d`` onto the feasible set (module docs)."""
        lo, hi = self.diameter_range
        diameter = lo + (hi - lo) * jax.nn.sigmoid(d.diameter)
        L, lmin, tmin = jnp.asarray(self.hole_lengths), self.min_fill_length, self.packing_min
        lmin_in = lmin + EPS if lmin > 0 else 0.0
        p = (1.0 - tmin) * jax.nn.sigmoid(d.packing)  # excess over Θ_min
        q = (L - lmin_in) * jax.nn.sigmoid(d.fill_length)  # excess over ℓ_min
        rho_b = PSI_SETTLED * material.density

        def at(scale, p, q):
            theta = tmin + scale * p
            ell = lmin_in + scale * q
            start = (L - ell) * jax.nn.sigmoid(d.fill_position)
            return theta, start, jnp.minimum(start + ell, L)  # end - start >= 0 and end <= L in rounding too

        def mass(scale, p, q):
            return rho_b * jnp.sum(self.hole_volumes(*at(scale, p, q)))

        scale = budget_scale(mass, p, q, self.mass_budget * (1.0 - 1e-10), self.mass_iterations)
        theta, start, end = at(scale, p, q)
        return PlatePhysical(diameter, theta, start, end, scale)

    def floored_holes(self, physical: PlatePhysical):
        """The holes (x-holes first) on the floored extents, for the sphere and shear terms
        (module docs)."""
        ell = jnp.sqrt((physical.fill_end - physical.fill_start) ** 2 + EXTENT_FLOOR**2)
        return tuple(Hole(self.hole_diameter, length + EXTENT_FLOOR, physical.fill_start[i],
                          physical.fill_start[i] + ell[i], offset, lateral)
                     for i, (length, offset, lateral) in enumerate(zip(self.hole_lengths, self.hole_offsets,
                                                                         self.laterals)))

    def system(self, physical: PlatePhysical, material) -> ModalSystem:
        """The calibrated plate ``ModalSystem`` of a physical design (traceable in every leaf):
        ``modal_system`` on the precomputed modes, one bed per hole, the spheres and shear
        nodes on the floored extents (module docs)."""
        m = self.modes
        holes = self.floored_holes(physical)
        n = self.holes_per_direction
        plate = eqx.tree_at(lambda p: (p.holes_x, p.holes_y), m.plate, (holes[:n], holes[n:]))
        beds = tuple(ParticleBed(material, physical.diameter, physical.packing[i]) for i in range(self.holes))
        # the granular closure, or the contact closure's (restitution, contact modulus, pressure scale)
        closure = self.closure_kwargs() or dict(zip(("restitution", "contact_modulus", "pressure_scale"),
                                                    (jnp.asarray(v) for v in self.closure)))
        return modal_system(plate, beds, self.num_modes, m.zeta, self.setup, self.spheres_per_hole,
                            shear_nodes=self.shear_nodes, modes=m.modes, **closure)

    def constraints(self, physical: PlatePhysical, material):
        """Every constraint with its margin: the shared rows, holes named x0…x3, y0…y3."""
        return self.shared_constraints(physical, self.particle_mass(physical, material))

    def report_damping(self, physical: PlatePhysical, material, accelerance=None):
        """f and ζ of the first eight modes for reports, with the plate protocol's band rule
        (concrete, no gradient): bands placed on the design's own coupled resonances
        (``resonances``, pairs within 1 % merged), the fit at the measurement point on the
        space's lines; NaN where a mode has no resolved peak of its own (modes 6–8 merge
        into the spheres' hump). ``accelerance`` (points, lines) reuses a computed FRF.
        **Returns** NumPy ``(frequency_hz, zeta)``, each (8,)."""
        sys = _jit_system(self, physical, material)
        lo, hi = mode_bands(resonances(sys, REPORTED_MODES), 0.01)
        freqs = jnp.asarray(self.freqs)
        if accelerance is None:
            accelerance = _jit_frf(sys, freqs, self.force_rms, self.band_hz, self.iterations)
        f, z = _report_fits(freqs, jnp.asarray(accelerance)[self.measurement], jnp.asarray(lo), jnp.asarray(hi))
        return np.asarray(f), np.asarray(z)

    def paper_physical(self, arrangement, diameter=PAPER_DIAMETER, packing=PAPER_PACKING):
        """The paper's ``arrangement`` ("full": arrangement 1, 671 g measured; "partial":
        arrangement 2, 402 g, ``paper.arrangement``) as a ``PlatePhysical``
        (unfilled holes: extent 0 at their start). A plate of your own has "full" only: every
        hole filled over its length."""
        n = self.holes
        if self.setup_points:
            if arrangement != "full":
                raise PdjaxInputError(f"arrangement = {arrangement!r}: a plate of your own has only 'full'")
            return PlatePhysical(jnp.asarray(diameter), jnp.full(n, packing), jnp.zeros(n),
                                 jnp.asarray(self.hole_lengths), jnp.asarray(1.0))
        plate, filled, _ = paper_arrangement(self.modes.plate, arrangement)
        holes = plate.holes()
        start = [float(h.fill_start) if f else 0.0 for h, f in zip(holes, filled)]
        end = [float(h.fill_end) if f else 0.0 for h, f in zip(holes, filled)]
        return PlatePhysical(jnp.asarray(diameter), jnp.full(n, packing), jnp.asarray(start), jnp.asarray(end),
                             jnp.asarray(1.0))

    def paper_mass(self, arrangement):
        """Particle mass of the paper's ``arrangement`` (WC, Θ = 1), kg."""
        return self.particle_mass(self.paper_physical(arrangement), as_material("tungsten_carbide"))


_jit_system = eqx.filter_jit(lambda space, physical, material: space.system(physical, material))
_report_fits = jax.jit(lambda freqs, frf, lo, hi: fits(freqs, frf, (lo, hi), REPORTED_MODES))
_jit_frf = eqx.filter_jit(lambda sys, freqs, force_rms, band_hz, iterations: linear_frf(
    sys, freqs, force_rms=force_rms, band_hz=band_hz, iterations=iterations))


def _with_basis(plate: Plate, basis_size):
    """``plate`` on ``basis_size`` × ``basis_size`` Ritz functions (everything else as it is)."""
    if plate.basis_size == basis_size:
        return plate
    return Plate(plate.length, plate.width, plate.thickness, plate.material, plate.holes_x, plate.holes_y,
                 basis_size=basis_size, damping=plate.damping, edges=plate.edges, theory=plate.theory)


def plate_space(basis_size=12, num_modes=12, spheres_per_hole=5, shear_nodes=24, resolution_hz=None,
                iterations=None, measurement=POINT_2, diameter_range=(0.1e-3, 0.5e-3), packing_min=0.5,
                min_fill_length=0.0, mass_budget=None, closure="contact", force_rms=None, host=None, setup=None):
    """The paper's plate (``plate.paper_plate``, 300 × 300 × 13 mm, 4 + 4 holes of 6 mm) to be
    filled; the closure and test level are the beam's calibration (``calibration.SETTINGS``), or
    with ``closure`` = "granular" the granular closure at the paper's 10 N (``force_rms`` N RMS
    overrides the level: ``space.closure_settings``). With ``host`` (a ``Plate`` of your own,
    e.g. a structure file's, on ``basis_size`` functions, and its test points ``setup``), that
    plate's plan, thickness, material, edges, theory, damping and holes (one diameter; each
    running its side) instead; its reference is every hole filled ("full").

    ``mass_budget`` kg (default: the paper's partial arrangement 2, 401.6 g; a plate of your own:
    half its full fill's mass); ``spheres_per_hole`` equivalent spheres in every hole, whatever
    its fill. The search bands are placed on the coupled resonances of the full arrangement (WC
    0.5 mm, Θ = 1, ``model.bands.resonances``, pairs within 1 % merged): fixed, so the route
    stays traceable; every design with at most that arrangement's mass has its resonances
    between the empty plate's and the full arrangement's, well inside these bands for modes 1–5.
    Raises ``PdjaxInputError`` naming the parameter when the design box is empty.
    """
    s = dict(SETTINGS)
    resolution = s["resolution_hz"] if resolution_hz is None else float(resolution_hz)
    granular, level, iterations = closure_settings(closure, force_rms, iterations)
    plate = paper_plate(basis_size=basis_size) if host is None else _with_basis(host, basis_size)
    holes = plate.holes_x + plate.holes_y
    diameters = {float(h.diameter) for h in holes}
    if len(diameters) != 1:
        raise PdjaxInputError(f"the plate's holes have diameters {sorted(diameters)} m: a design study needs one "
                              "diameter for every hole" if holes else "the plate has no holes to fill")
    for i, h in enumerate(holes):
        side = float(plate.length if i < len(plate.holes_x) else plate.width)
        if abs(float(h.length) - side) > 1e-9:
            raise PdjaxInputError(f"hole {i} is {float(h.length):g} m long: a design study's holes run the plate's "
                                  f"side ({side:g} m)")
    hole_diameter = diameters.pop()
    lo, hi = (float(v) for v in diameter_range)
    d_hi = min(DIAMETER_RANGE[1], hole_diameter / 5.0)
    if not (DIAMETER_RANGE[0] <= lo < hi <= d_hi):
        raise PdjaxInputError(f"diameter_range = [{lo:g}, {hi:g}] m must satisfy {DIAMETER_RANGE[0]:g} <= lo < hi "
                              f"<= {d_hi:g} m (material validity, a fifth of the hole diameter)")
    if not 0.0 < packing_min <= 1.0:
        raise PdjaxInputError(f"packing_min = {packing_min:g} is outside the allowed range (0, 1]")
    length, width = float(plate.length), float(plate.width)
    shortest = min(float(h.length) for h in holes)
    if not 0.0 <= min_fill_length < shortest:
        raise PdjaxInputError(f"min_fill_length = {min_fill_length:g} m is outside the allowed range "
                              f"[0, {shortest:g}) m")
    rigid = plate.rigid_modes
    if not REPORTED_MODES <= int(num_modes) <= basis_size**2 - rigid - 1:
        raise PdjaxInputError(f"num_modes = {num_modes} is outside the allowed range [{REPORTED_MODES}, "
                              f"{basis_size**2 - rigid - 1}] (eight modes are reported)")
    if not 1 <= int(spheres_per_hole) <= 50:
        raise PdjaxInputError(f"spheres_per_hole = {spheres_per_hole} is outside the allowed range [1, 50]")
    contact = tuple(float(v) for v in closure_defaults(None, None, None))
    reference_bed = ParticleBed(TUNGSTEN_CARBIDE, PAPER_DIAMETER, PAPER_PACKING)
    if host is None:
        full = arrangement_system(plate, reference_bed, "full", num_modes=num_modes, spheres_per_hole=spheres_per_hole,
                                  shear_nodes=shear_nodes)
    else:  # every hole filled over its length
        whole = tuple(Hole(h.diameter, h.length, 0.0, h.length, h.offset, h.lateral) for h in holes)
        nx = len(plate.holes_x)
        filled = eqx.tree_at(lambda p: (p.holes_x, p.holes_y), plate, (whole[:nx], whole[nx:]))
        full = modal_system(filled, (reference_bed,) * len(holes), int(num_modes), setup=setup,
                            spheres_per_hole=spheres_per_hole, shear_nodes=shear_nodes)
    bands = mode_bands(resonances(full, REPORTED_MODES), 0.01)
    modes = PlateModes(plate, num_modes)
    empty_hz = modes.omega[rigid:rigid + REPORTED_MODES] / (2.0 * math.pi)
    top = float(mode_bands(empty_hz, 0.01)[1][-1])
    own = {} if host is None else {
        "width": width, "x_holes": len(plate.holes_x), "offsets": tuple(float(h.offset) for h in holes),
        "setup_points": (tuple(float(v) for v in np.asarray(setup.excitation)),
                         tuple(tuple(float(v) for v in p) for p in np.asarray(setup.measurement)))}
    space = PlateSpace(length, hole_diameter, tuple(float(h.lateral) for h in holes), (lo, hi),
                       float(packing_min), float(min_fill_length), 0.0, float(plate.empty_mass), int(basis_size),
                       int(num_modes), int(spheres_per_hole), int(shear_nodes), level,
                       float(s["band_hz"]), resolution, iterations, int(measurement),
                       (tuple(map(float, bands[0])), tuple(map(float, bands[1]))), top, contact, modes,
                       granular=granular, **own)
    if mass_budget is not None:
        budget = float(mass_budget)
    else:
        budget = float(space.paper_mass("partial")) if host is None else 0.5 * float(space.paper_mass("full"))
    if not budget > 0.0:
        raise PdjaxInputError(f"mass_budget = {budget:g} kg is outside the allowed range (0, inf) kg")
    return dataclasses.replace(space, mass_budget=budget)


__all__ = ["EXTENT_FLOOR", "PAPER_DIAMETER", "PAPER_PACKING", "REPORTED_MODES", "PlateDesign", "PlateModes",
           "PlatePhysical", "PlateSpace", "plate_space"]
