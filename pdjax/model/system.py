"""One coupling for every structure: structure + beds + test set-up + closure → ``ModalSystem``.

The particles in each filled hole (docs/MODEL.md §7 and §11) are

* **equivalent spheres** (``impact.equivalent_spheres``): ``spheres_per_hole`` spheres on
  the hole's axis at the centres of equal parts of the fill, each carrying an equal share
  of the bed volume the hole holds (``AbstractStructure.bed_volumes``: crossing holes share
  theirs), coupled to the structure through its deflection there. They carry the particle
  mass: the structure's modes are those of the empty drilled structure, and the spheres,
  resting on their contacts, load them as added mass below the contacts' resonance;
* **inter-layer shear**: the strain along the hole is the structure's slope along the
  axis minus its mean over the fill, ψ_k = ∂_s φ_k − mean(∂_s φ_k), at ``shear_nodes``
  Gauss points per hole, with the Coulomb force per length of the bed
  (``shear.shear_force_per_length``) scaled by the closure's ``pressure_scale``.

The holes are mapped over (``vmap``: one compiled hole, whatever their number). Nothing
here asks which structure it is: ``AbstractStructure`` supplies modes, shapes and volumes.
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from pdjax._validate import PdjaxInputError, check_range, concrete, require_x64
from pdjax.bed import granular as granular_bed
from pdjax.bed.closure import GranularClosure, closure_defaults
from pdjax.bed.impact import CONTACT_SMOOTHING, damping_coefficient, equivalent_spheres, resting_contact
from pdjax.bed.packing import ParticleBed, check_bed_in_hole, fill_height, layer_spacing, segment_fraction
from pdjax.bed.pressure import GRAVITY
from pdjax.bed.shear import fill_quadrature, relative_slope, shear_force_per_length
from pdjax.structures.base import AbstractStructure, Modes, TestSetup

#: Regularisation velocity of the Coulomb law, m/s: ~1 % of the inter-layer slip rates.
SLIP_RATE_SMOOTHING = 1e-7


class ModalSystem(eqx.Module):
    """Every array the right-hand side needs: a pure pytree, built by ``modal_system``. The
    first ``rigid_modes`` (static) modes are rigid-body modes with omega 0; the rest are
    elastic, ascending."""

    omega: Float[Array, " k"]  # rad/s, rigid modes 0
    zeta: Float[Array, " k"]
    phi_force: Float[Array, " k"]
    phi_measure: Float[Array, "k m"]
    phi_spheres: Float[Array, "k j"]
    psi_shear: Float[Array, "k n"]  # relative slope at the shear nodes, 1/(m·√kg)
    shear_weight: Float[Array, " n"]  # W_n s T_n, N·m
    layer_spacing: Float[Array, " n"]  # s at each node, m
    slip_rate_smoothing: Float[Array, ""]
    sphere_mass: Float[Array, " j"]
    sphere_gap: Float[Array, " j"]
    sphere_stiffness: Float[Array, " j"]
    sphere_alpha: Float[Array, " j"]
    contact_smoothing: Float[Array, ""]
    gravity: Float[Array, ""]
    rigid_modes: int = eqx.field(static=True, default=2)  # leading modes with omega 0 (beam 2, plate 3)
    #: Stick length δ_y of the inter-layer contacts at each shear node, m (``shear.stick_rate``);
    #: None: pure Coulomb sliding, the shipped law.
    stick_length: Float[Array, " n"] | None = None
    #: The granular closure's bed (``pdjax.bed.granular``; None: the contact closure): each
    #: sphere's columns — heights (m), mass fractions, wave speeds (m/s), the stiffness per unit
    #: mass of the wall contacts they stand on (1/s²) — and lift-off threshold (m/s²); the
    #: seated bed's micro-slip loss coefficient η (``granular.seated_loss``) and the lifted bed's κ.
    column_height: Float[Array, "j q"] | None = None
    column_fraction: Float[Array, "j q"] | None = None
    column_speed: Float[Array, "j q"] | None = None
    column_base: Float[Array, "j q"] | None = None
    lift_threshold: Float[Array, " j"] | None = None
    column_loss: Float[Array, ""] | None = None
    lift_coefficient: Float[Array, ""] | None = None

    @property
    def granular(self):
        """Whether the beds follow the granular closure (seated columns / lifted mass)."""
        return self.column_height is not None

    @property
    def num_modes(self):
        return self.omega.shape[0]

    @property
    def num_spheres(self):
        return self.sphere_mass.shape[0]

    @property
    def num_stick(self):
        """States of the stick–slip shear (one per shear node), 0 for Coulomb shear."""
        return 0 if self.stick_length is None else self.psi_shear.shape[1]

    @property
    def particle_mass(self):
        """Total particle mass carried by the equivalent spheres, kg."""
        return jnp.sum(self.sphere_mass)

    def elastic_frequencies_hz(self, count):
        """Natural frequencies of the first ``count`` elastic modes (after the ``rigid_modes``
        rigid-body modes), Hz."""
        return np.asarray(self.omega)[self.rigid_modes:self.rigid_modes + count] / (2.0 * math.pi)

    def static_penetration(self):
        """Gravity penetration of each resting sphere, (m g / k)^{2/3}, m; a granular bed element
        is also held by its cohesion: (m a_lift / k)^{2/3} (``granular.lift_threshold``)."""
        load = self.gravity if self.lift_threshold is None else self.lift_threshold
        return resting_contact(self.sphere_mass, self.sphere_stiffness, self.sphere_alpha, load)[0]


def _traced(x):
    """Numbers as arrays, so ``filter_jit`` traces them instead of recompiling per value."""
    return None if x is None else jnp.asarray(x, jnp.float64)


def filled_holes(structure: AbstractStructure, beds):
    """The filled holes and their beds: ``beds`` one ``ParticleBed`` for every hole, or one
    entry per hole (``structure.holes()`` order), ``None`` for an empty hole. **Returns**
    ``(holes, along_x, beds)`` of the filled ones, tuples in the structure's order."""
    holes, axes = structure.holes(), structure.hole_axes()
    if isinstance(beds, list | tuple):
        beds = tuple(beds)
        if len(beds) != len(holes):
            raise PdjaxInputError(f"{len(beds)} beds given for {len(holes)} holes: pass one per hole "
                                  "(None for an empty hole)")
    else:
        beds = (beds,) * len(holes)
    keep = [i for i, b in enumerate(beds) if b is not None]
    return tuple(holes[i] for i in keep), tuple(axes[i] for i in keep), tuple(beds[i] for i in keep)


def modal_system(structure: AbstractStructure, beds: ParticleBed | tuple | None = None, num_modes: int = 8,
                 zeta=None, setup: TestSetup | None = None, spheres_per_hole: int = 5, restitution=None,
                 contact_modulus=None, pressure_scale=None, shear_nodes: int = 24,
                 slip_rate_smoothing=SLIP_RATE_SMOOTHING, contact_smoothing=CONTACT_SMOOTHING, gravity=GRAVITY,
                 calibrated=True, stick_ratio=None, modes: Modes | None = None,
                 granular: GranularClosure | None = None):
    """Assemble the modal model of ``structure`` with particle ``beds`` in its holes.

    **Arguments:** ``beds`` ``None`` (empty structure), one ``ParticleBed`` for every hole,
    or one per hole in ``structure.holes()`` order (``None`` for an empty hole; the beds
    may differ in their array leaves — size, packing — not in material or ``max_layers``);
    ``num_modes`` elastic modes (static); ``zeta`` their structural damping ratios (default
    ``structure.structural_damping``); ``setup`` the excitation and measurement points
    (default ``structure.default_setup()``); ``spheres_per_hole`` (static) equivalent
    spheres in each filled hole; the bed's closure — ``restitution`` e and modulus
    ``contact_modulus`` (Pa) of the particle–wall contacts, ``pressure_scale`` on the
    granular pressure (1 = gravity, eq. 7') — each defaulting to the shipped calibration
    (``pdjax.bed.closure.load()``), or with ``calibrated=False`` to ``PHYSICAL_CLOSURE``;
    ``shear_nodes`` Gauss points per hole; smoothing of slip rate (m/s) and contact (m);
    ``stick_ratio`` λ: the layers' contacts stick below a slip δ_y = λ s (s the layer
    spacing; ``shear.stick_rate``, docs/MODEL.md §13), default None: pure Coulomb sliding;
    ``modes`` the structure's ``modes(num_modes)`` when already computed (design studies
    reuse them); ``granular`` a ``GranularClosure``: the beds as seated columns that lift off
    (``pdjax.bed.granular``, docs/MODEL.md §18; in the time domain each sphere is a bed element on
    the columns' contact, ``granular.seated_contact``, with no top contact), the shear at the
    gravity pressure (``pressure_scale`` 1 unless given) with the layers' Mindlin stick
    (``stick_ratio`` ``granular.STICK_RATIO`` unless given).
    **Raises** ``PdjaxInputError`` for a point off the structure, a bed that
    does not fit its hole, a mode set that splits a repeated pair, or JAX's float64 mode off
    (``require_x64``).
    """
    require_x64()
    setup = structure.default_setup() if setup is None else setup
    setup = TestSetup(structure.check_points(setup.excitation, "excitation point"),
                      structure.check_points(setup.measurement, "measurement points"))
    if setup.measurement.ndim == setup.excitation.ndim:  # one measurement point
        setup = TestSetup(setup.excitation, setup.measurement[None])
    zeta = structure.structural_damping(num_modes) if zeta is None else zeta
    zeta = check_range(jnp.broadcast_to(jnp.asarray(zeta, jnp.float64), (num_modes,)), "zeta", 0.0, 1.0,
                       hi_open=True)
    if granular is not None:
        pressure_scale = 1.0 if pressure_scale is None else pressure_scale
        stick_ratio = granular_bed.STICK_RATIO if stick_ratio is None else stick_ratio
    restitution, contact_modulus, pressure_scale = closure_defaults(restitution, contact_modulus, pressure_scale,
                                                                    calibrated)
    pressure_scale = check_range(pressure_scale, "pressure_scale", 0.0)
    if stick_ratio is not None:
        stick_ratio = check_range(stick_ratio, "stick_ratio", 0.0, lo_open=True)
    holes, along_x, filled = filled_holes(structure, beds)
    for hole, bed in zip(holes, filled):
        check_bed_in_hole(bed, hole)
    modes = structure.modes(num_modes) if modes is None else modes
    last, following = concrete(modes.omega[-1]), concrete(modes.next_omega)
    if last is not None and following is not None and following - last < 1e-6 * following:
        raise PdjaxInputError(f"num_modes = {num_modes} keeps one mode of a repeated pair "
                              f"({float(last) / (2 * math.pi):.1f} Hz): the result would depend on an arbitrary "
                              f"basis of the pair; use {num_modes - 1} or {num_modes + 1}")
    return _assemble(structure, modes, holes, along_x, filled, zeta, setup, spheres_per_hole, _traced(restitution),
                     _traced(contact_modulus), pressure_scale, shear_nodes, _traced(slip_rate_smoothing),
                     _traced(contact_smoothing), _traced(gravity), stick_ratio, granular)


def _stack(items):
    return jax.tree.map(lambda *x: jnp.stack([jnp.asarray(v) for v in x]), *items)


@eqx.filter_jit
def _assemble(structure, modes, holes, along_x, beds, zeta, setup, spheres_per_hole, restitution, contact_modulus,
              pressure_scale, shear_nodes, slip_rate_smoothing, contact_smoothing, gravity, stick_ratio=None,
              granular=None):
    """The numerical core of ``modal_system``, compiled once per shape (eager op-by-op
    execution of the same code costs seconds of small compilations)."""
    r = structure.rigid_modes
    common = {"slip_rate_smoothing": jnp.asarray(slip_rate_smoothing, jnp.float64),
              "contact_smoothing": jnp.asarray(contact_smoothing, jnp.float64),
              "gravity": jnp.asarray(gravity, jnp.float64), "rigid_modes": r}
    omega = modes.omega
    zeta = jnp.concatenate([jnp.zeros(r), zeta])
    phi_force = structure.deflection(modes, setup.excitation)
    phi_measure = structure.deflection(modes, setup.measurement)
    if not holes:
        empty, z = jnp.zeros((modes.count, 0)), jnp.zeros(0)
        return ModalSystem(omega, zeta, phi_force, phi_measure, empty, empty, z, z, sphere_mass=z, sphere_gap=z,
                           sphere_stiffness=z, sphere_alpha=z, **common)
    volumes = structure.bed_volumes(holes, along_x, tuple(b.packing for b in beds))
    count = spheres_per_hole

    def one(bed, hole, ax, volume):
        s = layer_spacing(bed.filling_ratio, 0.5 * bed.diameter)
        nodes, w = fill_quadrature(hole, shear_nodes)
        psi = relative_slope(structure.along_hole(modes, hole, ax, nodes)[1], w)
        t = pressure_scale * shear_force_per_length(bed, hole, gravity)
        sp = equivalent_spheres(bed, hole, structure.material, count, restitution, contact_modulus, contact_smoothing)
        phi = structure.along_hole(modes, hole, ax, sp.positions)[0]
        if granular is None:
            cols = ()
        else:
            top = fill_height(bed.packing, hole.radius)
            height, fraction = granular_bed.columns(top, hole.radius)
            area = segment_fraction(top, hole.radius) * math.pi * hole.radius**2
            cols = (height, fraction, granular_bed.column_speeds(bed, height, granular.softness, granular.cohesion,
                                                                 gravity),
                    granular_bed.wall_layer_stiffness(bed, structure.material, height, granular.cohesion,
                                                      granular.wall_softness, gravity),
                    granular_bed.lift_threshold(bed, top, granular.cohesion, gravity),
                    jnp.full_like(w, granular_bed.stuck_bed_slip(bed, top, area, t, s, granular.softness,
                                                                 granular.cohesion, gravity)))
            # the time-domain bed: each element one mass on a Hertz contact of the columns' compliance
            mass = bed.bulk_density * volume / count
            compliance = granular_bed.seated_compliance(*cols[:4])
            sp = eqx.tree_at(lambda e: e.stiffness, sp,
                             granular_bed.seated_contact(mass, compliance, mass * cols[4]))
        return (psi, w * s * t, jnp.full_like(w, s), phi, bed.bulk_density * volume / count, sp.gap, sp.stiffness,
                sp.restitution, cols)

    psi, weight, spacing, phi, mass, gap, stiffness, e, cols = jax.vmap(one)(
        _stack(beds), _stack(holes), jnp.asarray(along_x), volumes)

    def by_hole(a):  # (holes, modes, k) -> (modes, holes * k), hole by hole
        return jnp.moveaxis(a, 0, 1).reshape(a.shape[1], -1)

    def rep(a):  # per hole -> per sphere
        return jnp.repeat(a, count, axis=0)

    stuck = 0.0  # the stuck bed's own shear slip, in series with the contacts' stick (granular closure)
    if granular is not None:
        height, fraction, speed, base, threshold = (rep(a) for a in cols[:5])
        stuck = cols[5].reshape(-1)
        common.update(column_height=height, column_fraction=fraction, column_speed=speed, column_base=base,
                      lift_threshold=threshold, column_loss=granular.micro_slip,
                      lift_coefficient=jnp.asarray(granular_bed.LIFT_COEFFICIENT))
        gap = jnp.ones_like(gap)  # a metre: the hole's top carries no preload and stops no flight
        alpha = jnp.full_like(e, math.sqrt(1.5) / granular_bed.seated_loss(0.0, granular.micro_slip, gravity))
    else:
        alpha = jax.vmap(damping_coefficient)(e)

    spacing = spacing.reshape(-1)
    return ModalSystem(omega, zeta, phi_force, phi_measure, by_hole(phi), by_hole(psi), weight.reshape(-1), spacing,
                       sphere_mass=rep(mass), sphere_gap=rep(gap), sphere_stiffness=rep(stiffness),
                       sphere_alpha=rep(alpha),
                       stick_length=None if stick_ratio is None else stick_ratio * spacing + stuck, **common)


def stack_systems(systems):
    """Stack same-shaped ``ModalSystem`` s (same mode, sphere and node counts) into a batch."""
    return jax.tree.map(lambda *leaves: jnp.stack(leaves), *systems)
