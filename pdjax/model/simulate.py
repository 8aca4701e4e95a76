"""Coupled particle–beam simulation in modal coordinates with diffrax (paper Section 6).

Equations of motion (docs/MODEL.md, "Coupled simulation"). With mass-normalised free–free
modes φ_k of the drilled beam (two rigid-body modes first), modal coordinates q_k and the
equivalent spheres' heights z_j (in the frame of the suspended beam, gravity g):

    q̈_k = −2ζ_kω_k q̇_k − ω_k² q_k + φ_k(x_e) F(t) − Σ_j φ_k(a_j)(F_j − m_j g) + Q_k
    z̈_j = F_j/m_j − g,           F_j = wall force on sphere j at u_j = z_j − w(a_j)
    Q_k = −Σ_n W_n s T_n tanh(s γ̇_n / v_ε) ψ_k(x_n),   γ̇_n = Σ_k ψ_k(x_n) q̇_k

ψ_k = φ_k' − (mean of φ_k' over the fill) is the modal relative slope at the shear
quadrature nodes x_n, T_n the friction force per length of the hole the node belongs to.
With ``stick_length`` set (``modal_system(..., stick_ratio=λ)``) the tanh is z_n instead,
the state of a stick–slip element per node (``shear.stick_rate``), integrated with the
motion. The support reaction of the suspension balances the spheres' static weight. Five
energy states are integrated with the motion: work input, structural, shear and impact
dissipation, and elastic energy (contacts, stick springs), so the ledger closes to
integration accuracy.
"""

import math

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from pdjax._validate import concrete, check_range, error_if
from pdjax.structures.beam import EMPTY_BEAM_DAMPING, Beam, free_free_shapes
from pdjax.bed.impact import CONTACT_SMOOTHING, damping_coefficient, equivalent_spheres, resting_contact, wall_contacts
from pdjax.bed.packing import ParticleBed, check_bed_in_hole, layer_spacing
from pdjax.bed.pressure import GRAVITY
from pdjax.bed.shear import (
    fill_quadrature,
    relative_slope,
    shear_force_per_length,
    shear_traction,
    stick_dissipation,
    stick_rate,
)

#: Default points of the paper's beam (Fig. 14 is missing; docs/MODEL.md): excitation
#: 10 mm from one end, measurement points #1–#3, all chosen off the nodes of modes 1–5.
EXCITATION_X = 0.01
MEASUREMENT_X = (0.49, 0.37, 0.13)
#: Regularisation velocity of the Coulomb law, m/s: ~1 % of the inter-layer slip rates.
SLIP_RATE_SMOOTHING = 1e-7


class ModalSystem(eqx.Module):
    """Every array the right-hand side needs: a pure pytree, built by ``modal_system`` (beam)
    or ``plate_system.plate_system`` (plate). The first ``rigid_modes`` (static) modes are
    rigid-body modes with omega 0; the rest are elastic, ascending."""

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

    def elastic_frequencies_hz(self, count):
        """Natural frequencies of the first ``count`` elastic modes (after the ``rigid_modes``
        rigid-body modes), Hz."""
        return np.asarray(self.omega)[self.rigid_modes:self.rigid_modes + count] / (2.0 * math.pi)

    def static_penetration(self):
        """Gravity penetration of each resting sphere, (m g / k)^{2/3}, m."""
        return resting_contact(self.sphere_mass, self.sphere_stiffness, self.sphere_alpha, self.gravity)[0]


def _rigid_and_bending(x, length, mass, count):
    """Mass-normalised rigid (2) and bending (count) shapes and slopes at ``x``."""
    phi, dphi, _ = free_free_shapes(x, length, count)
    norm = 1.0 / jnp.sqrt(mass)
    one = jnp.ones_like(x)
    rot = jnp.sqrt(12.0) / length
    shapes = jnp.concatenate([jnp.stack([one, rot * (x - 0.5 * length)]), phi]) * norm
    slopes = jnp.concatenate([jnp.stack([0.0 * one, rot * one]), dphi]) * norm
    return shapes, slopes


def modal_system(beam: Beam, bed: ParticleBed | None = None, num_modes: int = 8, zeta=None,
                 excitation_x=EXCITATION_X, measurement_x=MEASUREMENT_X, spheres_per_hole: int = 5,
                 restitution=None, contact_modulus=None, pressure_scale=None, shear_nodes: int = 24,
                 slip_rate_smoothing=SLIP_RATE_SMOOTHING, contact_smoothing=CONTACT_SMOOTHING,
                 gravity=GRAVITY, calibrated=True, stick_ratio=None):
    """Assemble the modal model of ``beam`` with ``bed`` in every hole (``None``: empty), or
    with one bed per hole when ``bed`` is a tuple of ``ParticleBed`` (same ``max_layers``).

    **Arguments:** ``num_modes`` elastic modes (static); ``zeta`` their structural damping
    ratios (default: Table 3's empty drilled beam for modes 1–5, the last value above);
    ``excitation_x``, ``measurement_x`` positions along the beam (m); ``spheres_per_hole``
    (static); the closure of the bed — ``restitution`` e and modulus ``contact_modulus``
    (Pa) of the particle–wall contacts, ``pressure_scale`` on the granular pressure
    (1 = gravity, eq. 7') — each defaulting to the shipped calibration
    (``pdjax.tasks.calibration.load()``), or with ``calibrated=False`` to ``PHYSICAL_CLOSURE``
    (e = 0.6, Hertz modulus of the materials, gravity pressure);
    ``shear_nodes`` Gauss points per hole; smoothing of slip rate (m/s) and contact (m);
    ``stick_ratio`` λ: the layers' contacts stick below a slip δ_y = λ s (s the layer
    spacing; ``shear.stick_rate``, docs/MODEL.md §13), default None: pure Coulomb sliding.
    """
    length = concrete(beam.length)  # None when the beam is built under tracing (design optimisation)
    length = math.inf if length is None else float(length)
    check_range(excitation_x, "excitation_x", 0.0, length, unit="m")
    measurement_x = jnp.atleast_1d(jnp.asarray(measurement_x, jnp.float64))
    check_range(measurement_x, "measurement_x", 0.0, length, unit="m")
    if zeta is None:
        base = np.asarray(EMPTY_BEAM_DAMPING)
        zeta = np.concatenate([base, np.full(max(num_modes - base.size, 0), base[-1])])[:num_modes]
    zeta = check_range(jnp.broadcast_to(jnp.asarray(zeta, jnp.float64), (num_modes,)), "zeta", 0.0, 1.0,
                       hi_open=True)
    restitution, contact_modulus, pressure_scale = closure_defaults(restitution, contact_modulus, pressure_scale,
                                                                    calibrated)
    pressure_scale = check_range(pressure_scale, "pressure_scale", 0.0)
    if stick_ratio is not None:
        stick_ratio = check_range(stick_ratio, "stick_ratio", 0.0, lo_open=True)
    if isinstance(bed, list | tuple):
        bed = tuple(bed)
        if len(bed) != len(beam.section.holes):
            raise ValueError(f"{len(bed)} beds given for {len(beam.section.holes)} holes: pass one per hole")
    if bed is not None:
        for hole, b in zip(beam.section.holes, _per_hole(bed, beam.section.holes)):
            check_bed_in_hole(b, hole)
    return _assemble(beam, bed, num_modes, zeta, _traced(excitation_x), measurement_x, spheres_per_hole,
                     _traced(restitution), _traced(contact_modulus), pressure_scale, shear_nodes,
                     _traced(slip_rate_smoothing), _traced(contact_smoothing), _traced(gravity), stick_ratio)


#: The bed's physical (uncalibrated) closure: e, E_c (None: Hertz value of the materials), scale.
PHYSICAL_CLOSURE = (0.6, None, 1.0)


def closure_defaults(restitution, contact_modulus, pressure_scale, calibrated=True):
    """Fill the closure parameters left ``None``: from the shipped calibration
    (``pdjax.tasks.calibration.load()``, docs/MODEL.md §13) or, with ``calibrated=False``, from
    ``PHYSICAL_CLOSURE``."""
    given = (restitution, contact_modulus, pressure_scale)
    if calibrated:
        from pdjax.tasks.calibration import load

        closure = load()
        defaults = (closure.restitution, closure.contact_modulus, closure.pressure_scale)
    else:
        defaults = PHYSICAL_CLOSURE
    return tuple(d if g is None else g for g, d in zip(given, defaults))


def _per_hole(bed, holes):
    """One bed per hole: ``bed`` itself if it is a tuple, else ``bed`` repeated."""
    return bed if isinstance(bed, tuple) else (bed,) * len(holes)


def _traced(x):
    """Numbers as arrays, so ``filter_jit`` traces them instead of recompiling per value."""
    return None if x is None else jnp.asarray(x, jnp.float64)


@eqx.filter_jit
def _assemble(beam, bed, num_modes, zeta, excitation_x, measurement_x, spheres_per_hole, restitution,
              contact_modulus, pressure_scale, shear_nodes, slip_rate_smoothing, contact_smoothing, gravity,
              stick_ratio=None):
    """The numerical core of ``modal_system``, compiled once per shape (eager op-by-op
    execution of the same code costs ~8 s of small compilations)."""
    length = beam.length
    mass = beam.mass_per_length * length
    omega_el = 2.0 * math.pi * beam.bending_frequencies(num_modes)
    omega = jnp.concatenate([jnp.zeros(2), omega_el])
    zeta = jnp.concatenate([jnp.zeros(2), zeta])

    def shapes(x):
        return _rigid_and_bending(jnp.asarray(x, jnp.float64), length, mass, num_modes)

    phi_force = shapes(excitation_x)[0]
    phi_measure = shapes(measurement_x)[0]
    holes = beam.section.holes
    if bed is None:
        empty = jnp.zeros((num_modes + 2, 0))
        return ModalSystem(omega, zeta, phi_force, phi_measure, empty, empty, jnp.zeros(0), jnp.zeros(0),
                           jnp.asarray(slip_rate_smoothing), jnp.zeros(0), jnp.zeros(0), jnp.zeros(0),
                           jnp.zeros(0), jnp.asarray(contact_smoothing), jnp.asarray(gravity))
    psi, weight, spacing = [], [], []
    sph = []
    for hole, hole_bed in zip(holes, _per_hole(bed, holes)):
        x, w = fill_quadrature(hole, shear_nodes)
        psi.append(relative_slope(shapes(x)[1], w))
        t = pressure_scale * shear_force_per_length(hole_bed, hole, gravity)
        s = layer_spacing(hole_bed.filling_ratio, 0.5 * hole_bed.diameter)
        weight.append(w * s * t)
        spacing.append(jnp.full_like(w, s))
        sph.append(equivalent_spheres(hole_bed, hole, beam.material, spheres_per_hole, restitution, contact_modulus,
                                      contact_smoothing))
    positions = jnp.concatenate([sp.positions for sp in sph])
    per = spheres_per_hole

    def rep(attr):
        return jnp.concatenate([jnp.full((per,), getattr(sp, attr)) for sp in sph])

    spacing = jnp.concatenate(spacing)
    return ModalSystem(
        omega, zeta, phi_force, phi_measure, shapes(positions)[0], jnp.concatenate(psi, axis=1),
        jnp.concatenate(weight), spacing, jnp.asarray(slip_rate_smoothing, jnp.float64),
        rep("mass"), rep("gap"), rep("stiffness"), jax.vmap(damping_coefficient)(rep("restitution")),
        jnp.asarray(contact_smoothing, jnp.float64), jnp.asarray(gravity, jnp.float64),
        stick_length=None if stick_ratio is None else stick_ratio * spacing,
    )


def _sphere_forces(sys: ModalSystem, u, v):
    """Wall forces on the spheres at the bottom and top contacts, and their elastic parts, N."""
    damping = sys.sphere_alpha * jnp.sqrt(sys.sphere_mass * sys.sphere_stiffness)
    return wall_contacts(u, v, sys.sphere_gap, sys.sphere_stiffness, damping, sys.contact_smoothing)


LEDGER = ("work", "structural", "shear", "impact", "contact")


def _split(sys: ModalSystem, y):
    """Views of the flat state vector [q, q̇, z, ż, s, ledger] (s: the stick–slip states f/T)."""
    n, j, k = sys.num_modes, sys.num_spheres, sys.num_stick
    a = 2 * n + 2 * j
    return y[:n], y[n:2 * n], y[2 * n:2 * n + j], y[2 * n + j:a], y[a:a + k], y[a + k:]


def _particle_forces(sys: ModalSystem, y):
    """The particles' generalised forces on the modes, the wall forces on the spheres, the
    stick–slip states' rates, and the ledger's particle terms (shear and impact dissipation,
    elastic power of the contacts and of the stick springs)."""
    q, qd, z, zd, stick, _ = _split(sys, y)
    gamma_dot = qd @ sys.psi_shear
    slip_rate = sys.layer_spacing * gamma_dot
    u = z - q @ sys.phi_spheres
    v = zd - qd @ sys.phi_spheres
    fb, eb, ft, et = _sphere_forces(sys, u, v)
    wall = fb - ft
    contact = eb @ (-v) + et @ v
    if sys.stick_length is None:
        traction = -shear_traction(slip_rate, sys.shear_weight, sys.slip_rate_smoothing)
        shear, stick_dot = gamma_dot @ traction, stick  # no stick states: stick is empty
    else:  # stick–slip: the friction force is T z; its spring's power joins the elastic ledger term
        traction = sys.shear_weight * stick
        shear = jnp.sum(stick_dissipation(stick, slip_rate, sys.shear_weight / sys.layer_spacing,
                                          sys.slip_rate_smoothing))
        contact = contact + gamma_dot @ traction - shear
        stick_dot = stick_rate(stick, slip_rate, sys.stick_length, sys.slip_rate_smoothing)
    modal = -(sys.psi_shear @ traction) - sys.phi_spheres @ (wall - sys.sphere_mass * sys.gravity)
    terms = (shear, (fb - eb) @ (-v) + (ft - et) @ v, contact)
    return modal, wall, stick_dot, terms


def _rhs(t, y, args):
    sys, force = args
    q, qd, z, zd, _, _ = _split(sys, y)
    f = force(t)
    # Structural (viscous equivalent of the loss factor at each mode's frequency).
    damp = 2.0 * sys.zeta * sys.omega * qd
    acc = -damp - sys.omega**2 * q + sys.phi_force * f
    # Shear friction between particle layers and the equivalent spheres' wall forces.
    modal, wall, stick_dot, (shear, impact, contact) = _particle_forces(sys, y)
    acc = acc + modal
    zdd = wall / sys.sphere_mass - sys.gravity
    ledger = jnp.stack([f * (sys.phi_force @ qd), qd @ damp, shear, impact, contact])
    return jnp.concatenate([qd, acc, zd, zdd, stick_dot, ledger])


class Response(eqx.Module):
    """Sampled output of ``simulate``: time series at ``ts`` (s), shape (T,) or (m, T).

    ``displacement`` (m), ``velocity`` (m/s), ``acceleration`` (m/s²) at the measurement
    points; ``force`` (N); ``ledger`` the cumulative energies (J): ``work`` input,
    ``structural``, ``shear`` and ``impact`` dissipation; ``stored`` the mechanical energy
    (kinetic + modal strain + contact + gravity, relative to the start); ``power`` the
    instantaneous rates of the ledger's terms at each sample (W); ``num_steps``.
    """

    ts: Float[Array, " T"]
    displacement: Float[Array, "m T"]
    velocity: Float[Array, "m T"]
    acceleration: Float[Array, "m T"]
    force: Float[Array, " T"]
    ledger: dict
    power: dict
    stored: Float[Array, " T"]
    num_steps: Array
    status: Array

    @property
    def ok(self):
        """True where the solve reached the end (``status`` 0; 1 = max_steps, 2 = other failure)."""
        return self.status == 0

    def ledger_residual(self):
        """(work − stored − dissipation) / max|work|: the ledger's closure error over time."""
        lg = self.ledger
        dissipated = lg["structural"] + lg["shear"] + lg["impact"]
        return (lg["work"] - self.stored - dissipated) / jnp.max(jnp.abs(lg["work"]))


def initial_state(sys: ModalSystem):
    """Beam at rest, spheres resting on their gravity-loaded contacts, ledger empty."""
    n = sys.num_modes
    return jnp.concatenate([jnp.zeros(2 * n), -sys.static_penetration(),
                            jnp.zeros(sys.num_spheres + sys.num_stick + len(LEDGER))])


def default_max_steps(sys: ModalSystem, duration):
    """Step budget: 100 steps per period of the fastest modal or contact frequency, +1000.

    Tsit5 at rtol 1e-6 takes ~20–40 per period of the highest mode; chattering contacts at
    full packing take up to twice that, so the budget leaves a margin of 1.5–5.
    """
    try:
        omega = np.asarray(sys.omega)
    except jax.errors.TracerArrayConversionError:
        raise ValueError("max_steps cannot be sized from traced inputs: pass max_steps explicitly when "
                         "simulating under jit, grad or vmap (default_max_steps(system, duration) on concrete "
                         "inputs gives the default)") from None
    f_max = omega.max() / (2.0 * math.pi)
    if sys.sphere_mass.shape[0]:
        k_lin = resting_contact(sys.sphere_mass, sys.sphere_stiffness, sys.sphere_alpha, sys.gravity)[1]
        f_max = max(f_max, float(np.max(np.sqrt(np.asarray(k_lin / sys.sphere_mass)))) / (2.0 * math.pi))
    return int(100 * float(duration) * f_max) + 1000


class SimulationError(RuntimeError):
    """The solve did not reach the end (step budget exhausted or step collapse)."""


def simulate(sys: ModalSystem, force, duration, sample_rate=16384.0, rtol=1e-6, atol=1e-15, max_steps=None,
             solver=None, adjoint=None, progress=False, throw=True):
    """Integrate the coupled model from rest for ``duration`` s; sample at ``sample_rate`` Hz.

    **Arguments:** ``sys`` from ``modal_system``; ``force`` a callable t ↦ N (see
    ``pdjax.model.excitation``); ``rtol``, ``atol`` of the adaptive step (Tsit5 by default);
    ``max_steps`` (static; default ``default_max_steps``); ``adjoint`` for gradients
    (default diffrax's recursive checkpointing); ``progress`` prints a text progress meter;
    ``throw`` (static) raises on failure, otherwise the failure is only recorded in
    ``Response.status`` (for batches: see ``simulate_batch``). **Returns** a ``Response``.
    **Raises** a runtime error naming the fix if the step budget is exhausted or the step
    collapses.
    """
    duration = float(duration)
    check_range(duration, "duration", 0.0, lo_open=True, unit="s")
    check_range(sample_rate, "sample_rate", 0.0, lo_open=True, unit="Hz")
    if max_steps is None:
        max_steps = default_max_steps(sys, duration)
    n_samples = int(math.floor(duration * sample_rate * (1 + 1e-12))) + 1
    ts = jnp.arange(n_samples) / sample_rate
    y0 = initial_state(sys)

    def observe(t, y, args):
        q, qd, z, zd, _, lg = _split(sys, y)
        dy = _rhs(t, y, args)
        qdd, power = _split(sys, dy)[1], _split(sys, dy)[5]
        u = z - q @ sys.phi_spheres
        stored = (0.5 * jnp.sum(qd**2) + 0.5 * jnp.sum(sys.omega**2 * q**2) + 0.5 * jnp.sum(sys.sphere_mass * zd**2)
                  + jnp.sum(sys.sphere_mass * sys.gravity * (u + sys.static_penetration())) + lg[4])
        return {"x": q @ sys.phi_measure, "v": qd @ sys.phi_measure, "a": qdd @ sys.phi_measure, "f": args[1](t),
                "ledger": lg, "power": power, "stored": stored}

    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(_rhs), diffrax.Tsit5() if solver is None else solver, 0.0, duration, 0.1 / sample_rate, y0,
        args=(sys, force), saveat=diffrax.SaveAt(ts=ts, fn=observe),
        stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol, dtmin=1e-12 * duration, force_dtmin=False,
                                                  dtmax=0.25 / sample_rate),
        max_steps=max_steps, throw=False,
        adjoint=diffrax.RecursiveCheckpointAdjoint() if adjoint is None else adjoint,
        progress_meter=diffrax.TextProgressMeter() if progress else diffrax.NoProgressMeter(),
    )
    ys = sol.ys
    status = jnp.where(sol.result == diffrax.RESULTS.successful, 0,
                       jnp.where(sol.result == diffrax.RESULTS.max_steps_reached, 1, 2))
    if throw:
        messages = {1: f"simulation hit max_steps={max_steps} before the end: pass a larger max_steps, a shorter "
                       "duration, looser rtol/atol, or a softer contact_modulus",
                    2: "simulation failed (step size collapsed or non-finite state): loosen rtol/atol, raise "
                       "contact_smoothing or slip_rate_smoothing, or check the inputs"}
        code = concrete(status)
        if code is not None:  # eager call: raise here, no host callback in the compiled solve
            if int(code) in messages:
                raise SimulationError(messages[int(code)])
        else:  # under jit/vmap/grad: a runtime check (equinox host callback)
            for value, message in messages.items():
                ys = error_if(ys, status == value, message)
    ledger = {name: ys["ledger"][:, i] for i, name in enumerate(LEDGER[:4])}
    power = {name: ys["power"][:, i] for i, name in enumerate(LEDGER[:4])}
    return Response(ts, ys["x"].T, ys["v"].T, ys["a"].T, ys["f"], ledger, power, ys["stored"],
                    sol.stats["num_steps"], status)


def stack_systems(systems):
    """Stack same-shaped ``ModalSystem`` s (same mode, sphere and node counts) into a batch."""
    return jax.tree.map(lambda *leaves: jnp.stack(leaves), *systems)


def simulate_batch(systems: ModalSystem, force, duration, sample_rate=16384.0, rtol=1e-6, atol=1e-15,
                   max_steps=None):
    """``simulate`` over a batch of systems (leading axis, see ``stack_systems``) with vmap.

    A failing member never raises and never poisons the others: its ``status`` is 1
    (max_steps) or 2 (other failure) and the rest keep their values. ``max_steps`` is
    shared; by default it is sized for the most demanding member.
    """
    duration = float(duration)
    check_range(duration, "duration", 0.0, lo_open=True, unit="s")
    check_range(sample_rate, "sample_rate", 0.0, lo_open=True, unit="Hz")
    if max_steps is None:
        count = systems.omega.shape[0]
        max_steps = max(default_max_steps(jax.tree.map(lambda x, i=i: x[i], systems), duration) for i in range(count))

    def one(sys):
        return simulate(sys, force, duration, sample_rate, rtol, atol, max_steps, throw=False)

    return eqx.filter_jit(eqx.filter_vmap(one))(systems)
