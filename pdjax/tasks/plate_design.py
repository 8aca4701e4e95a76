"""Gradient-based design of the particle dampers in the paper's plate (docs/MODEL.md §15, "Plate").

The plate's eight holes (``plate.paper_plate``: four each way, crossing on the mid-plane)
are inputs; designed are one particle diameter and material for all holes and, **per
hole**, the packing ratio Θ and the fill extent [start, end] along the hole. ``Design``
holds unconstrained array leaves; ``to_physical`` maps them onto the feasible set, so every
iterate satisfies every constraint:

* diameter ``lo + (hi − lo)·sigmoid(u)`` on the problem's box (calibrated range, ≤ D/5);
* Θ = Θ_min + (1 − Θ_min)·sigmoid(c) per hole;
* fill length ℓ = ℓ_min + (L − ℓ_min)·sigmoid(a) (ℓ_min may be 0: an empty hole is a
  design too, as in the paper's partial arrangement), start = (L − ℓ)·sigmoid(b),
  end = min(start + ℓ, L);
* particle mass ≤ budget: the excesses Θ − Θ_min and ℓ − ℓ_min of every hole are scaled by
  one s ∈ [0, 1], the root of mass(s) = budget when the unscaled design is too heavy (else
  1). With the crossings' shared volumes the mass is no longer a polynomial in s, but it is
  monotone (the beds grow nested as s grows), so s is found by bisection and differentiated
  implicitly (one Newton step on the stopped root: ds/dθ = −∂m/∂θ / ∂m/∂s).

**Traceable plate system** (``system``): the model of ``plate_system.plate_system`` with
every design quantity an array: the modes of the empty drilled plate (design-independent,
computed once, ``PlateModes``), a fixed number of equivalent spheres per hole (each stands
for 1/n of its hole's bed, so its mass and contact stiffness scale with the traced extent
and Θ), the crossings' shared volumes from the traced extents and packings
(``plate_system.bed_volumes``), and fixed FRF search bands from the full arrangement's
coupled resonances (``plate_problem``), so nothing needs a concrete value. The spheres and
shear nodes of a fill of length ℓ sit on the extent of length √(ℓ² + ℓ_f²), ℓ_f = 1 µm
(``EXTENT_FLOOR``), and carry that extent's mass: an empty hole keeps finite, negligible
terms (0.3 mg) instead of 0/0, and a real fill changes by (ℓ_f/ℓ)²/2 < 1e-10. The reported
particle mass (``particle_mass``) uses the exact extents.

Model outputs are ``design.Outputs`` (ζ and f of the first eight elastic modes at the
measurement point, the accelerance at the four points), so ``design``'s objectives and
driver (``design.run``) apply unchanged.
"""

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from pdjax.tasks import design
from pdjax._validate import PdjaxInputError
from pdjax.tasks.calibration import SETTINGS
from pdjax.model.response import mode_bands
from pdjax.tasks.design import EPS, Outputs
from pdjax.model.frf import half_power_fit
from pdjax.bed.impact import CONTACT_SMOOTHING
from pdjax.model.linear import linear_frf
from pdjax.bed.material import DIAMETER_RANGE, TUNGSTEN_CARBIDE, Material
from pdjax.bed.packing import PSI_SETTLED, Hole, ParticleBed, fill_height
from pdjax.structures.plate import RIGID_BODY_MODES, evaluate, paper_plate
from pdjax.model.plate_system import (
    EXCITATION_XY,
    MEASUREMENT_XY,
    PLATE_STRUCTURAL_DAMPING,
    POINT_2,
    arrangement_holes,
    mode_coefficients,
    particle_terms,
    plate_system,
    resonances,
)
from pdjax.bed.pressure import GRAVITY
from pdjax.model.simulate import SLIP_RATE_SMOOTHING, ModalSystem, closure_defaults

#: Length floor of a fill in the sphere and shear terms (not in the mass), m.
EXTENT_FLOOR = 1e-6
#: Elastic modes reported (the paper's plate figures show the first eight).
REPORTED_MODES = 8
#: Modes in ``Outputs.zeta`` (traced, fixed bands): 1–5 are resolved peaks in every design;
#: 6–8 merge into the spheres' 2.4 kHz hump (docs/MODEL.md §11), whose position moves with
#: the design by more than a band: they are reported by ``report_damping`` only.
TRACED_MODES = 5
#: The paper's tested bed on the plate: tungsten carbide, 0.5 mm, Θ = 1 (docs/MODEL.md §11).
PAPER_DIAMETER, PAPER_PACKING = 0.5e-3, 1.0


class PlateModes:
    """The empty drilled plate's modes, computed once (concrete NumPy arrays): ``plate``,
    ``coefficients`` (N², 3 + modes), ``omega`` rad/s, ``phi_force`` and ``phi_measure``
    (modes, points), ``zeta`` (structural, rigid modes 0)."""

    def __init__(self, plate, num_modes, excitation_xy=EXCITATION_XY, measurement_xy=MEASUREMENT_XY):
        f, c = mode_coefficients(plate, num_modes + 1)
        f, c = np.asarray(f), np.asarray(c)
        if f[-1] - f[-2] < 1e-6 * f[-1]:
            raise PdjaxInputError(f"num_modes = {num_modes} keeps one mode of a repeated pair ({f[-2]:.1f} Hz): "
                                  f"use {num_modes - 1} or {num_modes + 1}")
        self.plate = plate
        self.coefficients = c[:, :-1]
        self.omega = 2.0 * math.pi * f[:-1]
        points = np.asarray(measurement_xy, dtype=float)
        self.phi_force = np.asarray(evaluate(plate, self.coefficients, *excitation_xy)[0])
        self.phi_measure = np.asarray(evaluate(plate, self.coefficients, points[:, 0], points[:, 1])[0])
        self.zeta = np.concatenate([np.zeros(RIGID_BODY_MODES), np.full(num_modes, PLATE_STRUCTURAL_DAMPING)])


@dataclasses.dataclass(frozen=True)
class PlateProblem:
    """The fixed part of a plate design study (SI units). Build with ``plate_problem``.

    ``length`` L of every hole (the plate's side), ``hole_diameter``, ``laterals`` (8,)
    hole axes from the centre (x-holes first); the design box (``diameter_range`` m,
    ``packing_min``, ``min_fill_length`` m); ``mass_budget`` kg, ``structure_mass`` kg (the
    empty drilled plate); the model (``basis_size``, ``num_modes``, ``spheres_per_hole``,
    ``shear_nodes``, ``force_rms`` N, ``band_hz`` Hz, ``resolution_hz``,
    ``iterations``, ``measurement`` point index), the fixed search ``bands`` (Hz) of the
    first eight modes and the lines' top ``lines_top_hz``; ``closure`` (restitution,
    contact modulus Pa, pressure scale) the shipped calibration. ``modes`` (the
    precomputed ``PlateModes``) is not compared or hashed: it follows from ``basis_size``
    and ``num_modes``.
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
    modes: PlateModes = dataclasses.field(compare=False, hash=False, repr=False, default=None)
    mass_iterations: int = 64

    @property
    def holes(self):
        return len(self.laterals)

    @property
    def holes_per_direction(self):
        return len(self.laterals) // 2

    @property
    def radius(self):
        return 0.5 * self.hole_diameter

    @property
    def freqs(self):
        """FRF lines, Hz: from half the first band's lower edge (as ``linear_damping``) to
        ``lines_top_hz``, the top of the *empty* plate's mode-8 band, so the hump of every
        lighter design than the full arrangement lies inside the lines."""
        return np.arange(0.5 * float(self.bands[0][0]), self.lines_top_hz, self.resolution_hz)

    # the interface ``design.run`` drives
    def evaluate(self, d, material):
        return evaluate_design(d, self, material)

    def starts(self, count, seed, scale=1.0):
        return starts(self.holes, count, seed, scale)

    def check_budget(self, material_name):
        check_budget(self, material_name)


def plate_problem(basis_size=12, num_modes=12, spheres_per_hole=5, shear_nodes=24, resolution_hz=None,
                  iterations=None, measurement=POINT_2, diameter_range=(0.1e-3, 0.5e-3), packing_min=0.5,
                  min_fill_length=0.0, mass_budget=None):
    """The paper's plate (``plate.paper_plate``, 300 × 300 × 13 mm, 4 + 4 holes of 6 mm) to be
    filled; the closure and test level are the beam's calibration (``calibration.SETTINGS``).

    ``mass_budget`` kg (default: the paper's partial arrangement 2, 401.6 g);
    ``spheres_per_hole`` equivalent spheres in every hole, whatever its fill. The search bands are placed on
    the coupled resonances of the full arrangement (WC 0.5 mm, Θ = 1, ``plate_system.
    resonances``, pairs within 1 % merged): fixed, so the route stays traceable; every design
    with at most that arrangement's mass has its resonances between the empty plate's and
    the full arrangement's, well inside these bands for modes 1–5. Raises
    ``PdjaxInputError`` naming the parameter when the design box is empty.
    """
    s = dict(SETTINGS)
    resolution = s["resolution_hz"] if resolution_hz is None else float(resolution_hz)
    iterations = s["iterations"] if iterations is None else int(iterations)
    plate = paper_plate(basis_size=basis_size)
    holes = plate.holes_x + plate.holes_y
    hole_diameter = float(holes[0].diameter)
    lo, hi = (float(v) for v in diameter_range)
    d_hi = min(DIAMETER_RANGE[1], hole_diameter / 5.0)
    if not (DIAMETER_RANGE[0] <= lo < hi <= d_hi):
        raise PdjaxInputError(f"diameter_range = [{lo:g}, {hi:g}] m must satisfy {DIAMETER_RANGE[0]:g} <= lo < hi "
                              f"<= {d_hi:g} m (material validity, a fifth of the hole diameter)")
    if not 0.0 < packing_min <= 1.0:
        raise PdjaxInputError(f"packing_min = {packing_min:g} is outside the allowed range (0, 1]")
    length = float(plate.length)
    if not 0.0 <= min_fill_length < length:
        raise PdjaxInputError(f"min_fill_length = {min_fill_length:g} m is outside the allowed range "
                              f"[0, {length:g}) m")
    if not REPORTED_MODES <= int(num_modes) <= basis_size**2 - RIGID_BODY_MODES - 1:
        raise PdjaxInputError(f"num_modes = {num_modes} is outside the allowed range [{REPORTED_MODES}, "
                              f"{basis_size**2 - RIGID_BODY_MODES - 1}] (eight modes are reported)")
    if not 1 <= int(spheres_per_hole) <= 50:
        raise PdjaxInputError(f"spheres_per_hole = {spheres_per_hole} is outside the allowed range [1, 50]")
    closure = tuple(float(v) for v in closure_defaults(None, None, None))
    full = plate_system(plate, ParticleBed(TUNGSTEN_CARBIDE, PAPER_DIAMETER, PAPER_PACKING), "full",
                        num_modes=num_modes, spheres_per_hole=spheres_per_hole, shear_nodes=shear_nodes)
    bands = mode_bands(resonances(full, REPORTED_MODES), 0.01)
    modes = PlateModes(plate, num_modes)
    empty_hz = modes.omega[RIGID_BODY_MODES:RIGID_BODY_MODES + REPORTED_MODES] / (2.0 * math.pi)
    top = float(mode_bands(empty_hz, 0.01)[1][-1])
    rho = float(plate.material.density)
    structure_mass = rho * float(plate.length * plate.width * plate.thickness) - sum(
        rho * math.pi * float(h.radius) ** 2 * float(h.length) for h in holes)
    problem = PlateProblem(length, hole_diameter, tuple(float(h.lateral) for h in holes), (lo, hi),
                           float(packing_min), float(min_fill_length), 0.0, structure_mass, int(basis_size),
                           int(num_modes), int(spheres_per_hole), int(shear_nodes), float(s["force_rms_n"]),
                           float(s["band_hz"]),
                           resolution, iterations, int(measurement),
                           (tuple(map(float, bands[0])), tuple(map(float, bands[1]))), top, closure, modes)
    budget = float(paper_mass(problem, "partial")) if mass_budget is None else float(mass_budget)
    if not budget > 0.0:
        raise PdjaxInputError(f"mass_budget = {budget:g} kg is outside the allowed range (0, inf) kg")
    return dataclasses.replace(problem, mass_budget=budget)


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


def starts(holes, count, seed, scale=1.0):
    """``count`` starting designs: the centre of the box, then seeded random ones."""
    return [PlateDesign.zeros(holes)] + [PlateDesign.random(holes, [seed, k], scale) for k in range(1, count)]


class PlatePhysical(eqx.Module):
    """A feasible plate design in SI units: ``diameter`` (m), per hole ``packing``,
    ``fill_start``, ``fill_end`` (m from the hole's edge), and the ``mass_scale`` s."""

    diameter: jax.Array
    packing: jax.Array
    fill_start: jax.Array
    fill_end: jax.Array
    mass_scale: jax.Array

    FIELDS = ("diameter", "packing", "fill_start", "fill_end", "mass_scale")

    def as_dict(self):
        return {k: np.asarray(getattr(self, k)).tolist() for k in self.FIELDS}

    @classmethod
    def from_dict(cls, values):
        """The inverse of ``as_dict``."""
        return cls(*(jnp.asarray(values[k], jnp.float64) for k in cls.FIELDS))


def hole_volumes(packing, start, end, problem: PlateProblem, order=16):
    """Particle volume of each hole's bed (m³, x-holes first) with exact extents: Θ π R² ℓ
    less half of every crossing's shared volume. The same quantity as
    ``plate_system.bed_volumes`` (tested equal), vectorised over the 4 × 4 crossings, and
    allowing empty holes (extent 0)."""
    n = problem.holes_per_direction
    radius = problem.radius
    lat = jnp.asarray(problem.laterals)
    own = packing * math.pi * radius**2 * (end - start)
    # crossing (i, j): x-hole i, y-hole j; both beds fill up to the lower fill height
    height = fill_height(jnp.minimum(packing[:n, None], packing[None, n:]), radius)  # (n, n)
    xi, wi = np.polynomial.legendre.leggauss(order)
    half = 0.5 * height[..., None]
    z = -radius + half * (jnp.asarray(xi) + 1.0)  # (n, n, order)
    r = jnp.sqrt(jnp.maximum(radius**2 - z**2, 0.0))
    xc = 0.5 * problem.length + lat[None, n:, None]  # along x-hole i: the y-hole's axis (square plate)
    yc = 0.5 * problem.length + lat[:n, None, None]  # along y-hole j: the x-hole's axis
    lx = _overlap(xc - r, xc + r, start[:n, None, None], end[:n, None, None])
    ly = _overlap(yc - r, yc + r, start[None, n:, None], end[None, n:, None])
    shared = jnp.sum(half * jnp.asarray(wi) * lx * ly, axis=-1)  # (n, n)
    return own - 0.5 * jnp.concatenate([jnp.sum(shared, axis=1), jnp.sum(shared, axis=0)])


def _overlap(lo1, hi1, lo2, hi2):
    return jnp.maximum(jnp.minimum(hi1, hi2) - jnp.maximum(lo1, lo2), 0.0)


def _unit_density(material):
    return PSI_SETTLED * material.density


def particle_mass(physical: PlatePhysical, problem: PlateProblem, material: Material):
    """Total particle mass of a physical plate design, kg (crossings counted once)."""
    v = hole_volumes(physical.packing, physical.fill_start, physical.fill_end, problem)
    return _unit_density(material) * jnp.sum(v)


def to_physical(d: PlateDesign, problem: PlateProblem, material: Material) -> PlatePhysical:
    """Map unconstrained ``d`` onto the feasible set of ``problem`` (see module docs)."""
    lo, hi = problem.diameter_range
    diameter = lo + (hi - lo) * jax.nn.sigmoid(d.diameter)
    L, lmin, tmin = problem.length, problem.min_fill_length, problem.packing_min
    lmin_in = lmin + EPS if lmin > 0 else 0.0
    p = (1.0 - tmin) * jax.nn.sigmoid(d.packing)  # excess over Θ_min
    q = (L - lmin_in) * jax.nn.sigmoid(d.fill_length)  # excess over ℓ_min
    target = problem.mass_budget * (1.0 - 1e-10)
    rho_b = _unit_density(material)

    def at(scale, p, q):
        theta = tmin + scale * p
        ell = lmin_in + scale * q
        start = (L - ell) * jax.nn.sigmoid(d.fill_position)
        return theta, start, jnp.minimum(start + ell, L)  # end - start >= 0 and end <= L in rounding too

    def mass(scale, p, q):
        return rho_b * jnp.sum(hole_volumes(*at(scale, p, q), problem))

    ps, qs = jax.lax.stop_gradient(p), jax.lax.stop_gradient(q)
    binding = jax.lax.stop_gradient(mass(1.0, ps, qs)) > target

    def bisect(_, bounds):
        a, b = bounds
        mid = 0.5 * (a + b)
        below = mass(mid, ps, qs) <= target
        return jnp.where(below, mid, a), jnp.where(below, b, mid)

    root = jax.lax.fori_loop(0, problem.mass_iterations, bisect, (jnp.zeros(()), jnp.ones(())))[0]
    # implicit derivative: one Newton step from the (stopped) root, ds/dθ = −m_θ / m_s
    slope = jax.jvp(lambda s: mass(s, ps, qs), (root,), (jnp.ones(()),))[1]
    ok = binding & (slope > 0)
    newton = root - (mass(root, p, q) - target) / jnp.where(ok, slope, 1.0)
    scale = jnp.where(ok, jnp.clip(newton, 0.0, 1.0), jnp.where(binding, root, 1.0))
    theta, start, end = at(scale, p, q)
    return PlatePhysical(diameter, theta, start, end, scale)


def _holes(physical: PlatePhysical, problem: PlateProblem):
    """One ``Hole`` with (8,) leaves on the floored extents, for the sphere and shear terms
    (module docs)."""
    ell = jnp.sqrt((physical.fill_end - physical.fill_start) ** 2 + EXTENT_FLOOR**2)
    n = problem.holes
    return Hole(jnp.full(n, problem.hole_diameter), jnp.full(n, problem.length + EXTENT_FLOOR), physical.fill_start,
                physical.fill_start + ell, jnp.zeros(n), jnp.asarray(problem.laterals))


def system(physical: PlatePhysical, problem: PlateProblem, material: Material) -> ModalSystem:
    """The calibrated plate ``ModalSystem`` of a physical design (traceable in every leaf):
    ``plate_system.particle_terms`` on the precomputed modes, the spheres and shear nodes
    on the floored extents (module docs)."""
    m = problem.modes
    holes = _holes(physical, problem)
    bed = ParticleBed(material, physical.diameter, jnp.max(physical.packing))  # Θ per hole: particle_terms
    volumes = hole_volumes(physical.packing, holes.fill_start, holes.fill_end, problem)
    along = (True,) * problem.holes_per_direction + (False,) * problem.holes_per_direction
    restitution, contact_modulus, pressure_scale = (jnp.asarray(v) for v in problem.closure)
    parts = particle_terms(m.plate, jnp.asarray(m.coefficients), bed, physical.packing, holes, along, volumes,
                           problem.spheres_per_hole, restitution, contact_modulus, pressure_scale,
                           problem.shear_nodes, jnp.asarray(CONTACT_SMOOTHING), jnp.asarray(GRAVITY))
    return ModalSystem(jnp.asarray(m.omega), jnp.asarray(m.zeta), jnp.asarray(m.phi_force),
                       jnp.asarray(m.phi_measure), **parts, slip_rate_smoothing=jnp.asarray(SLIP_RATE_SMOOTHING),
                       contact_smoothing=jnp.asarray(CONTACT_SMOOTHING), gravity=jnp.asarray(GRAVITY),
                       rigid_modes=RIGID_BODY_MODES)


def fits(freqs, frf, bands, modes=TRACED_MODES):
    """f and ζ of the first ``modes`` modes by ``half_power_fit`` in ``bands`` ((lo, hi),
    traced or concrete): NaN where unresolved (no resonance of the fit in its band)."""
    lo, hi = (jnp.asarray(b)[:modes] for b in bands)
    out = [half_power_fit(freqs, frf, lo[k], hi[k]) for k in range(modes)]
    return jnp.stack([r[0] for r in out]), jnp.stack([r[1] for r in out])


def evaluate_physical(physical: PlatePhysical, problem: PlateProblem, material: Material) -> Outputs:
    """Model outputs of a physical plate design on the calibrated linearised route: ζ and f
    of modes 1–5 in the fixed bands, the accelerance at the four points."""
    sys = system(physical, problem, material)
    freqs = jnp.asarray(problem.freqs)
    frf = linear_frf(sys, freqs, force_rms=problem.force_rms, band_hz=problem.band_hz, iterations=problem.iterations)
    f, z = fits(freqs, frf[problem.measurement], problem.bands)
    return Outputs(z, f, freqs, frf, particle_mass(physical, problem, material), jnp.asarray(problem.structure_mass),
                   physical)


_system = eqx.filter_jit(system)
_report_fits = jax.jit(lambda freqs, frf, lo, hi: fits(freqs, frf, (lo, hi), REPORTED_MODES))


def report_damping(physical: PlatePhysical, problem: PlateProblem, material: Material, accelerance=None):
    """f and ζ of the first eight modes for reports, with ``plate_system.plate_damping``'s
    rule (concrete, no gradient): bands placed on the design's own coupled resonances
    (``resonances``, pairs within 1 % merged), the fit at the measurement point on the
    problem's lines; NaN where a mode has no resolved peak of its own (modes 6–8 merge
    into the spheres' hump). ``accelerance`` (points, lines) reuses a computed FRF.
    **Returns** NumPy ``(frequency_hz, zeta)``, each (8,)."""
    sys = _system(physical, problem, material)
    lo, hi = mode_bands(resonances(sys, REPORTED_MODES), 0.01)
    freqs = jnp.asarray(problem.freqs)
    if accelerance is None:
        accelerance = _frf(sys, freqs, problem.force_rms, problem.band_hz, problem.iterations)
    f, z = _report_fits(freqs, jnp.asarray(accelerance)[problem.measurement], jnp.asarray(lo), jnp.asarray(hi))
    return np.asarray(f), np.asarray(z)


_frf = eqx.filter_jit(lambda sys, freqs, force_rms, band_hz, iterations: linear_frf(
    sys, freqs, force_rms=force_rms, band_hz=band_hz, iterations=iterations))


def evaluate_design(d: PlateDesign, problem: PlateProblem, material: Material) -> Outputs:
    return evaluate_physical(to_physical(d, problem, material), problem, material)


# ----------------------------------------------------------------------------- the paper's arrangements


def paper_physical(problem: PlateProblem, arrangement, diameter=PAPER_DIAMETER, packing=PAPER_PACKING):
    """The paper's ``arrangement`` ("full": arrangement 1, 671 g measured; "partial":
    arrangement 2, 402 g, ``plate_system.arrangement_holes``) as a ``PlatePhysical``
    (unfilled holes: extent 0 at their start)."""
    plate = problem.modes.plate
    filled = dict()
    fx, fy = arrangement_holes(plate, arrangement)
    for h in fx:
        filled["x", float(h.lateral)] = h
    for h in fy:
        filled["y", float(h.lateral)] = h
    start, end = [], []
    for i, lateral in enumerate(problem.laterals):
        h = filled.get(("x" if i < problem.holes_per_direction else "y", lateral))
        start.append(0.0 if h is None else float(h.fill_start))
        end.append(0.0 if h is None else float(h.fill_end))
    n = problem.holes
    return PlatePhysical(jnp.asarray(diameter), jnp.full(n, packing), jnp.asarray(start), jnp.asarray(end),
                         jnp.asarray(1.0))


def paper_mass(problem: PlateProblem, arrangement):
    """Particle mass of the paper's ``arrangement`` (WC, Θ = 1), kg."""
    return particle_mass(paper_physical(problem, arrangement), problem, design.as_material("tungsten_carbide"))


# ----------------------------------------------------------------------------- constraints


def constraints(physical: PlatePhysical, problem: PlateProblem, material: Material):
    """Every constraint with its margin (≥ 0 when satisfied), as ``design.constraints``: the
    shared rows (``design.shared_constraints``), holes named x0…x3, y0…y3."""
    return design.shared_constraints(physical, problem, particle_mass(physical, problem, material),
                                     [hole_name(i, problem) for i in range(problem.holes)])


def hole_name(i, problem: PlateProblem):
    """``x0``…``x3``, ``y0``…``y3`` (as ``plate.Plate``'s messages)."""
    n = problem.holes_per_direction
    return f"x{i}" if i < n else f"y{i - n}"


def check_budget(problem: PlateProblem, material_name):
    """Raise if the lightest design (Θ_min, ℓ_min in every hole) already exceeds the budget."""
    material = design.as_material(material_name)
    n, lmin = problem.holes, problem.min_fill_length
    least = float(_unit_density(material) * jnp.sum(hole_volumes(
        jnp.full(n, problem.packing_min), jnp.zeros(n), jnp.full(n, lmin), problem))) if lmin > 0 else 0.0
    if least > problem.mass_budget:
        raise PdjaxInputError(f"mass budget {problem.mass_budget:g} kg is below the lightest {material_name} design "
                              f"({least:g} kg at packing_min and min_fill_length in every hole): raise "
                              "mass_budget_g or lower packing_min / min_fill_length_mm")


__all__ = ["PlateDesign", "PlatePhysical", "PlateProblem", "constraints", "evaluate_design", "evaluate_physical",
           "paper_physical", "particle_mass", "plate_problem", "system", "to_physical"]
