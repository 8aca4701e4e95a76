"""Coupled particle–structure simulation in modal coordinates with diffrax (paper Section 6).

Equations of motion (docs/MODEL.md, "Coupled simulation"). With mass-normalised free–free
modes φ_k of the drilled structure (its rigid-body modes first, ``model.system``), modal coordinates q_k and the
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
integration accuracy. Under the granular closure (``sys.granular``) each sphere is a bed
element on the seated columns' contact, held by its cohesion and damped at the micro-slip loss
of its running mean-square acceleration, one more state per element (``_sphere_forces``).
"""

import math

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from pdjax._smooth import softplus
from pdjax._validate import check_range
from pdjax.bed import granular
from pdjax.bed.impact import resting_contact, wall_contacts
from pdjax.bed.shear import shear_traction, stick_dissipation, stick_rate
from pdjax.model.results import RESULTS, check, from_diffrax
from pdjax.model.system import ModalSystem


def _sphere_forces(sys: ModalSystem, u, v, mean_square):
    """Wall forces on the spheres at the bottom and top contacts, and their elastic parts, N.

    A granular bed element (``sys.granular``) stands on the seated columns' contact
    (``granular.seated_contact``) damped at the micro-slip loss of its running RMS
    acceleration √``mean_square`` (``granular.seated_loss``, ``seated_damping``), and its
    cohesion holds it on the wall with up to m(a_lift − g) while in contact (a force of
    position only, so counted with the elastic part)."""
    if not sys.granular:
        damping = sys.sphere_alpha * jnp.sqrt(sys.sphere_mass * sys.sphere_stiffness)
        return wall_contacts(u, v, sys.sphere_gap, sys.sphere_stiffness, damping, sys.contact_smoothing)
    loss = granular.seated_loss(jnp.sqrt(mean_square), sys.column_loss, sys.gravity)
    damping = granular.seated_damping(sys.sphere_mass, sys.sphere_stiffness, loss)
    fb, eb, ft, et = wall_contacts(u, v, sys.sphere_gap, sys.sphere_stiffness, damping, sys.contact_smoothing)
    d = softplus(-u, sys.contact_smoothing)
    hold = sys.sphere_mass * (sys.lift_threshold - sys.gravity) * d / (d + sys.contact_smoothing)
    return fb - hold, eb - hold, ft, et


LEDGER = ("work", "structural", "shear", "impact", "contact")


def _split(sys: ModalSystem, y):
    """Views of the flat state vector [q, q̇, z, ż, s, p, ledger] (s: the stick–slip states f/T;
    p: a granular bed element's running mean-square acceleration, m²/s⁴, none otherwise)."""
    n, j, k = sys.num_modes, sys.num_spheres, sys.num_stick
    a, g = 2 * n + 2 * j, j if sys.granular else 0
    return (y[:n], y[n:2 * n], y[2 * n:2 * n + j], y[2 * n + j:a], y[a:a + k], y[a + k:a + k + g],
            y[a + k + g:])


def _particle_forces(sys: ModalSystem, y):
    """The particles' generalised forces on the modes, the wall forces on the spheres, the
    stick–slip states' rates, and the ledger's particle terms (shear and impact dissipation,
    elastic power of the contacts and of the stick springs)."""
    q, qd, z, zd, stick, mean_square, _ = _split(sys, y)
    gamma_dot = qd @ sys.psi_shear
    slip_rate = sys.layer_spacing * gamma_dot
    u = z - q @ sys.phi_spheres
    v = zd - qd @ sys.phi_spheres
    fb, eb, ft, et = _sphere_forces(sys, u, v, mean_square)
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
    q, qd, z, zd, _, mean_square, _ = _split(sys, y)
    f = force(t)
    # Structural (viscous equivalent of the loss factor at each mode's frequency).
    damp = 2.0 * sys.zeta * sys.omega * qd
    acc = -damp - sys.omega**2 * q + sys.phi_force * f
    # Shear friction between particle layers and the equivalent spheres' wall forces.
    modal, wall, stick_dot, (shear, impact, contact) = _particle_forces(sys, y)
    acc = acc + modal
    zdd = wall / sys.sphere_mass - sys.gravity
    mean_square_dot = (zdd**2 - mean_square) / granular.LOSS_WINDOW_S if sys.granular else mean_square
    ledger = jnp.stack([f * (sys.phi_force @ qd), qd @ damp, shear, impact, contact])
    return jnp.concatenate([qd, acc, zd, zdd, stick_dot, mean_square_dot, ledger])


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
    status: RESULTS

    @property
    def ok(self):
        """True where the solve reached the end (``status`` is ``RESULTS.successful``)."""
        return self.status == RESULTS.successful

    def ledger_residual(self):
        """(work − stored − dissipation) / max|work|: the ledger's closure error over time."""
        lg = self.ledger
        dissipated = lg["structural"] + lg["shear"] + lg["impact"]
        return (lg["work"] - self.stored - dissipated) / jnp.max(jnp.abs(lg["work"]))


def initial_state(sys: ModalSystem):
    """Beam at rest, spheres resting on their gravity-loaded contacts, a granular bed at rest
    (its loss at the small-strain value), ledger empty."""
    n = sys.num_modes
    states = sys.num_spheres * (2 if sys.granular else 1) + sys.num_stick + len(LEDGER)
    return jnp.concatenate([jnp.zeros(2 * n), -sys.static_penetration(), jnp.zeros(states)])


def default_max_steps(sys: ModalSystem, duration):
    """Step budget: 100 steps per period of the fastest modal or contact frequency (300 for a
    granular bed), +1000.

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
    # a granular bed's landings load its contact far past its weight (Hertz stiffens as F^{1/3}) and chatter
    return int((300 if sys.granular else 100) * float(duration) * f_max) + 1000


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
    ``Response.status``, a ``RESULTS`` item (for batches: see ``simulate_batch``). **Returns** a ``Response``.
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
        q, qd, z, zd, _, _, lg = _split(sys, y)
        dy = _rhs(t, y, args)
        qdd, power = _split(sys, dy)[1], _split(sys, dy)[6]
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
    status = from_diffrax(sol.result)
    if throw:
        ys = check(ys, status, SimulationError, f" (max_steps={max_steps})")
    ledger = {name: ys["ledger"][:, i] for i, name in enumerate(LEDGER[:4])}
    power = {name: ys["power"][:, i] for i, name in enumerate(LEDGER[:4])}
    return Response(ts, ys["x"].T, ys["v"].T, ys["a"].T, ys["f"], ledger, power, ys["stored"],
                    sol.stats["num_steps"], status)


def simulate_batch(systems: ModalSystem, force, duration, sample_rate=16384.0, rtol=1e-6, atol=1e-15,
                   max_steps=None):
    """``simulate`` over a batch of systems (leading axis, see ``stack_systems``) with vmap.

    A failing member never raises and never poisons the others: its ``status`` is
    ``RESULTS.max_steps_reached`` or ``RESULTS.failed`` and the rest keep their values. ``max_steps`` is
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
