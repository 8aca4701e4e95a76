"""The design space of particle dampers in a drilled beam (docs/MODEL.md, "Design optimisation").

``BeamSpace`` (build with ``beam_space``) maps an unconstrained ``BeamDesign`` onto the
feasible set by construction, so every point an optimiser visits satisfies every constraint:

* particle diameter: ``lo + (hi − lo)·sigmoid(u)`` on the space's diameter box (inside the
  material's validity range and below a fifth of the hole diameter);
* per hole, the fill length ``ℓ = ℓ_min + (L − ℓ_min)·sigmoid(a)`` and its position
  ``start = (L − ℓ)·sigmoid(b)``, ``end = L − (L − ℓ)·sigmoid(−b)`` (inside the hole);
* per hole, the packing ratio ``Θ = Θ_min + (1 − Θ_min)·sigmoid(c)``;
* the total particle mass ≤ budget: the excesses ``Θ − Θ_min`` and ``ℓ − ℓ_min`` of every
  hole are scaled by one factor ``s`` ≤ 1, the smooth minimum of 1 and the root of
  ``mass(s) = budget`` (a quadratic in ``s``), so the mass never exceeds the budget;
* hole placement: offsets ``o = o_max·tanh(v)`` with ``o_max = H/2 − R − min_wall``; lateral
  positions ordered, with the free width (section width less the holes' and walls' widths)
  shared out by a softmax over ``n + 1`` gaps (side wall, between holes, side wall), so the
  holes never overlap and keep ``min_wall`` to each other and to every face.

The beam's mass is a quadratic in s, so its budget root is closed-form. The general
mechanism (``space.budget_scale``: bisection + implicit derivative, which the plate uses)
would find the same root but cannot serve the beam's *smooth* minimum of 1 and the root,
which needs the root beyond 1 too (the scale eases below 1 as the budget nears binding,
instead of a kink): the beam keeps its closed form, so its designs are unchanged.

Model outputs come from the calibrated linearised route (``calibration.SETTINGS``), its
lines solved by eigen-expansion (``linear_frf(..., spectral=True)``: forward ~3× and gradient
~1.7× faster than the LU per line, docs/MODEL.md §16).
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from pdjax._validate import PdjaxInputError
from pdjax.bed.material import DIAMETER_RANGE, STEEL
from pdjax.bed.packing import PSI_SETTLED, Hole, ParticleBed
from pdjax.model.bands import mode_bands
from pdjax.model.system import modal_system
from pdjax.paper.specimens import BEAM_SETUP, EMPTY_BEAM_DAMPING, paper_beam
from pdjax.structures.beam import Beam, Section
from pdjax.tasks.calibration import SETTINGS
from pdjax.tasks.design.space import EPS, AbstractDesignSpace, AbstractPhysical, closure_settings, constraint_row


class BeamDesign(eqx.Module):
    """Unconstrained design variables of the beam (every leaf an array).

    ``diameter`` (), and per hole (n,): ``packing``, ``fill_length``, ``fill_position``,
    ``offset``; ``lateral`` (n + 1,) softmax logits of the free width's share.
    """

    diameter: jax.Array
    packing: jax.Array
    fill_length: jax.Array
    fill_position: jax.Array
    offset: jax.Array
    lateral: jax.Array

    @staticmethod
    def zeros(holes):
        """The centre of the box: mid diameter, Θ and length, centred fills, mid-plane holes
        evenly spread."""
        z = jnp.zeros(holes)
        return BeamDesign(jnp.zeros(()), z, z, z, z, jnp.zeros(holes + 1))

    @staticmethod
    def random(holes, seed, scale=1.0):
        """A seeded random start: standard normal leaves times ``scale`` (NumPy generator)."""
        rng = np.random.default_rng(seed)

        def g(*shape):
            return jnp.asarray(scale * rng.standard_normal(shape))

        return BeamDesign(g(), g(holes), g(holes), g(holes), g(holes), g(holes + 1))


class BeamPhysical(AbstractPhysical):
    """A feasible beam design in SI units: ``diameter`` (m), per hole ``packing``,
    ``fill_start``, ``fill_end``, ``offset``, ``lateral`` (m), and the ``mass_scale`` s
    applied to meet the budget (1: budget not binding)."""

    diameter: jax.Array
    packing: jax.Array
    fill_start: jax.Array
    fill_end: jax.Array
    offset: jax.Array
    lateral: jax.Array
    mass_scale: jax.Array

    FIELDS = ("diameter", "packing", "fill_start", "fill_end", "offset", "lateral", "mass_scale")


class BeamSpace(AbstractDesignSpace):
    """The beam's design space (SI units). Build with ``beam_space``.

    Geometry of the free–free beam (``length``, ``width``, ``height``, ``min_wall``,
    ``modulus_scale``), ``holes`` count and ``hole_diameter``; the design box
    (``diameter_range`` m, ``packing_min``, ``min_fill_length`` m, ``max_offset`` m);
    ``mass_budget`` kg; the linearised model's settings (``num_modes``,
    ``spheres_per_hole``, ``shear_nodes``, ``force_rms``, ``band_hz``, ``resolution_hz``,
    ``iterations``, ``measurement``) and the static FRF search ``bands`` (Hz);
    ``mass_smoothing`` the temperature of the budget's smooth minimum.
    """

    length: float
    width: float
    height: float
    min_wall: float
    modulus_scale: float
    holes: int
    hole_diameter: float
    diameter_range: tuple
    packing_min: float
    min_fill_length: float
    max_offset: float
    mass_budget: float
    structure_mass: float
    num_modes: int
    spheres_per_hole: int
    shear_nodes: int
    force_rms: float
    band_hz: float
    resolution_hz: float
    iterations: int
    measurement: int
    bands: tuple
    granular: tuple = ()
    mass_smoothing: float = 0.01
    # a beam of your own (``beam_space(host=)``), as hashable values; empty: the paper's steel beam
    host_material: tuple = ()  # (density kg/m³, Young's modulus Pa, Poisson ratio)
    host_damping: tuple = ()  # structural damping ratios per mode
    boundary: str = "free-free"
    theory: str = "euler-bernoulli"
    host_holes: tuple = ()  # ((offset m, lateral m), ...): where its holes are
    setup_points: tuple = ()  # (excitation m, (measurement m, ...))

    def _host(self):
        """(material, damping, setup) of the beam: the paper's or your own."""
        if not self.host_material:
            return STEEL, EMPTY_BEAM_DAMPING, BEAM_SETUP
        from pdjax.bed.material import Material
        from pdjax.structures.base import TestSetup

        force, points = self.setup_points
        return (Material(*self.host_material, name="host"), self.host_damping,
                TestSetup(jnp.asarray(force), jnp.asarray(points)))

    design_class = BeamDesign
    physical_class = BeamPhysical
    budget_option = "mass_budget_fraction"
    spectral = True

    @property
    def radius(self):
        return 0.5 * self.hole_diameter

    @property
    def lateral_limit(self):
        """Largest |lateral| of a hole axis that keeps ``min_wall`` to the side faces, m."""
        return 0.5 * self.width - self.radius - self.min_wall - EPS

    @property
    def pitch(self):
        """Smallest distance between adjacent hole axes (diameter + wall), m."""
        return self.hole_diameter + self.min_wall + EPS

    @property
    def free_width(self):
        return 2.0 * self.lateral_limit - (self.holes - 1) * self.pitch

    @property
    def freqs(self):
        """FRF lines of the linearised route, Hz (as ``linear_damping``)."""
        lo, hi = self.bands
        return np.arange(0.5 * float(lo[0]), float(hi[-1]), self.resolution_hz)

    @property
    def hole_names(self):
        return range(self.holes)

    def unit_mass(self, material):
        """Particle mass per (Θ · m of fill), kg/m: ψρπR²."""
        return PSI_SETTLED * material.density * math.pi * self.radius**2

    def to_physical(self, design: BeamDesign, material) -> BeamPhysical:
        """Map unconstrained ``design`` onto the feasible set (module docs)."""
        lo, hi = self.diameter_range
        diameter = lo + (hi - lo) * jax.nn.sigmoid(design.diameter)
        L, lmin, tmin = self.length, self.min_fill_length + EPS, self.packing_min
        theta = tmin + (1.0 - tmin) * jax.nn.sigmoid(design.packing)
        ell = lmin + (L - lmin) * jax.nn.sigmoid(design.fill_length)
        # mass budget: scale the excesses over the minima by s so that mass(s) <= budget
        c = self.unit_mass(material)
        p, q = theta - tmin, ell - lmin
        a2 = c * jnp.sum(p * q)
        a1 = c * jnp.sum(tmin * q + p * lmin)
        a0 = c * self.holes * tmin * lmin - self.mass_budget  # <= 0 (check_budget)
        root = 2.0 * (-a0) / (a1 + jnp.sqrt(a1**2 - 4.0 * a2 * a0) + 1e-300)
        tau = self.mass_smoothing
        s = -tau * jnp.logaddexp(-1.0 / tau, -root / tau) * (1.0 - 1e-9)
        s = jnp.clip(s, 0.0, 1.0)
        theta = tmin + s * p
        ell = lmin + s * q
        slack = L - ell
        start = slack * jax.nn.sigmoid(design.fill_position)
        end = L - slack * jax.nn.sigmoid(-design.fill_position)
        offset = self.max_offset * jnp.tanh(design.offset)
        share = jax.nn.softmax(design.lateral) * self.free_width
        lateral = -self.lateral_limit + jnp.cumsum(share[:-1]) + self.pitch * jnp.arange(self.holes)
        return BeamPhysical(diameter, theta, start, end, offset, lateral, s)

    def particle_mass(self, physical: BeamPhysical, material):
        """Total particle mass of a physical design, kg (ψρΘπR²ℓ summed over holes)."""
        return self.unit_mass(material) * jnp.sum(physical.packing * (physical.fill_end - physical.fill_start))

    def lightest_mass(self, material):
        return float(self.unit_mass(material)) * self.holes * self.packing_min * self.min_fill_length

    def build(self, physical: BeamPhysical, material):
        """The ``Beam`` and one ``ParticleBed`` per hole of a physical design."""
        holes = tuple(Hole(self.hole_diameter, self.length, physical.fill_start[i], physical.fill_end[i],
                           physical.offset[i], physical.lateral[i]) for i in range(self.holes))
        section = Section(self.width, self.height, holes, min_wall=self.min_wall)
        material, damping, _ = self._host()
        beam = Beam(self.length, section, material, self.modulus_scale, damping=damping, boundary=self.boundary,
                    theory=self.theory)
        beds = tuple(ParticleBed(material, physical.diameter, physical.packing[i]) for i in range(self.holes))
        return beam, beds

    def system(self, physical: BeamPhysical, material):
        """The calibrated ``ModalSystem`` of a physical design (the contact closure of
        ``calibration.load()``, or the space's granular closure)."""
        beam, beds = self.build(physical, material)
        return modal_system(beam, beds, num_modes=self.num_modes, setup=self._host()[2],
                            spheres_per_hole=self.spheres_per_hole, shear_nodes=self.shear_nodes,
                            **self.closure_kwargs())

    def constraints(self, physical: BeamPhysical, material):
        """Every constraint with its margin: ``shared_constraints`` and the holes' walls (to
        the faces and to each other)."""
        p = jax.tree.map(np.asarray, physical)
        rows = self.shared_constraints(physical, self.particle_mass(physical, material))
        h, w = 0.5 * self.height, 0.5 * self.width
        for i in range(self.holes):
            rows += [constraint_row(f"hole {i} wall (top/bottom)", h - abs(p.offset[i]) - self.radius,
                                    self.min_wall, ">=", "m"),
                     constraint_row(f"hole {i} wall (side)", w - abs(p.lateral[i]) - self.radius, self.min_wall,
                                    ">=", "m")]
            for j in range(i):
                gap = math.hypot(p.offset[i] - p.offset[j], p.lateral[i] - p.lateral[j]) - 2 * self.radius
                rows.append(constraint_row(f"wall between holes {j} and {i}", gap, self.min_wall, ">=", "m"))
        return rows

    def paper_physical(self, diameter_mm, packing):
        """One of the paper's tested configurations (Table 4): every hole filled over its
        full length with ``diameter_mm`` particles at ``packing``, the holes at lateral
        −12.5, 0, 12.5 mm on the mid-plane (a beam of your own: where its holes are)."""
        n = self.holes
        lateral = (jnp.arange(n) - 0.5 * (n - 1)) * 12.5e-3
        offset = jnp.zeros(n)
        if self.host_holes:
            offset, lateral = (jnp.asarray(v) for v in zip(*self.host_holes))
        return BeamPhysical(jnp.asarray(diameter_mm * 1e-3), jnp.full(n, packing), jnp.zeros(n),
                            jnp.full(n, self.length), offset, lateral, jnp.asarray(1.0))


def beam_space(holes=3, hole_diameter=6e-3, mass_budget_fraction=0.15, diameter_range=(0.1e-3, 0.5e-3),
               packing_min=0.5, min_fill_length=0.05, max_offset=None, num_modes=None, spheres_per_hole=None,
               shear_nodes=24, resolution_hz=None, measurement=0, closure="contact", force_rms=None, host=None,
               setup=None):
    """The paper's steel beam (500 × 50 × 15 mm, calibrated modulus) with ``holes`` holes of
    ``hole_diameter`` to be designed; model settings default to ``calibration.SETTINGS``;
    ``closure`` and ``force_rms`` (N RMS) as ``space.closure_settings``. With ``host`` (a
    ``Beam`` of your own, e.g. a structure file's, and its test points ``setup``), that beam's
    length, section, material, modulus, boundary, theory and damping instead, its holes (one
    diameter) to be designed.

    Raises ``PdjaxInputError`` naming the parameter when the design box is empty.
    """
    ref = paper_beam() if host is None else host
    if host is not None:
        diameters = {float(h.diameter) for h in host.holes()}
        if len(diameters) != 1:
            raise PdjaxInputError(f"the beam's holes have diameters {sorted(diameters)} m: a design study needs "
                                  "one diameter for every hole")
        holes, hole_diameter = len(host.holes()), diameters.pop()
    length, width, height = float(ref.length), float(ref.section.width), float(ref.section.height)
    min_wall = 0.5e-3
    s = dict(SETTINGS)
    granular, level, iterations = closure_settings(closure, force_rms)
    num_modes = s["num_modes"] if num_modes is None else int(num_modes)
    spheres = s["spheres_per_hole"] if spheres_per_hole is None else int(spheres_per_hole)
    resolution = s["resolution_hz"] if resolution_hz is None else float(resolution_hz)
    radius = 0.5 * hole_diameter
    if not 0 < hole_diameter < height - 2 * min_wall:
        raise PdjaxInputError(f"hole_diameter = {hole_diameter:g} m is outside the allowed range "
                              f"(0, {height - 2 * min_wall:.4g}) m (section height less two walls)")
    lo, hi = (float(v) for v in diameter_range)
    d_hi = min(DIAMETER_RANGE[1], hole_diameter / 5.0)
    if not (DIAMETER_RANGE[0] <= lo < hi <= d_hi):
        raise PdjaxInputError(f"diameter_range = [{lo:g}, {hi:g}] m must satisfy {DIAMETER_RANGE[0]:g} <= lo < hi "
                              f"<= {d_hi:g} m (material validity, a fifth of the hole diameter)")
    if not 0.0 < packing_min < 1.0:
        raise PdjaxInputError(f"packing_min = {packing_min:g} is outside the allowed range (0, 1)")
    if not 0.0 < min_fill_length < length:
        raise PdjaxInputError(f"min_fill_length = {min_fill_length:g} m is outside the allowed range (0, {length:g}) m")
    offset_limit = 0.5 * height - radius - min_wall - EPS
    max_offset = offset_limit if max_offset is None else float(max_offset)
    if not 0.0 <= max_offset <= offset_limit:
        raise PdjaxInputError(f"max_offset = {max_offset:g} m is outside the allowed range [0, {offset_limit:.4g}] m")
    solid = Section(width, height, ())
    holes_area = holes * math.pi * radius**2
    material = STEEL if host is None else host.material
    structure_mass = float(material.density) * (float(solid.area) - holes_area) * length
    kind = {} if host is None else {"boundary": host.boundary, "theory": host.theory}
    empty = Beam(length, Section(width, height, tuple(
        Hole(hole_diameter, length, lateral=(k - 0.5 * (holes - 1)) * (hole_diameter + min_wall + 1e-6))
        for k in range(holes)), min_wall), material, ref.modulus_scale, **kind)
    setup = BEAM_SETUP if setup is None else setup
    bands = mode_bands(modal_system(empty, None, num_modes=num_modes, setup=setup).elastic_frequencies_hz(5))
    own = {} if host is None else {
        "host_material": tuple(float(v) for v in (material.density, material.youngs_modulus, material.poisson_ratio)),
        "host_damping": tuple(float(v) for v in np.asarray(host.damping)), "boundary": host.boundary,
        "theory": host.theory, "host_holes": tuple((float(h.offset), float(h.lateral)) for h in host.holes()),
        "setup_points": (float(setup.excitation), tuple(float(v) for v in np.asarray(setup.measurement)))}
    space = BeamSpace(length, width, height, min_wall, float(ref.modulus_scale), int(holes), float(hole_diameter),
                      (lo, hi), float(packing_min), float(min_fill_length), max_offset,
                      float(mass_budget_fraction) * structure_mass, structure_mass, num_modes, spheres,
                      int(shear_nodes), level, float(s["band_hz"]), resolution, iterations, int(measurement),
                      (tuple(map(float, bands[0])), tuple(map(float, bands[1]))), granular, **own)
    if space.free_width < 0:
        raise PdjaxInputError(f"holes = {holes} of {hole_diameter:g} m do not fit side by side in the "
                              f"{width:g} m section with {min_wall:g} m walls")
    return space


__all__ = ["BeamDesign", "BeamPhysical", "BeamSpace", "beam_space"]
