"""Linearised frequency-domain model of the particle-filled structure (a fast route).

Same ``ModalSystem`` as the time-domain simulation, with each non-linear element replaced
by its linearisation at the experiment's level (docs/MODEL.md, "Linearised route"):

* each equivalent sphere rests on its gravity-preloaded Hertz contact: stiffness
  k_lin = (3/2) k δ₀^{1/2} and Tsuji damping c = α√(mk) δ₀^{1/4} (no lift-off, no top
  contact): exact for small motion, wrong once the wall's acceleration exceeds g;
* Coulomb shear between layers: statistical linearisation under Gaussian random slip,
  traction = T·sign(δ̇) ≈ T √(2/π) δ̇/σ_δ̇, with σ_δ̇ the RMS slip rate of the random
  response at that node, found by fixed-point iteration (it depends on the damping);
  with ``ModalSystem.stick_length`` (layers that stick below a slip δ_y) each node is a
  Maxwell element instead (``_stick_response``).

The FRF is then the solution of (K − ω²M + iωC) x = F at every line, differentiable in
every parameter and ~100× cheaper than a simulation. Damping follows from
``half_power_fit`` exactly as for the simulated FRF (``pdjax.model.response``).
"""

import math

import jax
import jax.numpy as jnp
import lineax as lx
import numpy as np
import optimistix as optx

from pdjax import _linalg
from pdjax._validate import concrete, error_if
from pdjax.bed import granular
from pdjax.bed.impact import resting_contact
from pdjax.model.excitation import TEST_BAND_HZ, TEST_FORCE_RMS
from pdjax.model.system import ModalSystem


def matrices(sys: ModalSystem):
    """Mass, stiffness and (shear-free) damping matrices over [modes, spheres]."""
    n, j = sys.num_modes, sys.num_spheres
    _, k, c = resting_contact(sys.sphere_mass, sys.sphere_stiffness, sys.sphere_alpha, sys.gravity)
    phi = sys.phi_spheres

    def coupling(g):
        return jnp.block([[(phi * g) @ phi.T, -phi * g], [-(phi * g).T, jnp.diag(g)]])

    modal = jnp.zeros((n + j, n + j))
    stiffness = modal.at[:n, :n].set(jnp.diag(sys.omega**2)) + coupling(k)
    damping = modal.at[:n, :n].set(jnp.diag(2.0 * sys.zeta * sys.omega)) + coupling(c)
    mass = jnp.diag(jnp.concatenate([jnp.ones(n), sys.sphere_mass]))
    return mass, stiffness, damping


def rigid_motions(sys: ModalSystem):
    """Basis (modes + spheres, rigid modes) of the rigid-body motions of structure and spheres
    together: rigid mode r with every sphere following the wall, z_j = φ_rj. They are the
    common null space of the stiffness and damping of ``matrices`` (the shear's slopes
    vanish on rigid modes)."""
    r = sys.rigid_modes
    return jnp.concatenate([jnp.eye(sys.num_modes)[:, :r], sys.phi_spheres[:r].T])


def _modal_sum(shapes, weights):
    """Σ_j s_kj a_lj s_mj, (lines, modes, modes), for real ``shapes`` (modes, j) and complex
    ``weights`` (lines, j), as two real (lines × j) @ (j × modes²) products."""
    n = shapes.shape[0]
    outer = (shapes[:, None, :] * shapes[None, :, :]).reshape(n * n, -1).T
    return (jnp.real(weights) @ outer + 1j * (jnp.imag(weights) @ outer)).reshape(-1, n, n)


def apparent_masses(sys: ModalSystem, w):
    """The spheres' apparent masses times −ω², −ω² m g/(k − ω²m + iωc) with g = k + iωc,
    as real and imaginary parts (lines, spheres): their resting contacts condensed out
    (``modal_response``). Real arithmetic: cheaper than complex division, and so its derivative."""
    _, k, c = resting_contact(sys.sphere_mass, sys.sphere_stiffness, sys.sphere_alpha, sys.gravity)
    m, wc = sys.sphere_mass[None], w[:, None] * c[None]
    dr = k[None] - w[:, None] ** 2 * m  # d = dr + i wc
    scale = -(w[:, None] ** 2) * m / (dr * dr + wc * wc)  # −ω² m / |d|²; g d̄ = (k + i wc)(dr − i wc)
    return scale * (k[None] * dr + wc * wc), scale * wc * (dr - k[None])


def condensed(sys: ModalSystem, w):
    """The shear-free, structural-damping-free dynamic stiffness over the modes at the lines
    ``w`` (rad/s), with the spheres condensed out, (lines, modes, modes). See ``modal_response``."""
    n = sys.num_modes
    real, imag = apparent_masses(sys, w)
    return _modal_sum(sys.phi_spheres, real + 1j * imag) + (jnp.diag(sys.omega**2)[None]
                                                             - w[:, None, None] ** 2 * jnp.eye(n)[None])


def modal_response(sys: ModalSystem, freqs, force_rms, band_hz, iterations, spectral=False):
    """Lines ω (rad/s), modal displacement per unit force x_q (lines, modes), the shear's
    converged equivalent damping (modes × modes; with sticking layers the nodes' impedance
    of ``_stick_response`` instead) and the force PSD (N²/Hz).

    The spheres are condensed out exactly (their block of K − ω²M + iωC is diagonal and
    they carry no force): each acts on the modes as the apparent mass
    −ω² m g/(k − ω²m + iωc), g = k + iωc, so every line solves a (modes × modes) system
    instead of a (modes + spheres)² one (~10× faster, equal to ~1e-13). The lines' systems
    are solved by ``_linalg.solve``, or with ``spectral`` (Coulomb shear, one CPU device) by
    one eigen-expansion of the uncondensed system per pass (``_linalg.dynamic_solve``: one
    design ~3× faster, its gradient ~1.6× cheaper, the same FRF to ~1e-12; docs/MODEL.md §16).
    The slip-rate variance at node n, Σ_l |ψ_nᵀ v_l|²,
    is ψ_nᵀ Re(Σ_l v̄_l v_lᵀ) ψ_n: one (modes × modes) Gram matrix per pass instead of
    the rates at every node and line.
    """
    psi = sys.psi_shear
    w = 2.0 * math.pi * jnp.asarray(freqs)
    df = freqs[1] - freqs[0]
    psd = force_rms**2 / band_hz
    force = jnp.broadcast_to(sys.phi_force.astype(complex), (w.shape[0], sys.num_modes))
    structural = jnp.diag(2.0 * sys.zeta * sys.omega)
    if sys.granular:
        return (w, *_granular_response(sys, w, force, structural, psd, band_hz, iterations), psd)
    if sys.stick_length is not None:
        base = condensed(sys, w) + 1j * w[:, None, None] * structural[None]
        return (w, *_stick_response(sys, w, base, force, psd * df, iterations), psd)

    spectral = spectral and _linalg.spectral_ready()
    if spectral:  # the spheres' part of the lines' matrices, differentiated once, not in every pass
        apparent = apparent_masses(sys, w)
    else:  # the lines' matrices without the pass's damping
        base = condensed(sys, w)

    def solve(shear):
        if spectral:  # one eigen-expansion of the uncondensed system per pass
            return _linalg.dynamic_solve(_uncondensed, condensed_product, (sys, apparent, shear), w)
        # pdjax._linalg: LAPACK-free when several devices could wedge its thread pool
        return _linalg.solve(base + 1j * w[:, None, None] * (structural + shear)[None], force)

    shear = jnp.zeros((sys.num_modes,) * 2)
    for _ in range(iterations if psi.shape[1] else 0):
        v = w[:, None] * solve(shear)  # modal velocity per unit force, up to the factor i
        gram = jnp.real(v).T @ jnp.real(v) + jnp.imag(v).T @ jnp.imag(v)  # Re Σ_l v̄_l v_lᵀ
        variance = jnp.maximum(jnp.einsum("kn,km,mn->n", psi, gram, psi), 0.0)
        sigma = sys.layer_spacing * jnp.sqrt(psd * df * variance)  # RMS slip rate per node, m/s
        coefficient = sys.shear_weight * sys.layer_spacing * math.sqrt(2.0 / math.pi) / (sigma + 1e-300)
        shear = (psi * coefficient) @ psi.T
    return w, solve(shear), shear, psd


@jax.jit
def _uncondensed(operands):
    """(M, K, C, rigid motions, modal force) of ``modal_response``'s spectral pass with the shear's
    equivalent damping ``shear`` (modes × modes) in C; the force acts on the modes only."""
    sys, _, shear = operands
    mass, stiffness, damping = matrices(sys)
    n = sys.num_modes
    return mass, stiffness, damping.at[:n, :n].add(shear), rigid_motions(sys), sys.phi_force.astype(complex)


@jax.jit
def condensed_product(operands, w, y):
    """The product of ``_uncondensed``'s condensed dynamic stiffness at ``w`` with ``y``
    (lines, modes), line by line, without forming the matrices; real arithmetic (it is
    differentiated in every pass, ``_linalg.dynamic_solve``)."""
    sys, (ar, ai), shear = operands  # ar + i ai = apparent_masses(sys, w)
    phi, damping = sys.phi_spheres, jnp.diag(2.0 * sys.zeta * sys.omega) + shear
    yr, yi = jnp.real(y), jnp.imag(y)
    pr, pi = yr @ phi, yi @ phi
    stiffness, wl = sys.omega**2 - w[:, None] ** 2, w[:, None]
    return (((pr * ar - pi * ai) @ phi.T + stiffness * yr - wl * (yi @ damping))
            + 1j * ((pr * ai + pi * ar) @ phi.T + stiffness * yi + wl * (yr @ damping)))


def _stick_response(sys, w, base, force, weight, iterations):
    """x_q (lines, modes) and the shear nodes' modal impedance g = s²Z (lines, nodes) when the
    layers stick below δ_y (``sys.stick_length``; docs/MODEL.md §13).

    Each node is the Jenkins element of ``shear.stick_rate``: the spring k = T/δ_y in series
    with the Coulomb slider, which is linearised as in ``modal_response`` but on the slider's own
    RMS rate, σ² = ``weight`` Σ_l |k/(k + iω_l c)|² |δ̇_l|² (``weight`` = S_F Δf). So the
    node is a Maxwell element Z(ω) = iωck/(k + iωc), c = T√(2/π)/σ, line by line; δ_y → 0
    gives back the Coulomb linearisation.
    """
    psi, s = sys.psi_shear, sys.layer_spacing
    limit = sys.shear_weight / s  # the slider's limiting force T per node, N

    def solve(g):
        return _linalg.solve(base + _modal_sum(psi, g), force)

    g = jnp.zeros((w.shape[0], psi.shape[1]), complex)
    share = jnp.ones(g.shape)  # |slider rate / slip rate|²: 1 before any shear
    for _ in range(iterations):
        rate = s[None] * ((w[:, None] * solve(g)) @ psi)  # slip rate per unit force, up to the factor i
        sigma = jnp.sqrt(weight * jnp.sum(share * jnp.abs(rate) ** 2, axis=0))
        c = limit * math.sqrt(2.0 / math.pi) / (sigma + 1e-300)
        split = _slider_share(1j * w[:, None] * c[None], sys.stick_length, limit)
        share = jnp.abs(split) ** 2
        g = s[None] ** 2 * 1j * w[:, None] * c[None] * split
    return solve(g), g


#: Relative tolerance (on logarithms of the linearisation's coefficients) of the granular
#: closure's fixed point.
FIXED_POINT_RTOL = 1e-6

#: The fixed point's derivative: the implicit function theorem's linear solve (I − ∂f/∂y)
#: by matrix-free BiCGStab, a product with the pass's Jacobian (or its transpose) per
#: iteration, instead of materialising that Jacobian (one tangent per unknown, ~50): the
#: reverse-mode gradient of the Table-4 objective 6× cheaper, a 4-tangent ``jacfwd`` 3.7×,
#: equal to the LU solve's to ~1e-15 (docs/MODEL.md §16). Not GMRES: its QR is a LAPACK
#: call ``jax.export`` cannot serialise, which would put the command line's granular
#: ``damping`` back to tracing on every run. The pass is a contraction (~0.5 per pass at
#: 10 N), so I − ∂f/∂y is well conditioned; a solve that fails raises, or gives NaN under
#: ``traced_checks_as("nan")``.
FIXED_POINT_ADJOINT = optx.ImplicitAdjoint(linear_solver=lx.BiCGStab(rtol=1e-10, atol=1e-14))


def bed_impedance(sys: ModalSystem, w, lifted, coupling, loss, seated=None):
    """Force per wall velocity (N·s/m) of each granular bed element at the lines ``w`` (rad/s),
    (lines, spheres): (1 − χ) iωm M(ω)/m seated + χ Z_lift lifted (``pdjax.bed.granular``),
    with ``lifted`` χ, the lifted bed's ``coupling`` dashpot (N·s/m) and the seated bed's
    quality factor ``loss`` Q, each per element; ``seated``: M(ω)/m if already computed."""
    m = sys.sphere_mass[None]
    seated = _seated(sys, w, loss) if seated is None else seated
    return ((1.0 - lifted)[None] * 1j * w[:, None] * m * seated
            + lifted[None] * granular.maxwell_impedance(w[:, None], m, coupling[None]))


def _seated(sys, w, loss, phases=None):
    """M(ω)/m of each element, (lines, spheres), at per-element quality factors ``loss``;
    ``phases``: the lines' ``granular.column_phases`` if already computed."""
    w = w[:, None, None]
    if phases is None:
        phases = granular.column_phases(w, sys.column_height[None], sys.column_speed[None])
    return granular.seated_mass_at(w, phases, sys.column_fraction[None], loss[None, :, None], sys.column_base[None])


def granular_response(sys: ModalSystem, freqs, force_rms=TEST_FORCE_RMS, band_hz=TEST_BAND_HZ, iterations=1024):
    """The accelerance of ``linear_frf`` (points, lines) and the granular closure's converged state
    at each bed element (spheres order), over the whole force band, from one fixed point:
    ``"wall_acceleration"`` and ``"bed_acceleration"`` RMS (m/s²; the seated bed's, which
    decides lift-off), ``"lifted"`` χ, ``"coupling"`` the lifted bed's dashpot (N·s/m),
    ``"loss"`` the seated columns' Q."""
    if not sys.granular:
        raise ValueError("granular_response needs a system built with a GranularClosure")
    w, xq, (_, lifted, coupling, sigma_bed, sigma_wall, loss), _ = modal_response(sys, freqs, force_rms, band_hz,
                                                                                   iterations)
    return _accelerance(sys, w, xq), {"wall_acceleration": sigma_wall, "bed_acceleration": sigma_bed,
                                      "lifted": lifted, "coupling": coupling, "loss": loss}


def bed_statistics(sys: ModalSystem, freqs, force_rms=TEST_FORCE_RMS, band_hz=TEST_BAND_HZ, iterations=1024):
    """The converged state of ``granular_response`` alone."""
    return granular_response(sys, freqs, force_rms, band_hz, iterations)[1]


#: Relative spacing δ of the statistics lines (``statistics_lines``).
STATISTICS_SPACING = 0.0025

#: Frequency (Hz) below which the statistics lines are evenly spaced, at δ times it.
STATISTICS_FLOOR_HZ = 20.0


def statistics_lines(band_hz, spacing=STATISTICS_SPACING, floor_hz=STATISTICS_FLOOR_HZ):
    """Lines (rad/s) over the whole force band 0–``band_hz`` and their quadrature weights Δω
    (rad/s), each (lines,), constants whatever is traced: the quadrature of the response
    statistics of the granular closure (the lines of a damping fit cover only the modes'
    search bands). Relative spacing δ = ``spacing`` above ``floor_hz`` f₀, even spacing δf₀
    below: the midpoints in u of equal cells on ω = ω₀ sinh(δu), dω/du = δ√(ω₀² + ω²),
    weighted by their cells' widths, which sum to the band. The midpoint rule on a resonance
    of half-width ζω at spacing δω errs by ~2 exp(−2πζ/δ): δ = 0.0025 integrates every
    resonance of ζ ≥ 0.004 above f₀ to ~1e-4 (2585 lines to 6.4 kHz; an even 1 Hz grid,
    6400 lines, errs by 11 % at ζ = 0.003 and 150 Hz; docs/MODEL.md §18). ``spacing`` 0:
    that even grid, at 0.05 f₀ (1 Hz)."""
    band = concrete(band_hz)
    if band is None:
        raise ValueError("band_hz (the force band) must be a concrete number, not traced")
    delta, base, top = float(spacing), 2.0 * math.pi * float(floor_hz), 2.0 * math.pi * float(band)
    if delta == 0.0:
        h = 0.05 * base
        lines = np.arange(0.5 * h, top, h)
        return jnp.asarray(lines), jnp.full(lines.shape, h)
    span = math.asinh(top / base) / delta  # u at the band's top
    count = max(int(math.ceil(span)), 2)
    edges = base * np.sinh(delta * span / count * np.arange(count + 1))  # cells of equal width in u
    edges[-1] = top
    middle = base * np.sinh(delta * span / count * (np.arange(count) + 0.5))
    return jnp.asarray(middle), jnp.asarray(np.diff(edges))


def _granular_response(sys, w, force, structural, psd, band_hz, iterations):
    """x_q (lines, modes) and the converged linearisation ``(shear, lifted χ, coupling, σ_bed,
    σ_wall, Q)`` of the granular closure (docs/MODEL.md §18), by fixed-point iteration on the
    response statistics over the whole force band (``statistics_lines``), per bed element:

    * σ_bed, the seated bed's RMS acceleration (the wall's, σ_wall, filtered by |M(ω)/m|²:
      its contact force over m) → the lifted fraction χ and the bed's micro-slip loss
      1/Q (``granular.seated_loss``);
    * σ_rel, the RMS wall velocity relative to the lifted bed → the impacts' dashpot;

    and per shear node the RMS slider rate → the Coulomb shear's equivalent damping, in series
    with the layers' stick stiffness T/δ_y (``sys.stick_length``, always set for a granular
    system; ``shear``: the nodes' modal impedance s²Z, lines × nodes)."""
    psi, phi, n, s = sys.psi_shear, sys.phi_spheres, sys.num_modes, sys.layer_spacing
    stats, weight = statistics_lines(band_hz)
    weight = psd * weight[:, None]  # (lines, 1)
    limit = sys.shear_weight / s  # the Coulomb sliders' force T per node, N

    def node_impedance(lines, c):  # s²·(iωc in series with the stick spring k = T/δ_y), (lines, nodes)
        iwc = 1j * lines[:, None] * c[None]
        split = _slider_share(iwc, sys.stick_length, limit)
        return s[None] ** 2 * iwc * split, jnp.abs(split) ** 2

    def solve(lines, state, seated=None):
        c_shear, lifted, coupling, loss = state
        z = bed_impedance(sys, lines, lifted, coupling, loss, seated)
        dyn = (_modal_sum(phi, 1j * lines[:, None] * z) + _modal_sum(psi, node_impedance(lines, c_shear)[0])
               + jnp.diag(sys.omega**2)[None] - lines[:, None, None] ** 2 * jnp.eye(n)[None]
               + 1j * lines[:, None, None] * structural[None])
        rhs = jnp.broadcast_to(force[:1], (lines.shape[0], n))
        # LAPACK-free: a jit-ed jacfwd of LAPACK solves can wedge XLA's CPU thread pool (_linalg)
        return _linalg.solve(dyn, rhs, plain=True)

    mass = sys.sphere_mass
    # the lines' column phases, once for all passes
    phases = granular.column_phases(stats[:, None, None], sys.column_height[None], sys.column_speed[None])
    stuck = 1e3 * limit / sys.stick_length / stats[0]  # a slider's dashpot where its node is a spring to 1e-3

    def update(y, _):
        """One pass: the statistics of the response under the linearisation ``y`` = (ln c_shear, χ,
        ln coupling, ln Q) and the linearisation they give; aux (σ_bed, σ_wall)."""
        state = (jnp.exp(y[0]), y[1], jnp.exp(y[2]), jnp.exp(y[3]))
        seated = _seated(sys, stats, state[3], phases)  # the pass's costliest term: computed once
        x = solve(stats, state, seated)
        u = x @ phi  # wall displacement at each element per unit force
        wall = stats[:, None] ** 4 * jnp.abs(u) ** 2
        sigma_wall = jnp.sqrt(jnp.sum(weight * wall, axis=0))
        # the bed lifts when its contact force would turn tensile: wall motion above the seated
        # bed's own resonance, which does not reach the bed, does not lift it
        sigma_bed = jnp.sqrt(jnp.sum(weight * jnp.abs(seated) ** 2 * wall, axis=0))
        lifted = granular.lifted_fraction(sigma_bed, sys.lift_threshold)
        iwm = 1j * stats[:, None] * mass[None]
        share = jnp.abs(iwm / (state[2][None] + iwm)) ** 2  # |v_rel / v_wall|²
        sigma_rel = jnp.sqrt(jnp.sum(weight * stats[:, None] ** 2 * jnp.abs(u) ** 2 * share, axis=0))
        # a bed that follows the wall, and a slider that sticks, have a dashpot that grows without
        # bound as the level falls (their relative rates vanish with it): each is capped, smoothly,
        # where it is rigid to 1e-3 over the band (c/m = 1e3 ω_top; ωc = 1e3 k at the lowest line)
        coupling = _harmonic_cap(granular.lifted_coupling(mass, sigma_rel, sys.lift_coefficient, sys.gravity),
                                 1e3 * mass * stats[-1])
        c_shear = state[0]
        if psi.shape[1]:
            rate = s[None] * ((stats[:, None] * x) @ psi)  # slip rate per unit force, up to the factor i
            slider = node_impedance(stats, state[0])[1]  # |slider rate / slip rate|²
            sigma = jnp.sqrt(jnp.sum(weight * slider * jnp.abs(rate) ** 2, axis=0))
            c_shear = _harmonic_cap(limit * math.sqrt(2.0 / math.pi) / (sigma + 1e-300), stuck)
        loss = granular.seated_loss(sigma_bed, sys.column_loss, sys.gravity)
        return (jnp.log(c_shear), lifted, jnp.log(coupling), jnp.log(loss)), (sigma_bed, sigma_wall)

    # first pass from a bed seated and at rest (Q at its small-strain value, sliders stuck), whose
    # lifted part does not follow the wall (σ_rel = σ_v): the fixed point of a perfectly following
    # bed (σ_rel = 0, an infinite dashpot) is not the physical one
    zero = jnp.zeros_like(mass)
    start = (jnp.log(stuck), zero, jnp.full_like(mass, -1e3),
             jnp.log(granular.seated_loss(zero, sys.column_loss, sys.gravity)))
    y0 = jax.lax.stop_gradient(update(start, None)[0])
    # then to the fixed point, differentiated by the implicit function theorem (optimistix);
    # ``iterations`` bounds the passes (a solve that does not converge raises)
    # (checked by pdjax's own traced check, not optimistix's ``throw``: under the CLI's
    # ``traced_checks_as("nan")`` it then needs no host callback and the executable is cacheable)
    sol = optx.fixed_point(update, optx.FixedPointIteration(rtol=FIXED_POINT_RTOL, atol=1e-9, damp=0.3), y0,
                           has_aux=True, max_steps=iterations, adjoint=FIXED_POINT_ADJOINT, throw=False)
    y = error_if(sol.value, sol.result != optx.RESULTS.successful,
                 f"the bed's fixed point did not converge in iterations = {iterations} passes (rtol "
                 f"{FIXED_POINT_RTOL}); raise iterations")
    sigma_bed, sigma_wall = sol.aux
    state = (jnp.exp(y[0]), y[1], jnp.exp(y[2]), jnp.exp(y[3]))
    return solve(w, state), (node_impedance(w, state[0])[0], state[1], state[2], sigma_bed, sigma_wall, state[3])


def _slider_share(iwc, stick_length, limit):
    """k/(k + iωc) of a Jenkins node (the stick spring k = T/δ_y in series with the slider's
    dashpot c): the slider's share of the node's slip rate, (lines, nodes) from ``iwc`` = iωc."""
    return 1.0 / (1.0 + iwc * stick_length[None] / limit[None])


def _harmonic_cap(c, cap):
    """c and ``cap`` combined as dashpots in series, 1/(1/c + 1/cap): c below the cap, at most the cap."""
    return c * cap / (c + cap)


def _sphere_displacement(sys, w, xq):
    """x of the spheres from the modes' x_q (lines, modes): g φᵀx_q/(k − ω²m + iωc)."""
    _, k, c = resting_contact(sys.sphere_mass, sys.sphere_stiffness, sys.sphere_alpha, sys.gravity)
    g = k[None] + 1j * w[:, None] * c[None]
    d = k[None] - w[:, None] ** 2 * sys.sphere_mass[None] + 1j * w[:, None] * c[None]
    return g * (xq @ sys.phi_spheres) / d


def linear_frf(sys: ModalSystem, freqs, force_rms=TEST_FORCE_RMS, band_hz=TEST_BAND_HZ, iterations=6,
               spectral=False):
    """Accelerance at the measurement points, (m/s²)/N, shape (points, lines).

    **Arguments:** ``freqs`` evenly spaced lines (Hz) covering the band where the response
    lives (they are also the quadrature of the slip-rate variance); ``force_rms`` N over
    0–``band_hz`` Hz (white); ``iterations`` of the shear linearisation's fixed point;
    ``spectral`` (static) solves the lines by eigen-expansion (``modal_response``).
    """
    return linear_responses(sys, freqs, force_rms, band_hz, iterations, spectral)[0]


def linear_responses(sys: ModalSystem, freqs, force_rms=TEST_FORCE_RMS, band_hz=TEST_BAND_HZ, iterations=6,
                     spectral=False):
    """``linear_frf``'s accelerance (points, lines) and the modal displacements per unit force
    x_q (lines, modes) it is made of, from one solve."""
    w, xq, *_ = modal_response(sys, freqs, force_rms, band_hz, iterations, spectral)
    return _accelerance(sys, w, xq), xq


def linear_dissipation(sys: ModalSystem, freqs, force_rms=TEST_FORCE_RMS, band_hz=TEST_BAND_HZ, iterations=6):
    """Mean power (W) dissipated by each mechanism under the random force of ``linear_frf``:
    ``{"structural", "shear", "impact"}`` (impact: the spheres' contact damping), from
    ∫ S_F v̄ᵀ C v df over the lines."""
    return linear_response(sys, freqs, force_rms, band_hz, iterations)[1]


def linear_response(sys: ModalSystem, freqs, force_rms=TEST_FORCE_RMS, band_hz=TEST_BAND_HZ, iterations=6):
    """``(linear_frf(...), linear_dissipation(...))`` from one solve of the lines."""
    w, xq, shear, psd = modal_response(sys, freqs, force_rms, band_hz, iterations)
    df = freqs[1] - freqs[0]
    if sys.granular:  # the dissipative parts of the bed's and the shear nodes' impedances
        nodes, lifted, coupling, _, _, loss = shear
        structural = jnp.diag(2.0 * sys.zeta * sys.omega)
        v = 1j * w[:, None] * (xq @ sys.phi_spheres)
        bed = psd * df * jnp.sum(jnp.real(bed_impedance(sys, w, lifted, coupling, loss)) * jnp.abs(v) ** 2)
        rate = (w[:, None] * xq) @ sys.psi_shear  # Re(g/(iω)) = Im(g)/ω per unit modal rate
        shear_power = psd * df * jnp.sum(jnp.imag(nodes) / w[:, None] * jnp.abs(rate) ** 2)
        return _accelerance(sys, w, xq), {"structural": _power(structural, w, xq, psd * df), "shear": shear_power,
                                          "impact": bed}
    x = jnp.concatenate([xq, _sphere_displacement(sys, w, xq)], axis=1)
    damping = matrices(sys)[2]
    if sys.stick_length is None:
        full_shear = jnp.zeros_like(damping).at[:sys.num_modes, :sys.num_modes].set(shear)
        shear_power = _power(full_shear, w, x, psd * df)
    else:  # the Maxwell nodes' dissipative part: Re(g/(iω)) = Im(g)/ω per unit modal rate
        rate = (w[:, None] * xq) @ sys.psi_shear
        shear_power = psd * df * jnp.sum(jnp.imag(shear) / jnp.where(w > 0, w, 1.0)[:, None] * jnp.abs(rate) ** 2)
    return _accelerance(sys, w, xq), _power_split(sys, w, x, shear_power, damping, psd * df)


def _accelerance(sys, w, xq):
    return -(w**2) * (xq @ sys.phi_measure).T


def _power(c, w, x, weight):
    """Mean power (W) of the damping matrix ``c`` over the lines: ``weight`` Σ_l v̄_lᵀ c v_l."""
    v = 1j * w[:, None] * x
    return weight * jnp.sum(jnp.real(jnp.einsum("li,ij,lj->l", jnp.conj(v), c, v)))


def _power_split(sys, w, x, shear_power, damping, weight):
    n = sys.num_modes
    structural = jnp.zeros_like(damping).at[:n, :n].set(jnp.diag(2.0 * sys.zeta * sys.omega))
    return {"structural": _power(structural, w, x, weight), "shear": shear_power,
            "impact": _power(damping - structural, w, x, weight)}
