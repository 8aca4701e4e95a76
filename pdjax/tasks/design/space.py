"""The design-space interface: what an optimiser needs to know about a structure to design its dampers.

``AbstractDesignSpace`` is an ``eqx.Module`` holding the fixed part of a study (geometry, the
design box, the mass budget, the model's settings; all static Python values). Its two final
implementations are ``BeamSpace`` (``pdjax.tasks.design.beam``) and ``PlateSpace``
(``pdjax.tasks.design.plate``). A space maps an unconstrained **design** (an ``eqx.Module``
of array leaves, any real values) onto a feasible **physical** design (SI units, every
constraint satisfied by construction), builds the model of a physical design and evaluates
it into ``Outputs``. The optimiser driver (``pdjax.tasks.design.driver``) uses only this
interface, so every objective and every driver option serves both structures.

Shared here: the constraint rows of every design (``constraint_row``,
``AbstractDesignSpace.shared_constraints``), the relabelled particle materials
(``as_material``), and the mass-budget scaling for any monotone mass (``budget_scale``).
"""

import abc

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from pdjax._validate import PdjaxInputError, check_range
from pdjax.bed.closure import GRANULAR_NAMES, GranularClosure, load_granular
from pdjax.bed.material import DIAMETER_RANGE, PARTICLE_MATERIALS, Material
from pdjax.model.frf import half_power_fit
from pdjax.model.response import linear_fits
from pdjax.tasks.design.objectives import Outputs

#: Every reparameterised bound is shrunk by this much (m) so rounding never crosses it.
EPS = 1e-9
#: Modes whose ζ and f are in ``Outputs`` (traced, in fixed bands).
TRACED_MODES = 5


def as_material(name):
    """``PARTICLE_MATERIALS[name]`` relabelled (its static name dropped), so one compiled
    step serves every material."""
    if name not in PARTICLE_MATERIALS:
        raise PdjaxInputError(f"material = {name!r} is not one of {sorted(PARTICLE_MATERIALS)}")
    m = PARTICLE_MATERIALS[name]
    return Material(m.density, m.youngs_modulus, m.poisson_ratio, m.friction_diameters, m.friction_coefficients,
                    name="particles")


def constraint_row(name, value, bound, kind, unit):
    """One row of a constraint report: ``value`` against ``bound`` (``kind`` ">=" or "<="),
    its ``margin`` (≥ 0 when satisfied) and ``unit``."""
    value, bound = float(value), float(bound)
    margin = value - bound if kind == ">=" else bound - value
    return {"name": name, "value": value, "bound": bound, "kind": kind, "margin": margin, "unit": unit,
            "satisfied": bool(margin >= 0.0)}


def budget_scale(mass, p, q, target, iterations):
    """The factor s ∈ [0, 1] on the excesses ``p`` (of Θ over Θ_min) and ``q`` (of the fill
    length over ℓ_min) that keeps the particle mass within ``target``: 1 when
    ``mass(1, p, q) <= target``, else the root of ``mass(s, p, q) = target``.

    ``mass(s, p, q)`` must be monotone in s (the beds grow nested as s grows). The root is
    found by ``iterations`` bisection steps on [0, 1] (from below: the mass never exceeds the
    target) and differentiated implicitly, by one Newton step from the stopped root
    (ds/dθ = −∂m/∂θ / ∂m/∂s)."""
    ps, qs = jax.lax.stop_gradient(p), jax.lax.stop_gradient(q)
    binding = jax.lax.stop_gradient(mass(1.0, ps, qs)) > target

    def bisect(_, bounds):
        a, b = bounds
        mid = 0.5 * (a + b)
        below = mass(mid, ps, qs) <= target
        return jnp.where(below, mid, a), jnp.where(below, b, mid)

    root = jax.lax.fori_loop(0, iterations, bisect, (jnp.zeros(()), jnp.ones(())))[0]
    slope = jax.jvp(lambda s: mass(s, ps, qs), (root,), (jnp.ones(()),))[1]
    ok = binding & (slope > 0)
    newton = root - (mass(root, p, q) - target) / jnp.where(ok, slope, 1.0)
    return jnp.where(ok, jnp.clip(newton, 0.0, 1.0), jnp.where(binding, root, 1.0))


def fits(freqs, frf, bands, modes=TRACED_MODES):
    """f and ζ of the first ``modes`` modes by ``half_power_fit`` of ``frf`` in ``bands``
    ((lo, hi), traced or concrete): NaN where unresolved (no resonance of the fit in its band)."""
    lo, hi = (jnp.asarray(b)[:modes] for b in bands)
    out = [half_power_fit(freqs, frf, lo[k], hi[k]) for k in range(modes)]
    return jnp.stack([r[0] for r in out]), jnp.stack([r[1] for r in out])


class AbstractPhysical(eqx.Module):
    """A feasible design in SI units (array leaves named by ``FIELDS``, the last one the
    ``mass_scale`` s applied to meet the budget, 1 where it does not bind)."""

    FIELDS: eqx.AbstractClassVar[tuple]

    def as_dict(self):
        """``{field: value}`` with plain Python numbers and lists (JSON-able)."""
        return {k: np.asarray(getattr(self, k)).tolist() for k in self.FIELDS}

    @classmethod
    def from_dict(cls, values):
        """The inverse of ``as_dict``."""
        return cls(*(jnp.asarray(values[k], jnp.float64) for k in cls.FIELDS))


def closure_settings(closure="contact", force_rms=None, iterations=None):
    """``(granular, force_rms, iterations)`` of a design space on ``closure``: "contact" (the
    calibrated closure of docs/MODEL.md §13, at its 0.5 N by default, ``calibration.SETTINGS``)
    or "granular" (§18: the shipped fit, at the paper's 10 N by default, ``closure_fit.SETTINGS``'s
    fixed-point passes); ``force_rms`` N RMS overrides the level. ``granular`` is () or the
    closure's parameters."""
    from pdjax.tasks import calibration, closure_fit

    if closure == "contact":
        granular, level, passes = (), calibration.SETTINGS["force_rms_n"], calibration.SETTINGS["iterations"]
    elif closure == "granular":
        fit = load_granular()
        granular = tuple(float(getattr(fit, n)) for n in GRANULAR_NAMES)
        level, passes = closure_fit.TEST_LEVEL_N, closure_fit.SETTINGS["iterations"]
    else:
        raise PdjaxInputError(f"closure = {closure!r} is not one of 'contact', 'granular'")
    level = float(check_range(level if force_rms is None else force_rms, "force_rms", 0.0, lo_open=True, unit="N"))
    return granular, level, passes if iterations is None else int(iterations)


class AbstractDesignSpace(eqx.Module):
    """The fixed part of a design study (static SI values) and the maps an optimiser uses.

    Common attributes: ``holes`` (count), ``hole_diameter`` m, ``length`` m of every hole,
    the design box (``diameter_range`` m, ``packing_min``, ``min_fill_length`` m),
    ``mass_budget`` kg, ``structure_mass`` kg (the empty drilled structure), the linearised
    model's settings (``force_rms`` N, ``band_hz`` Hz, ``resolution_hz`` Hz, ``iterations``,
    ``measurement`` point index), the fixed FRF search ``bands`` ((lo, hi) Hz) and the FRF
    lines ``freqs`` Hz. ``design_class`` is the space's unconstrained design (with
    ``zeros(holes)`` and ``random(holes, seed, scale)``), ``physical_class`` its physical
    design, ``hole_names`` the holes' labels in reports, ``budget_option`` the study key
    that sets the budget (named in errors).
    """

    design_class: eqx.AbstractClassVar[type]
    physical_class: eqx.AbstractClassVar[type]
    budget_option: eqx.AbstractClassVar[str]
    #: Lines solved by eigen-expansion (``linear_frf(..., spectral=True)``) or by LU per line.
    spectral: eqx.AbstractClassVar[bool]

    holes: eqx.AbstractVar[int]
    length: eqx.AbstractVar[float]
    hole_diameter: eqx.AbstractVar[float]
    diameter_range: eqx.AbstractVar[tuple]
    packing_min: eqx.AbstractVar[float]
    min_fill_length: eqx.AbstractVar[float]
    mass_budget: eqx.AbstractVar[float]
    structure_mass: eqx.AbstractVar[float]
    force_rms: eqx.AbstractVar[float]
    band_hz: eqx.AbstractVar[float]
    resolution_hz: eqx.AbstractVar[float]
    iterations: eqx.AbstractVar[int]
    measurement: eqx.AbstractVar[int]
    bands: eqx.AbstractVar[tuple]
    #: The granular closure's parameters (``GranularClosure`` field order) or () for the contact
    #: closure (docs/MODEL.md §13, §18); a tuple, so the space stays hashable.
    granular: eqx.AbstractVar[tuple]

    # ------------------------------------------------------------------ what a space defines

    @property
    @abc.abstractmethod
    def freqs(self):
        """FRF lines of the linearised route, Hz (NumPy)."""

    @property
    @abc.abstractmethod
    def hole_names(self):
        """Label of each hole in constraint names."""

    @abc.abstractmethod
    def to_physical(self, design, material):
        """Map the unconstrained ``design`` onto the feasible set (every constraint holds)."""

    @abc.abstractmethod
    def particle_mass(self, physical, material):
        """Total particle mass of a physical design, kg."""

    @abc.abstractmethod
    def lightest_mass(self, material):
        """Particle mass of the lightest design of the box (Θ_min, ℓ_min in every hole), kg."""

    @abc.abstractmethod
    def system(self, physical, material):
        """The calibrated ``ModalSystem`` of a physical design (traceable in every leaf)."""

    @abc.abstractmethod
    def constraints(self, physical, material):
        """Every constraint with its margin (≥ 0 when satisfied): ``constraint_row`` dicts."""

    # ------------------------------------------------------------------ common to every space

    @property
    def closure_name(self):
        """"granular" or "contact": the space's closure, as the study configuration names it."""
        return "granular" if self.granular else "contact"

    def closure_kwargs(self):
        """``modal_system`` keywords of the space's closure: ``granular`` for the granular one."""
        return {"granular": GranularClosure(*self.granular)} if self.granular else {}

    def starts(self, count, seed, scale=1.0):
        """``count`` starting designs: the centre of the box, then seeded random ones."""
        cls = self.design_class
        return [cls.zeros(self.holes)] + [cls.random(self.holes, [seed, k], scale) for k in range(1, count)]

    def evaluate_physical(self, physical, material) -> Outputs:
        """Model outputs of a physical design on the calibrated linearised route: ζ and f of
        modes 1–5 by ``response.linear_fits`` in the fixed bands (the measurement point's fit,
        handed over to the mode's own coordinate where the point shows no peak), the accelerance
        at every point, the particle mass."""
        sys = self.system(physical, material)
        freqs = jnp.asarray(self.freqs)
        lo, hi = (jnp.asarray(b)[:TRACED_MODES] for b in self.bands)
        f, z, _, frf = linear_fits(sys, freqs, (lo, hi), self.measurement, force_rms=self.force_rms,
                                   band_hz=self.band_hz, iterations=self.iterations, spectral=self.spectral)
        return Outputs(z, f, freqs, frf, self.particle_mass(physical, material), jnp.asarray(self.structure_mass),
                       physical)

    def evaluate(self, design, material) -> Outputs:
        """``evaluate_physical`` of ``to_physical(design)``: what an objective sees."""
        return self.evaluate_physical(self.to_physical(design, material), material)

    def check_budget(self, material_name):
        """Raise ``PdjaxInputError`` if the lightest design already exceeds the budget."""
        least = float(self.lightest_mass(as_material(material_name)))
        if least > self.mass_budget:
            raise PdjaxInputError(f"mass budget {self.mass_budget:g} kg is below the lightest {material_name} design "
                                  f"({least:g} kg at packing_min and min_fill_length in every hole): raise "
                                  f"{self.budget_option} or lower packing_min / min_fill_length_mm")

    @property
    def hole_lengths(self):
        """Each hole's length, m (every hole runs the structure's ``length``)."""
        return (self.length,) * len(self.hole_names)

    def shared_constraints(self, physical, mass):
        """The constraint rows of every design: the particle diameter (the box, the
        material's validity, a fifth of the hole diameter), the particle ``mass`` (kg)
        against the budget, and per hole Θ and the fill extent inside the hole."""
        p = jax.tree.map(np.asarray, physical)
        lo, hi = self.diameter_range
        rows = [constraint_row("particle diameter", p.diameter, lo, ">=", "m"),
                constraint_row("particle diameter", p.diameter, hi, "<=", "m"),
                constraint_row("particle diameter (material validity)", p.diameter, DIAMETER_RANGE[1], "<=", "m"),
                constraint_row("particle diameter (fifth of hole diameter)", p.diameter, self.hole_diameter / 5.0,
                               "<=", "m"),
                constraint_row("particle mass budget", mass, self.mass_budget, "<=", "kg")]
        for i, name in enumerate(self.hole_names):
            rows += [constraint_row(f"hole {name} packing Theta", p.packing[i], 0.0, ">=", ""),
                     constraint_row(f"hole {name} packing Theta", p.packing[i], 1.0, "<=", ""),
                     constraint_row(f"hole {name} packing Theta (problem minimum)", p.packing[i], self.packing_min,
                                    ">=", ""),
                     constraint_row(f"hole {name} fill_start", p.fill_start[i], 0.0, ">=", "m"),
                     constraint_row(f"hole {name} fill_end", p.fill_end[i], self.hole_lengths[i], "<=", "m"),
                     constraint_row(f"hole {name} fill length", p.fill_end[i] - p.fill_start[i],
                                    self.min_fill_length, ">=", "m")]
        return rows


__all__ = ["EPS", "TRACED_MODES", "AbstractDesignSpace", "AbstractPhysical", "as_material", "budget_scale",
           "closure_settings", "constraint_row", "fits"]
