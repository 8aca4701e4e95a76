"""Gradient-based design of particle dampers in a drilled beam (docs/MODEL.md, "Design optimisation").

A **design** is an ``eqx.Module`` of unconstrained array leaves (``Design``). ``to_physical``
maps it onto the feasible set by construction, so every point an optimiser visits satisfies
every constraint:

* particle diameter: ``lo + (hi − lo)·sigmoid(u)`` on the problem's diameter box (inside the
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

Model outputs (``Outputs``) come from the calibrated linearised route (``pdjax.model.linear``,
``calibration.SETTINGS``): per-mode damping and frequency from ``half_power_fit`` of the
accelerance, the accelerance itself, the particle mass. **Objectives** are functions
``loss(outputs) -> scalar`` to *minimise* (``OBJECTIVES``; any JAX function of ``Outputs`` can
be passed); ``run`` drives optax Adam or L-BFGS from several seeded starts per material, with
atomic checkpoints and exact resume.
"""

import dataclasses
import json
import math
import os
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from pdjax import io
from pdjax._validate import PdjaxInputError
from pdjax.structures.beam import Beam, Section, paper_beam
from pdjax.tasks.calibration import SETTINGS
from pdjax.model.response import mode_bands
from pdjax.model.frf import half_power_fit
from pdjax.model.linear import linear_frf
from pdjax.bed.material import DIAMETER_RANGE, PARTICLE_MATERIALS, STEEL, Material
from pdjax.bed.packing import PSI_SETTLED, Hole, ParticleBed
from pdjax.model.simulate import modal_system

#: Every reparameterised bound is shrunk by this much (m) so rounding never crosses it.
EPS = 1e-9


@dataclasses.dataclass(frozen=True)
class Problem:
    """The fixed part of a design study (SI units). Build with ``beam_problem``.

    Geometry of the free–free beam (``length``, ``width``, ``height``, ``min_wall``,
    ``modulus_scale``), ``holes`` count and ``hole_diameter``; the design box
    (``diameter_range`` m, ``packing_min``, ``min_fill_length`` m, ``max_offset`` m);
    ``mass_budget`` kg; the linearised model's settings (``num_modes``,
    ``spheres_per_hole``, ``shear_nodes``, ``force_rms``, ``band_hz``, ``resolution_hz``,
    ``iterations``, ``measurement``) and the static FRF search ``bands`` (Hz).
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
    mass_smoothing: float = 0.01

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

    # the interface ``run`` drives (``plate_design.PlateProblem`` has the same)
    def evaluate(self, design, material):
        return evaluate(design, self, material)

    def starts(self, count, seed, scale=1.0):
        return starts(self.holes, count, seed, scale)

    def check_budget(self, material_name):
        check_budget(self, material_name)


def beam_problem(holes=3, hole_diameter=6e-3, mass_budget_fraction=0.15, diameter_range=(0.1e-3, 0.5e-3),
                 packing_min=0.5, min_fill_length=0.05, max_offset=None, num_modes=None, spheres_per_hole=None,
                 shear_nodes=24, resolution_hz=None, measurement=0):
    """The paper's steel beam (500 × 50 × 15 mm, calibrated modulus) with ``holes`` holes of
    ``hole_diameter`` to be designed; model settings default to ``calibration.SETTINGS``.

    Raises ``PdjaxInputError`` naming the parameter when the design box is empty.
    """
    ref = paper_beam()
    length, width, height = float(ref.length), float(ref.section.width), float(ref.section.height)
    min_wall = 0.5e-3
    s = dict(SETTINGS)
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
    structure_mass = float(STEEL.density) * (float(solid.area) - holes_area) * length
    empty = Beam(length, Section(width, height, tuple(
        Hole(hole_diameter, length, lateral=(k - 0.5 * (holes - 1)) * (hole_diameter + min_wall + 1e-6))
        for k in range(holes)), min_wall), STEEL, ref.modulus_scale)
    bands = mode_bands(modal_system(empty, None, num_modes=num_modes).elastic_frequencies_hz(5))
    problem = Problem(length, width, height, min_wall, float(ref.modulus_scale), int(holes), float(hole_diameter),
                      (lo, hi), float(packing_min), float(min_fill_length), max_offset,
                      float(mass_budget_fraction) * structure_mass, structure_mass, num_modes, spheres,
                      int(shear_nodes), float(s["force_rms_n"]), float(s["band_hz"]), resolution,
                      int(s["iterations"]), int(measurement), (tuple(bands[0]), tuple(bands[1])))
    if problem.free_width < 0:
        raise PdjaxInputError(f"holes = {holes} of {hole_diameter:g} m do not fit side by side in the "
                              f"{width:g} m section with {min_wall:g} m walls")
    return problem


class Design(eqx.Module):
    """Unconstrained design variables (every leaf an array; ``to_physical`` maps them).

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
        return Design(jnp.zeros(()), z, z, z, z, jnp.zeros(holes + 1))

    @staticmethod
    def random(holes, seed, scale=1.0):
        """A seeded random start: standard normal leaves times ``scale`` (NumPy generator)."""
        rng = np.random.default_rng(seed)

        def g(*shape):
            return jnp.asarray(scale * rng.standard_normal(shape))

        return Design(g(), g(holes), g(holes), g(holes), g(holes), g(holes + 1))


class Physical(eqx.Module):
    """A feasible design in SI units: ``diameter`` (m), per hole ``packing``, ``fill_start``,
    ``fill_end``, ``offset``, ``lateral`` (m), and the ``mass_scale`` s applied to meet the
    budget (1: budget not binding)."""

    diameter: jax.Array
    packing: jax.Array
    fill_start: jax.Array
    fill_end: jax.Array
    offset: jax.Array
    lateral: jax.Array
    mass_scale: jax.Array

    def as_dict(self):
        return {k: np.asarray(getattr(self, k)).tolist() for k in
                ("diameter", "packing", "fill_start", "fill_end", "offset", "lateral", "mass_scale")}


def _unit_mass(problem: Problem, material: Material):
    """Particle mass per (Θ · m of fill), kg/m: ψρπR²."""
    return PSI_SETTLED * material.density * math.pi * problem.radius**2


def to_physical(design: Design, problem: Problem, material: Material) -> Physical:
    """Map unconstrained ``design`` onto the feasible set of ``problem`` (see module docs)."""
    lo, hi = problem.diameter_range
    diameter = lo + (hi - lo) * jax.nn.sigmoid(design.diameter)
    L, lmin, tmin = problem.length, problem.min_fill_length + EPS, problem.packing_min
    theta = tmin + (1.0 - tmin) * jax.nn.sigmoid(design.packing)
    ell = lmin + (L - lmin) * jax.nn.sigmoid(design.fill_length)
    # mass budget: scale the excesses over the minima by s so that mass(s) <= budget
    c = _unit_mass(problem, material)
    p, q = theta - tmin, ell - lmin
    a2 = c * jnp.sum(p * q)
    a1 = c * jnp.sum(tmin * q + p * lmin)
    a0 = c * problem.holes * tmin * lmin - problem.mass_budget  # <= 0 (check_budget)
    root = 2.0 * (-a0) / (a1 + jnp.sqrt(a1**2 - 4.0 * a2 * a0) + 1e-300)
    tau = problem.mass_smoothing
    s = -tau * jnp.logaddexp(-1.0 / tau, -root / tau) * (1.0 - 1e-9)
    s = jnp.clip(s, 0.0, 1.0)
    theta = tmin + s * p
    ell = lmin + s * q
    slack = L - ell
    start = slack * jax.nn.sigmoid(design.fill_position)
    end = L - slack * jax.nn.sigmoid(-design.fill_position)
    offset = problem.max_offset * jnp.tanh(design.offset)
    share = jax.nn.softmax(design.lateral) * problem.free_width
    lateral = -problem.lateral_limit + jnp.cumsum(share[:-1]) + problem.pitch * jnp.arange(problem.holes)
    return Physical(diameter, theta, start, end, offset, lateral, s)


def particle_mass(physical: Physical, problem: Problem, material: Material):
    """Total particle mass of a physical design, kg (ψρΘπR²ℓ summed over holes)."""
    return _unit_mass(problem, material) * jnp.sum(physical.packing * (physical.fill_end - physical.fill_start))


def build(physical: Physical, problem: Problem, material: Material):
    """The ``Beam`` and one ``ParticleBed`` per hole of a physical design."""
    holes = tuple(Hole(problem.hole_diameter, problem.length, physical.fill_start[i], physical.fill_end[i],
                       physical.offset[i], physical.lateral[i]) for i in range(problem.holes))
    section = Section(problem.width, problem.height, holes, min_wall=problem.min_wall)
    beam = Beam(problem.length, section, STEEL, problem.modulus_scale)
    beds = tuple(ParticleBed(material, physical.diameter, physical.packing[i]) for i in range(problem.holes))
    return beam, beds


def system(physical: Physical, problem: Problem, material: Material):
    """The calibrated ``ModalSystem`` of a physical design (closure: ``calibration.load()``)."""
    beam, beds = build(physical, problem, material)
    return modal_system(beam, beds, num_modes=problem.num_modes, spheres_per_hole=problem.spheres_per_hole,
                        shear_nodes=problem.shear_nodes)


class Outputs(eqx.Module):
    """What an objective sees (all arrays; the signature of a user objective is
    ``loss(outputs: Outputs) -> scalar``, to be minimised, differentiable in JAX):

    ``zeta`` (5,) damping ratios of elastic modes 1–5 and ``frequency_hz`` (5,) from the
    calibrated linearised FRF; ``freqs`` (lines,) Hz and ``accelerance`` (points, lines)
    complex (m/s²)/N at the three measurement points; ``particle_mass`` kg,
    ``structure_mass`` kg (the empty drilled beam); ``physical`` the design in SI units.
    The plate (``plate_design``) fills the same fields: ζ and f of elastic modes 1–8 at its
    measurement point (NaN where unresolved; modes 6–8 without gradient), the accelerance
    at its four points, the empty drilled plate's mass.
    """

    zeta: jax.Array
    frequency_hz: jax.Array
    freqs: jax.Array
    accelerance: jax.Array
    particle_mass: jax.Array
    structure_mass: jax.Array
    physical: Physical


def evaluate_physical(physical: Physical, problem: Problem, material: Material) -> Outputs:
    """Model outputs of a physical design on the calibrated linearised route, its lines solved by
    eigen-expansion (``linear_frf(..., spectral=True)``: forward ~3× and gradient ~1.7× faster
    than the LU per line, docs/MODEL.md §16)."""
    sys = system(physical, problem, material)
    freqs = jnp.asarray(problem.freqs)
    frf = linear_frf(sys, freqs, force_rms=problem.force_rms, band_hz=problem.band_hz,
                     iterations=problem.iterations, spectral=True)
    lo, hi = problem.bands
    fits = [half_power_fit(freqs, frf[problem.measurement], a, b) for a, b in zip(lo, hi)]
    return Outputs(jnp.stack([f[1] for f in fits]), jnp.stack([f[0] for f in fits]), freqs, frf,
                   particle_mass(physical, problem, material), jnp.asarray(problem.structure_mass), physical)


def evaluate(design: Design, problem: Problem, material: Material) -> Outputs:
    return evaluate_physical(to_physical(design, problem, material), problem, material)


# ----------------------------------------------------------------------------- objectives


def smooth_min(x, tau):
    """Smooth minimum of positive ``x`` in log space: exp(−τ·logsumexp(−ln x/τ)) ≤ min x."""
    return jnp.exp(-tau * jax.scipy.special.logsumexp(-jnp.log(x) / tau))


def _mode_index(modes):
    return jnp.asarray([m - 1 for m in modes])


def min_damping(modes=(1, 2, 3, 4, 5), tau=0.05):
    """Maximise the smooth minimum of ζ over ``modes`` (1-based). Value: that smooth min."""
    idx = _mode_index(modes)

    def value(out: Outputs):
        return smooth_min(out.zeta[idx], tau)

    return value, "max"


def damping_per_mass(modes=(1, 2, 3, 4, 5), tau=0.05):
    """Maximise the smooth minimum of ζ over ``modes`` per kg of particles (1/kg)."""
    base, _ = min_damping(modes, tau)
    return (lambda out: base(out) / out.particle_mass), "max"


def _band(out, band):
    lo, hi = band
    return (out.freqs >= lo) & (out.freqs <= hi)


def peak_accelerance(band=(250.0, 5000.0), tau=0.02, point=0):
    """Minimise the smooth peak (log-sum-exp of ln|H| with temperature ``tau``, an upper
    bound of the peak) of the accelerance at ``point`` over ``band`` Hz, (m/s²)/N."""

    def value(out: Outputs):
        mask = _band(out, band)
        lnh = jnp.log(jnp.abs(out.accelerance[point]))
        return jnp.exp(tau * jax.scipy.special.logsumexp(jnp.where(mask, lnh / tau, -jnp.inf)))

    return value, "min"


def rms_accelerance(band=(250.0, 5000.0), point=0):
    """Minimise the RMS over ``band`` Hz of |accelerance| at ``point``, (m/s²)/N."""

    def value(out: Outputs):
        mask = _band(out, band)
        return jnp.sqrt(jnp.sum(jnp.where(mask, jnp.abs(out.accelerance[point]) ** 2, 0.0)) / jnp.sum(mask))

    return value, "min"


#: Selectable objectives: name -> factory(**params) returning ``(value_fn, sense)``.
OBJECTIVES = {"min_damping": min_damping, "damping_per_mass": damping_per_mass,
              "peak_accelerance": peak_accelerance, "rms_accelerance": rms_accelerance}


def loss_from(value_fn, sense):
    """The loss an optimiser minimises: −ln(value) to maximise, ln(value) to minimise
    (positive values; scale-free, so one learning rate serves every objective)."""
    sign = -1.0 if sense == "max" else 1.0
    return lambda out: sign * jnp.log(value_fn(out))


# ----------------------------------------------------------------------------- constraints


def constraint_row(name, value, bound, kind, unit):
    """One row of a constraint report: ``value`` against ``bound`` (``kind`` ">=" or "<="),
    its ``margin`` (≥ 0 when satisfied) and ``unit``."""
    value, bound = float(value), float(bound)
    margin = value - bound if kind == ">=" else bound - value
    return {"name": name, "value": value, "bound": bound, "kind": kind, "margin": margin, "unit": unit,
            "satisfied": bool(margin >= 0.0)}


def shared_constraints(physical, problem, mass, hole_names):
    """The constraint rows of every design, beam or plate: the particle diameter (the
    problem's box, the material's validity, a fifth of the hole diameter), the particle
    ``mass`` (kg) against the budget, and per hole (named by ``hole_names``) Θ and the fill
    extent inside the hole."""
    p = jax.tree.map(np.asarray, physical)
    lo, hi = problem.diameter_range
    rows = [constraint_row("particle diameter", p.diameter, lo, ">=", "m"),
            constraint_row("particle diameter", p.diameter, hi, "<=", "m"),
            constraint_row("particle diameter (material validity)", p.diameter, DIAMETER_RANGE[1], "<=", "m"),
            constraint_row("particle diameter (fifth of hole diameter)", p.diameter, problem.hole_diameter / 5.0,
                           "<=", "m"),
            constraint_row("particle mass budget", mass, problem.mass_budget, "<=", "kg")]
    for i, name in enumerate(hole_names):
        rows += [constraint_row(f"hole {name} packing Theta", p.packing[i], 0.0, ">=", ""),
                 constraint_row(f"hole {name} packing Theta", p.packing[i], 1.0, "<=", ""),
                 constraint_row(f"hole {name} packing Theta (problem minimum)", p.packing[i], problem.packing_min,
                                ">=", ""),
                 constraint_row(f"hole {name} fill_start", p.fill_start[i], 0.0, ">=", "m"),
                 constraint_row(f"hole {name} fill_end", p.fill_end[i], problem.length, "<=", "m"),
                 constraint_row(f"hole {name} fill length", p.fill_end[i] - p.fill_start[i], problem.min_fill_length,
                                ">=", "m")]
    return rows


def constraints(physical: Physical, problem: Problem, material: Material):
    """Every constraint of the design with its margin (≥ 0 when satisfied), as a list of
    ``{"name", "value", "bound", "kind", "margin", "unit", "satisfied"}``: ``shared_constraints``
    and the holes' walls (to the faces and to each other)."""
    p = jax.tree.map(np.asarray, physical)
    rows = shared_constraints(physical, problem, particle_mass(physical, problem, material), range(problem.holes))
    h, w = 0.5 * problem.height, 0.5 * problem.width
    for i in range(problem.holes):
        rows += [constraint_row(f"hole {i} wall (top/bottom)", h - abs(p.offset[i]) - problem.radius,
                                problem.min_wall, ">=", "m"),
                 constraint_row(f"hole {i} wall (side)", w - abs(p.lateral[i]) - problem.radius, problem.min_wall,
                                ">=", "m")]
        for j in range(i):
            gap = math.hypot(p.offset[i] - p.offset[j], p.lateral[i] - p.lateral[j]) - 2 * problem.radius
            rows.append(constraint_row(f"wall between holes {j} and {i}", gap, problem.min_wall, ">=", "m"))
    return rows


# ----------------------------------------------------------------------------- driver


def as_material(name):
    """``PARTICLE_MATERIALS[name]`` relabelled (its static name dropped), so one compiled
    step serves every material."""
    if name not in PARTICLE_MATERIALS:
        raise PdjaxInputError(f"material = {name!r} is not one of {sorted(PARTICLE_MATERIALS)}")
    m = PARTICLE_MATERIALS[name]
    return Material(m.density, m.youngs_modulus, m.poisson_ratio, m.friction_diameters, m.friction_coefficients,
                    name="particles")


def check_budget(problem: Problem, material_name):
    """Raise if the smallest design (Θ_min, ℓ_min in every hole) already exceeds the budget."""
    least = float(_unit_mass(problem, as_material(material_name))) * problem.holes * problem.packing_min * \
        problem.min_fill_length
    if least > problem.mass_budget:
        raise PdjaxInputError(f"mass budget {problem.mass_budget:g} kg is below the lightest {material_name} design "
                              f"({least:g} kg at packing_min and min_fill_length in every hole): raise "
                              "mass_budget_fraction or lower packing_min / min_fill_length_mm")


def make_optimiser(method, learning_rate):
    if method == "adam":
        return optax.adam(learning_rate)
    if method == "lbfgs":
        return optax.lbfgs()
    raise PdjaxInputError(f"method = {method!r} is not one of 'adam', 'lbfgs'")


_STEPS = {}


def make_step(problem, loss_fn, method, learning_rate, key=None):
    """A jitted ``step(design, state, material) -> (design, state, loss)``; a step whose loss
    or gradient is not finite leaves the design unchanged (its loss is reported as NaN).
    With a hashable ``key`` the compiled step is reused by later calls with the same key."""
    if key is not None and (key, problem, method, learning_rate) in _STEPS:
        return _STEPS[key, problem, method, learning_rate]
    optimiser = make_optimiser(method, learning_rate)

    def loss(design, material):
        return loss_fn(problem.evaluate(design, material))

    @eqx.filter_jit
    def step(design, state, material):
        def f(d):
            return loss(d, material)

        if method == "lbfgs":
            value, grad = optax.value_and_grad_from_state(f)(design, state=state)
            updates, new_state = optimiser.update(grad, state, design, value=value, grad=grad, value_fn=f)
        else:
            value, grad = jax.value_and_grad(f)(design)
            updates, new_state = optimiser.update(grad, state, design)
        ok = jnp.isfinite(value) & jnp.all(jnp.stack([jnp.all(jnp.isfinite(g)) for g in jax.tree.leaves(grad)]))
        new_design = jax.tree.map(lambda a, b: jnp.where(ok, a, b), optax.apply_updates(design, updates), design)
        new_state = jax.tree.map(lambda a, b: jnp.where(ok, a, b), new_state, state)
        return new_design, new_state, jnp.where(ok, value, jnp.nan)

    final_loss = eqx.filter_jit(loss)
    if key is not None:
        _STEPS[key, problem, method, learning_rate] = optimiser, step, final_loss
    return optimiser, step, final_loss


def _leaves(tree):
    return [np.asarray(x) for x in jax.tree.leaves(tree)]


def _restore(template, leaves):
    treedef = jax.tree.structure(template)
    return jax.tree.unflatten(treedef, [jnp.asarray(x) for x in leaves])


def save_checkpoint(path, meta, trees):
    """Atomically write ``meta`` (JSON-able) and the leaves of ``trees`` {name: pytree} to an npz."""
    arrays = {"meta": np.asarray(json.dumps(meta))}
    for name, tree in trees.items():
        for k, leaf in enumerate(_leaves(tree)):
            arrays[f"{name}/{k}"] = leaf
    with io.atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)


def load_checkpoint(path, templates):
    """Inverse of ``save_checkpoint``: ``(meta, {name: pytree})`` rebuilt on ``templates``."""
    with np.load(path, allow_pickle=False) as data:
        meta = json.loads(str(data["meta"]))
        trees = {}
        for name, template in templates.items():
            count = len(jax.tree.leaves(template))
            if f"{name}/0" in data or count == 0:
                trees[name] = _restore(template, [data[f"{name}/{k}"] for k in range(count)])
    return meta, trees


def starts(holes, count, seed, scale=1.0):
    """``count`` starting designs: the centre of the box, then seeded random ones."""
    return [Design.zeros(holes)] + [Design.random(holes, [seed, k], scale) for k in range(1, count)]


def run(problem, objective, materials=("tungsten_carbide",), method="adam", steps=30, num_starts=2,
        seed=0, learning_rate=0.1, start_scale=1.0, checkpoint=None, checkpoint_every=5, resume=False,
        config=None, progress=print, stop_after=None):
    """Optimise ``objective`` = ``(value_fn, sense)`` over every material in ``materials``, from
    ``num_starts`` starts each, ``steps`` iterations of ``method`` ("adam" or "lbfgs").
    ``problem`` is a beam ``Problem`` or a ``plate_design.PlateProblem`` (anything with
    ``evaluate(design, material)``, ``starts(count, seed, scale)``, ``check_budget(name)``).

    With ``checkpoint`` (a ``.npz`` path) the whole study state is written atomically every
    ``checkpoint_every`` steps and at the end of each run; ``resume=True`` continues from it
    (its ``config`` hash must match) and reaches the same result as an uninterrupted run.
    ``stop_after`` (total steps, for tests) stops early as an interruption would.
    **Returns** ``{"runs": [...], "best": {...}}`` where each run has ``material``, ``start``,
    ``history`` (loss per step), ``design`` (unconstrained ``Design``), ``loss``.
    """
    value_fn, sense = objective
    loss_fn = loss_from(value_fn, sense)
    optimiser, step, final_loss = make_step(problem, loss_fn, method, learning_rate, key=objective)
    for name in materials:
        problem.check_budget(name)
    plan = [(name, k) for name in materials for k in range(num_starts)]
    inits = problem.starts(num_starts, seed, start_scale)
    chash = io.config_hash(config or {})
    done, current = [], None  # finished runs; (index, design, state, history) of the one in progress
    if resume and checkpoint and os.path.exists(checkpoint):
        template = inits[0]
        state_t = optimiser.init(template)
        templates = {"design": template, "state": state_t}
        templates.update({f"done{i}": template for i in range(len(plan))})
        meta, trees = load_checkpoint(checkpoint, templates)
        if meta["config_hash"] != chash:
            raise PdjaxInputError(f"checkpoint {checkpoint} was written by another configuration "
                                  f"(hash {meta['config_hash']} != {chash}): remove it or drop --resume")
        done = [dict(r, design=trees[f"done{i}"]) for i, r in enumerate(meta["done"])]
        if meta["current"] is not None:
            current = (meta["current"]["index"], trees["design"], trees["state"], meta["current"]["history"])
        progress(f"resumed from {checkpoint}: {len(done)} run(s) done"
                 + (f", run {current[0] + 1} at step {len(current[3])}" if current else ""))
    elif resume:
        progress(f"no checkpoint at {checkpoint}: starting from the beginning")
    total = 0
    clock = time.time()

    def write(cur):
        if not checkpoint:
            return
        meta = {"config_hash": chash, "done": [{k: v for k, v in r.items() if k != "design"} for r in done],
                "current": None if cur is None else {"index": cur[0], "history": cur[3]}}
        trees = {f"done{i}": r["design"] for i, r in enumerate(done)}
        if cur is not None:
            trees.update(design=cur[1], state=cur[2])
        save_checkpoint(checkpoint, meta, trees)

    for index in range(len(done), len(plan)):
        name, k = plan[index]
        material = as_material(name)
        if current is not None and current[0] == index:
            _, design, state, history = current
        else:
            design, history = inits[k], []
            state = optimiser.init(design)
        while len(history) < steps:
            if stop_after is not None and total >= stop_after:
                write((index, design, state, history))
                return None
            design, state, value = step(design, state, material)
            history.append(float(value))
            total += 1
            progress(f"[{name} start {k + 1}/{num_starts}] step {len(history):3d}/{steps}  loss {history[-1]:+.6f}  "
                     f"{time.time() - clock:6.1f} s")
            if len(history) % checkpoint_every == 0 and len(history) < steps:
                write((index, design, state, history))
        final = float(final_loss(design, material))
        done.append({"material": name, "start": k, "history": history, "loss": final, "design": design})
        current = None
        write(None)
    best = min(done, key=lambda r: r["loss"] if math.isfinite(r["loss"]) else math.inf)
    return {"runs": done, "best": best}
