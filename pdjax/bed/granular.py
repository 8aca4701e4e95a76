"""The bed as a granular continuum, seated or lifted (docs/MODEL.md §18).

Per unit length of a filled hole whose wall moves vertically:

* **Seated (acoustic).** The bed is a set of vertical granular columns, one at each lateral
  position x of the filled circular segment, of height h(x) from the hole's bottom to the
  free surface (or to the hole's top, which carries no preload; ``columns``). A column
  driven at its base with a free top has the dynamic effective mass m tan(kh)/(kh),
  k = ω/c (1 − i/(2Q)) (``seated_mass``). c is Hertz–Mindlin effective-medium theory
  (``effective_medium_speed``) at the particles' real modulus and the pressure of the
  column's mid-height — gravity's plus the bed's cohesive stress — times one ``softness``
  factor (``column_speeds``). Each column stands on its particle–wall Hertz contacts, a
  spring in series (``wall_layer_stiffness``). The loss 1/Q grows with the bed's own RMS
  acceleration (Mindlin micro-slip, ``seated_loss``): a bed at rest is nearly elastic.
* **Lifted.** The bed leaves the wall when its contact force would turn tensile: under
  Gaussian random motion, when its acceleration (σ_bed RMS) passes −a_lift, a fraction
  χ = ½ erfc(a_lift/(√2 σ_bed)) of the time (``lifted_fraction``), a_lift = g raised by the
  bed's tensile strength (``lift_threshold``, ``cohesive_stress``). The flights end in
  inelastic impacts: a momentum sink whose mean force opposes the wall's velocity relative
  to the bed like a Coulomb force κ m g (κ from the DEM reference, ``LIFT_COEFFICIENT``).
  Linearised on the RMS relative velocity it is a dashpot c = √(2/π) κ m g/σ_rel
  (``lifted_coupling``) behind which the bed's mass sits (``maxwell_impedance``): it
  follows motion slower than c/m and damps faster motion.

The force per unit wall velocity of a bed element of mass m is then
(1 − χ) iωm M(ω)/m + χ Z_lift(ω) (``pdjax.model.linear.bed_impedance``).
"""

import math

import jax
import jax.numpy as jnp
import numpy as np

from pdjax._smooth import safe_pow
from pdjax.bed.impact import effective_modulus
from pdjax.bed.material import Material
from pdjax.bed.packing import ParticleBed, fill_height
from pdjax.bed.pressure import GRAVITY

#: Coordination number of a random loose packing at low confinement (Mavko, Mukerji &
#: Dvorkin, The Rock Physics Handbook, §5.4: Z ≈ 6 near random close packing at vanishing
#: pressure); the wave speed scales as Z^{1/3}, so ±1 in Z is ±6 % in c.
COORDINATION = 6.0

#: κ: mean momentum-sink force of a lifted bed over its weight, fitted to the DEM reference
#: at Γ ≥ 3 (``pdjax/data/dem_segment.json``; docs/MODEL.md §18): the geometric mean 2.3 (spread ×÷1.36
#: ±0.3 over sizes 0.3–0.5 mm, Θ 0.5–1, 1.8–4.4 kHz and Γ 3–30. Not fitted to Table 4.
LIFT_COEFFICIENT = 2.3

#: Gauss–Legendre nodes across the segment's half-width (x = R sin θ, θ ∈ [0, π/2]).
COLUMN_NODES = 12


def effective_medium_moduli(material: Material, filling_ratio, pressure, coordination=COORDINATION):
    """Bulk and shear moduli (Pa) of a random packing by Hertz–Mindlin effective-medium theory
    (``effective_medium_speed``)."""
    nu = material.poisson_ratio
    shear = material.youngs_modulus / (2.0 * (1.0 + nu))
    base = (coordination * filling_ratio * shear) ** 2 / (math.pi**2 * (1.0 - nu) ** 2)
    cube = safe_pow(base * pressure, 1.0 / 3.0)
    return cube / 18.0 ** (1.0 / 3.0), (5.0 - 4.0 * nu) / (5.0 * (2.0 - nu)) * cube * 1.5 ** (1.0 / 3.0)


def effective_medium_speed(material: Material, filling_ratio, pressure, coordination=COORDINATION):
    """Compressional (P-wave) speed of a random packing of ``material`` spheres at solid
    fraction ``filling_ratio`` ψ under confining ``pressure`` (Pa), by Hertz–Mindlin
    effective-medium theory (no-slip Walton/Digby; Rock Physics Handbook §5.4):

        K = [Z²ψ²G²P / (18π²(1 − ν)²)]^{1/3},
        G_e = (5 − 4ν)/(5(2 − ν)) · [3Z²ψ²G²P / (2π²(1 − ν)²)]^{1/3},
        c = √((K + 4G_e/3)/(ψρ)),

    G and ν the grains' shear modulus and Poisson ratio. Size-independent; c ∝ P^{1/6}. m/s.
    """
    bulk, shear = effective_medium_moduli(material, filling_ratio, pressure, coordination)
    return jnp.sqrt((bulk + 4.0 / 3.0 * shear) / (filling_ratio * material.density))


def columns(fill_height, radius, nodes=COLUMN_NODES):
    """The bed's vertical columns across a horizontal hole of ``radius`` filled to
    ``fill_height`` (m): heights h (m) at ``nodes`` lateral positions x = R sin θ_i and
    their mass fractions (summing to 1), each shape (nodes,).

    h(x) = min(H, y_top(x)) − y_bottom(x), zero outside the bed; the area
    2∫ h R cos θ dθ is the segment's (``packing.segment_fraction``) to the quadrature's
    accuracy (a kinked integrand: ~1e-3 with 12 nodes). Nodes are fixed, so the result is a
    continuous function of H with a finite derivative everywhere (Θ → 1 included).
    """
    t, w = np.polynomial.legendre.leggauss(nodes)
    theta = jnp.asarray(0.25 * math.pi * (t + 1.0))
    weight = jnp.asarray(0.25 * math.pi * w)
    half = radius * jnp.cos(theta)  # half the hole's vertical extent at x
    bottom, top = radius - half, radius + half
    height = jnp.maximum(jnp.minimum(fill_height, top) - bottom, 0.0)
    area = height * half * weight  # h dx with dx = R cos θ dθ
    return height, area / jnp.sum(area)


def column_speeds(bed: ParticleBed, heights, softness, cohesion=0.0, gravity=GRAVITY):
    """Wave speed (m/s) of each column of ``heights`` (m): ``softness`` × the effective-medium
    speed at the pressure of its mid-height, gravity's ψρ g h/2 plus the bed's cohesive stress
    (``cohesive_stress`` of ``cohesion``, Pa at 0.1 mm), which holds the grains together as a
    confining pressure would."""
    pressure = bed.bulk_density * gravity * 0.5 * heights + cohesive_stress(bed.diameter, cohesion)
    return softness * effective_medium_speed(bed.material, bed.filling_ratio, pressure)


def seated_mass(w, heights, fractions, speeds, loss, base=None):
    """Dynamic effective mass of seated columns per unit of their static mass,
    Σ_i f_i S_i, S_i = tan(k_i h_i)/(k_i h_i), k_i = ω/c_i (1 − i/(2Q)), at angular
    frequencies ``w`` (rad/s; any shape, the columns on a trailing axis of ``heights``,
    ``fractions``, ``speeds``); ``loss`` Q. With ``base`` β_i (1/s²: the stiffness per unit
    column mass of the contact layer the column stands on, ``wall_layer_stiffness``) each
    column sits on that spring: S_i β_i/(β_i − ω² S_i). Complex: 1 at ω → 0, Im ≤ 0
    (passive), resonant where kh = π/2, 3π/2, … (the columns' quarter-wave modes) and, on a
    soft base, where the column's mass bounces on it. ``column_phases`` then
    ``seated_mass_at``: a caller at many losses on fixed lines computes the phases once."""
    w = jnp.asarray(w)[..., None]
    return seated_mass_at(w, column_phases(w, heights, speeds), fractions, loss, base)


def column_phases(w, heights, speeds):
    """The columns' undamped phases φ = ωh/c (0 for an empty column) with sin 2φ and cos 2φ,
    at ``w`` (rad/s) broadcast against ``heights`` (m) and ``speeds`` (m/s): what
    ``seated_mass_at`` needs of the lines, whatever the loss."""
    moving = heights > 0
    phase = w * jnp.where(moving, heights / jnp.where(moving, speeds, 1.0), 0.0)
    return phase, jnp.sin(2.0 * phase), jnp.cos(2.0 * phase)


def seated_mass_at(w, phases, fractions, loss, base=None):
    """``seated_mass`` at ``w`` (rad/s, broadcast against the columns) from its
    ``column_phases``: with z = φ(1 − iε), ε = 1/(2Q), y = φε,
    tan z = (sin 2φ sech 2y − i tanh 2y)/(cos 2φ sech 2y + 1) (bounded for every y; a pole
    only at y = 0, cos 2φ = −1) and 1/z = (1 + iε)/(φ(1 + ε²)), in real arithmetic: an exp
    and an expm1 per column and line instead of a complex tangent and complex divisions (equal
    to ~1e-15, to 1e-10 beside a lossless pole where both are ill-conditioned; ~2× faster)."""
    phase, sin2, cos2 = phases
    eps = 0.5 / loss
    y = phase * eps
    e2 = jnp.exp(-2.0 * y)
    m4 = -jnp.expm1(-4.0 * y)  # 1 − e^{−4y}, exact at small y
    sech, tanh = 2.0 * e2 / (2.0 - m4), m4 / (2.0 - m4)  # of 2y
    live = phase > 0  # an empty column, or ω = 0: S = 1
    scale = 1.0 / (jnp.where(live, phase, 1.0) * (1.0 + eps**2) * (cos2 * sech + 1.0))
    real = jnp.where(live, (sin2 * sech + eps * tanh) * scale, 1.0)
    imag = jnp.where(live, (eps * sin2 * sech - tanh) * scale, 0.0)
    if base is not None:  # S β/(β − ω²S) = S β (β − ω²S̄)/|β − ω²S|²
        w2 = w**2
        den_r, den_i = base - w2 * real, -w2 * imag
        gain = base / (den_r**2 + den_i**2)
        real, imag = gain * (real * den_r + imag * den_i), gain * (imag * den_r - real * den_i)
    return jnp.sum(fractions * real, axis=-1) + 1j * jnp.sum(fractions * imag, axis=-1)


def wall_layer_stiffness(bed: ParticleBed, wall: Material, heights, cohesion, wall_softness, gravity=GRAVITY):
    """Stiffness per unit column mass (1/s²) of the particle–wall contacts each column of
    ``heights`` (m) stands on: n = ψ/(πd²/4) contacts per m² of wall, each a Hertz contact
    of tangent stiffness (6E*²Rf)^{1/3} (R = d/2) at its share f = (ψρ g h + σ_t)/n of the
    column's weight and cohesion, E* the particle–wall modulus (``impact.effective_modulus``)
    × ``wall_softness``; over the column's mass per area ψρh. ∝ 1/(d h)·h^{1/3}: finer beds
    stand on stiffer layers (more contacts per area, each less loaded)."""
    per_area = bed.filling_ratio / (0.25 * math.pi * bed.diameter**2)
    load = (bed.bulk_density * gravity * heights + cohesive_stress(bed.diameter, cohesion)) / per_area
    modulus = wall_softness * effective_modulus(bed.material, wall)
    contact = safe_pow(6.0 * modulus**2 * 0.5 * bed.diameter * load, 1.0 / 3.0)
    return per_area * contact / (bed.bulk_density * jnp.maximum(heights, 1e-12))


#: λ = δ_y/s, the slip below which the layers' contacts stick, over the layer spacing: Mindlin's
#: full-slip displacement 3(2 − ν)μN/(8Ga) of a WC–WC contact (a the Hertz radius) at the
#: load N ≈ P d²/ψ of a layer under the gravity pressure P ≈ 150 Pa of a 3 mm bed's mid-depth:
#: 4e-11 m at 0.1 mm, 3e-10 m at 0.5 mm, 5e-7 and 6e-7 of s (docs/MODEL.md §18).
STICK_RATIO = 5e-7

#: Loss factor 1/Q of a seated bed at vanishing amplitude: sound in a packing's grains and
#: through its stuck contacts (Q ≈ 50).
SMALL_STRAIN_LOSS = 0.02


def seated_loss(sigma_acceleration, micro_slip, gravity=GRAVITY):
    """Quality factor Q of a seated bed whose RMS acceleration is ``sigma_acceleration`` (m/s²):
    1/Q = ``SMALL_STRAIN_LOSS`` + 2 tanh(η Γ/2), Γ = σ/g. The contacts micro-slip (Mindlin):
    their loss per cycle over the energy stored grows in proportion to the tangential load
    over its limit μN, i.e. to the bed's acceleration over g, with coefficient η =
    ``micro_slip``; the tanh caps the loss at a critically damped column (1/Q = 2). A bed at
    rest is nearly elastic (it locks); a bed shaken near g is as lossy as a granular flow."""
    gamma = sigma_acceleration / gravity
    return 1.0 / (SMALL_STRAIN_LOSS + 2.0 * jnp.tanh(0.5 * micro_slip * gamma))


def seated_modes(heights, fractions, speeds, count=1):
    """The seated columns as parallel oscillators (the modal expansion of tan(z)/z =
    Σ_n 8/((2n−1)²π²) · 1/(1 − (z/z_n)²), z_n = (2n − 1)π/2): for each of the first
    ``count`` quarter-wave modes, the mass fraction and angular frequency (rad/s) of
    every column, shape (count, columns). The fractions of all modes sum to 1 as count → ∞."""
    n = jnp.arange(1, count + 1, dtype=jnp.float64)[:, None]
    mass = 8.0 / ((2.0 * n - 1.0) ** 2 * math.pi**2) * fractions[None]
    omega = (2.0 * n - 1.0) * math.pi / 2.0 * speeds[None] / jnp.where(heights > 0, heights, 1.0)[None]
    return mass, omega


def lifted_fraction(sigma_acceleration, threshold=GRAVITY):
    """χ = P(a < −a_lift) for a zero-mean Gaussian wall acceleration of RMS
    ``sigma_acceleration`` (m/s²) and a lift-off ``threshold`` a_lift (m/s², default g):
    ½ erfc(a_lift/(√2 σ_a)). 0 at σ_a → 0 with a zero derivative."""
    s = jnp.maximum(sigma_acceleration, 1e-30)
    return 0.5 * jax.scipy.special.erfc(threshold / (math.sqrt(2.0) * s))


def harmonic_lift_dissipation(mass, gamma, frequency, lift=LIFT_COEFFICIENT, gravity=GRAVITY):
    """Energy (J per cycle) the lifted-bed sink takes from a wall vibrated harmonically at
    peak acceleration Γg and ``frequency`` (Hz): the Coulomb-like force κ χ_h m g over the
    cycle's travel 4A, A = Γg/ω², with χ_h = acos(1/Γ)/π the fraction of the cycle with
    a < −g (0 for Γ ≤ 1). The DEM reference's case (``LIFT_COEFFICIENT``)."""
    gamma = jnp.asarray(gamma, jnp.float64)
    chi = jnp.arccos(jnp.clip(1.0 / jnp.maximum(gamma, 1.0), -1.0, 1.0)) / math.pi
    amplitude = gamma * gravity / (2.0 * math.pi * frequency) ** 2
    return 4.0 * lift * chi * mass * gravity * amplitude



#: Particle size at which ``GranularClosure.cohesion`` is quoted, m.
COHESION_REFERENCE_DIAMETER = 0.1e-3


def cohesive_stress(diameter, cohesion):
    """Tensile strength (Pa) of a bed of particle ``diameter`` (m) whose strength at 0.1 mm is
    ``cohesion`` (Pa). Rumpf's estimate σ_t ≈ (ψ/(1 − ψ)) F_c/d² with a contact force F_c ∝ d
    (van der Waals or liquid bridge, both ∝ particle radius) gives σ_t ∝ 1/d."""
    return cohesion * COHESION_REFERENCE_DIAMETER / diameter


def lift_threshold(bed: ParticleBed, fill_height, cohesion, gravity=GRAVITY):
    """Downward wall acceleration (m/s²) beyond which the bed leaves the wall: g plus its
    tensile strength over its weight per area, g + σ_t/(ψρ H) (``cohesive_stress``)."""
    return gravity + cohesive_stress(bed.diameter, cohesion) / (bed.bulk_density * fill_height)


def stuck_bed_slip(bed: ParticleBed, fill_height, area, shear_per_length, spacing, softness, cohesion,
                   gravity=GRAVITY):
    """Slip (m) the layers take elastically before their shear force reaches its Coulomb limit,
    beyond the contacts' own Mindlin stick: the stuck bed itself shears. Its interfaces (≈ area/s²
    of chord per unit length) carry the limit ``shear_per_length`` T (N/m) through the bed's
    shear modulus G (``effective_medium_moduli`` × softness², at the mid-depth pressure plus the
    cohesive stress): T s²/(G · area), ``area`` the filled cross-section (m²), ``spacing`` s (m)."""
    pressure = bed.bulk_density * gravity * 0.5 * fill_height + cohesive_stress(bed.diameter, cohesion)
    shear = softness**2 * effective_medium_moduli(bed.material, bed.filling_ratio, pressure)[1]
    return shear_per_length * spacing**2 / (shear * area)


def maxwell_impedance(w, mass, coupling):
    """Impedance (force per wall velocity, N·s/m) of a ``mass`` (kg) coupled to the wall only
    through a dashpot ``coupling`` (N·s/m), at ``w`` (rad/s): iωm c/(c + iωm) — a mass at
    ω ≪ c/m, a dashpot at ω ≫ c/m. The lifted bed: it follows slow motion, and meets fast
    motion only through its impacts."""
    iwm = 1j * w * mass
    return iwm * coupling / (coupling + iwm)


def lifted_coupling(mass, sigma_relative_velocity, lift=LIFT_COEFFICIENT, gravity=GRAVITY):
    """Dashpot (N·s/m) of the lifted bed's impacts: the Gaussian linearisation √(2/π) F/σ of the
    Coulomb-like momentum sink F = κ m g, on the RMS velocity ``sigma_relative_velocity`` (m/s)
    of the wall relative to the bed."""
    return math.sqrt(2.0 / math.pi) * lift * mass * gravity / jnp.maximum(sigma_relative_velocity, 1e-30)


# ---------------------------------------------------------------------- the time-domain bed

#: Time constant (s) of the running mean square of a bed element's acceleration from which the
#: time-domain route sets its micro-slip loss (``seated_loss``): 16 periods of the paper's first
#: bending mode, so the estimate of a 6.4 kHz-wide response scatters by ~5 %.
LOSS_WINDOW_S = 0.05


def seated_compliance(heights, fractions, speeds, base):
    """J (s²), the low-frequency term of the seated bed's dynamic mass, M(ω)/m = 1 + ω²J + O(ω⁴):
    Σ_i f_i (h_i²/(3c_i²) + 1/β_i) over the columns (``seated_mass``; tan z/z = 1 + z²/3 + …).
    The time-domain bed is one mass on a contact of this compliance: resonant at ω_s = 1/√J,
    the columns' mass-weighted first resonance."""
    quarter = jnp.where(heights > 0, heights / jnp.where(heights > 0, speeds, 1.0), 0.0) ** 2 / 3.0
    return jnp.sum(fractions * (quarter + 1.0 / base), axis=-1)


def seated_contact(mass, compliance, load):
    """Hertz constant K (N/m^{3/2}) of the contact δ ↦ Kδ^{3/2} of a bed element of ``mass`` (kg)
    whose tangent stiffness at its static ``load`` F₀ (N: weight and cohesion) is m/J
    (``seated_compliance``): 1.5 K δ₀^{1/2} = m/J with δ₀ = (F₀/K)^{2/3}, so
    K = (m/(1.5 J F₀^{1/3}))^{3/2}. Hertz's F^{1/3} stiffening is the effective medium's: its
    modulus grows as the pressure^{1/3}."""
    return (mass / (1.5 * compliance * safe_pow(load, 1.0 / 3.0))) ** 1.5


def seated_damping(mass, stiffness, loss):
    """Tsuji coefficient c = α√(mK) (N·s/m^{5/4}) of the seated contact (``seated_contact``) whose
    damping ratio at rest is 1/(2Q) for the quality factor ``loss`` Q: the linearised contact's
    ratio is α/(2√1.5), so α = √1.5/Q. Its landings after a flight are as inelastic as the seated
    bed is lossy."""
    return math.sqrt(1.5) / loss * jnp.sqrt(mass * stiffness)


def harmonic_response(bed: ParticleBed, wall: Material, radius, mass, gamma, frequency, softness=1.0,
                      wall_softness=1.0, cohesion=0.0, micro_slip=1.0, lift=LIFT_COEFFICIENT, gravity=GRAVITY,
                      passes=50):
    """The closure's bed of ``mass`` (kg) in a horizontal hole of ``radius`` (m), its wall moved
    harmonically at peak acceleration Γg (``gamma``) and ``frequency`` (Hz), as the DEM reference
    drives it: **returns** ``(energy, in_phase_mass, ratio)``, the energy dissipated per cycle
    (J), the in-phase effective mass (kg) and M(ω)/m of the seated columns (complex).

    Seated for the part 1 − χ_h of the cycle (χ_h = acos(1/Γ)/π): the columns of
    ``seated_mass`` (wave speed × ``softness``, wall contacts × ``wall_softness``) dissipate
    −π m Im S (ωA)² at the loss Q of ``seated_loss`` at their own RMS acceleration Γg|S|/√2
    (``passes`` of a fixed point) and carry the in-phase mass m Re S; lifted, the momentum sink
    ``harmonic_lift_dissipation`` and no in-phase mass."""
    w = 2.0 * math.pi * frequency
    top = fill_height(bed.packing, radius)
    heights, fractions = columns(top, radius)
    speeds = column_speeds(bed, heights, softness, cohesion, gravity)
    base = wall_layer_stiffness(bed, wall, heights, cohesion, wall_softness, gravity)

    phases = column_phases(w, heights, speeds)  # once, for all passes

    def ratio(loss):
        return seated_mass_at(w, phases, fractions, loss, base)

    loss = seated_loss(0.0, micro_slip, gravity)
    for _ in range(passes):
        loss = seated_loss(gamma * gravity * jnp.abs(ratio(loss)) / math.sqrt(2.0), micro_slip, gravity)
    s = ratio(loss)
    chi = jnp.arccos(1.0 / jnp.maximum(gamma, 1.0)) / math.pi
    amplitude = gamma * gravity / w**2
    seated = -math.pi * mass * jnp.imag(s) * (w * amplitude) ** 2
    return ((1.0 - chi) * seated + harmonic_lift_dissipation(mass, gamma, frequency, lift, gravity),
            (1.0 - chi) * mass * jnp.real(s), s)
