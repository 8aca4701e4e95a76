"""Particles in the holes of the plate: its ``ModalSystem`` (paper Section 8).

The same model as the beam's (``simulate.modal_system``, docs/MODEL.md §7 and §11), on the
Rayleigh–Ritz modes of the *empty drilled* plate (``pdjax.structures.plate``):

* **Modes.** Three rigid-body modes first (translation and the two rotations, omega 0,
  ``ModalSystem.rigid_modes = 3``), then ``num_modes`` elastic modes, all mass-normalised
  with the empty drilled plate's mass. As on the beam, the particles are not smeared into
  the modes: their mass is carried by the equivalent spheres, which rest on their contacts
  and so load the modes as added mass below the contacts' resonance (smearing them in as
  well would count the particle mass twice).
* **Equivalent spheres** (``impact.equivalent_spheres``, the beam's model): ``spheres_per_hole``
  spheres per fully filled hole, proportionally fewer in a part-filled one
  (``sphere_counts``: every sphere stands for the same length of bed, so the absorbers'
  mass and frequency do not change with the arrangement), at the centres of equal parts of
  the fill extent on the hole's axis line; coupled through the plate's deflection w there.
* **Shear friction**: the strain along each hole's axis is the bending slope along it
  (w_x for holes along x, w_y for holes along y, ``plate.evaluate_slopes``) minus its mean
  over the fill, ψ_k = ∂_s φ_k − mean(∂_s φ_k), at ``shear_nodes`` Gauss points per hole.
* **Crossings.** An x-hole and a y-hole at the same depth share a Steinmetz volume where
  they cross; the particles there are counted once, half to each hole's spheres (exact
  z-integral of the two beds' overlap, ``crossing_volume``). Holes must therefore lie at
  the same depth (the paper's plate: all on the mid-plane, see ``plate.paper_plate``) or
  be at least a diameter apart in depth.

Arrangements (``arrangement_holes``): ``"full"``, every hole filled over its whole length;
``"partial"``, the three holes of each direction nearest the excitation point filled over
``partial_fraction`` of their length from the edge nearer the excitation point: 4/5 by
default, the fraction that holds the measured 402 g (the paper prints 3/5, which holds 302 g
and cannot hold 402 g at any packing of equal spheres; docs/MODEL.md §11).
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from pdjax._validate import PdjaxInputError, concrete, check_range
from pdjax.model.bands import mode_bands
from pdjax.bed.impact import CONTACT_SMOOTHING, damping_coefficient, equivalent_spheres
from pdjax.model.linear import matrices
from pdjax.model.response import linear_damping
from pdjax.bed.packing import (
    Hole,
    ParticleBed,
    check_bed_in_hole,
    fill_height,
    layer_spacing,
)
from pdjax.structures.plate import (
    RIGID_BODY_MODES,
    Plate,
    evaluate,
    evaluate_slopes,
    modes,
    stiffness_and_mass,
)
from pdjax.bed.pressure import GRAVITY
from pdjax.bed.shear import fill_quadrature, relative_slope, shear_force_per_length
from pdjax.bed.closure import closure_defaults
from pdjax.model.system import SLIP_RATE_SMOOTHING, ModalSystem

#: Default points of the paper's plate (Fig. 21(b) is missing; docs/MODEL.md §11), (x, y) in
#: m from the corner where the x- and y-holes start. The excitation lies in the quarter the
#: partial arrangement treats; it and measurement points #1–#4 are off the nodal lines of
#: the first eight elastic modes (for each repeated pair, the pair's summed modal constant
#: at point #k is at least 6 % of the largest in the plate).
EXCITATION_XY = (0.020, 0.050)
MEASUREMENT_XY = ((0.280, 0.045), (0.205, 0.280), (0.020, 0.255), (0.280, 0.255))
#: The paper shows points #2 and #4: their indices in ``MEASUREMENT_XY``.
POINT_2, POINT_4 = 1, 3
ARRANGEMENTS = ("full", "partial")
#: Partial arrangement: holes per direction and filled fraction of their length (Section 8).
#: The fraction is set by the measured mass, 402 g (4/5 gives 402.1 g); the printed 3/5
#: (``PARTIAL_FRACTION_PRINTED``, 301.9 g) contradicts it (docs/MODEL.md §11).
PARTIAL_HOLES = 3
PARTIAL_FRACTION = 0.8
PARTIAL_FRACTION_PRINTED = 0.6
#: Structural damping ratio of the empty drilled plate (not given in the paper): the order
#: of the empty drilled beam's Table 3 values (0.0006–0.003), an assumption.
PLATE_STRUCTURAL_DAMPING = 1e-3


def _in_plate(point, plate, name):
    point = np.asarray(point, dtype=float)
    if point.ndim == 0 or point.shape[-1] != 2:
        raise PdjaxInputError(f"{name} must be (x, y) pairs in m, got shape {point.shape}")
    check_range(point[..., 0], f"{name} x", 0.0, float(plate.length), unit="m")
    check_range(point[..., 1], f"{name} y", 0.0, float(plate.width), unit="m")
    return point


def arrangement_holes(plate: Plate, arrangement="full", excitation_xy=EXCITATION_XY,
                      partial_fraction=PARTIAL_FRACTION):
    """The filled holes of an ``arrangement`` of ``plate``'s holes (copies with fill extents).

    ``"full"``: every hole over its whole length. ``"partial"``: in each direction the
    ``PARTIAL_HOLES`` holes nearest ``excitation_xy``, over ``partial_fraction`` of their
    length from the plate edge nearer the excitation point. **Returns** ``(holes_x,
    holes_y)``, tuples of ``Hole``; unfilled holes are left out. **Raises** for an unknown
    arrangement, naming the allowed ones.
    """
    if arrangement not in ARRANGEMENTS:
        raise PdjaxInputError(f"arrangement = {arrangement!r} is not one of {', '.join(map(repr, ARRANGEMENTS))}")
    if arrangement == "full":
        return tuple(Hole(h.diameter, h.length, 0.0, None, h.offset, h.lateral) for h in plate.holes_x), tuple(
            Hole(h.diameter, h.length, 0.0, None, h.offset, h.lateral) for h in plate.holes_y)
    fraction = float(partial_fraction)
    check_range(fraction, "partial_fraction", 0.0, 1.0, lo_open=True)
    xe, ye = (float(v) for v in _in_plate(excitation_xy, plate, "excitation_xy"))
    out = []
    for holes, along_e, across_e, along, across in ((plate.holes_x, xe, ye, plate.length, plate.width),
                                                    (plate.holes_y, ye, xe, plate.width, plate.length)):
        along, across = float(along), float(across)
        distance = [abs(0.5 * across + float(h.lateral) - across_e) for h in holes]
        chosen = sorted(np.argsort(distance, kind="stable")[:PARTIAL_HOLES])
        filled = []
        for i in chosen:
            h = holes[i]
            extent = fraction * float(h.length)
            start = 0.0 if along_e <= 0.5 * along else float(h.length) - extent
            filled.append(Hole(h.diameter, h.length, start, start + extent, h.offset, h.lateral))
        out.append(tuple(filled))
    return tuple(out)


def _overlap(lo1, hi1, lo2, hi2):
    return jnp.maximum(jnp.minimum(hi1, hi2) - jnp.maximum(lo1, lo2), 0.0)


def crossing_volume(hole_x: Hole, hole_y: Hole, plate: Plate, packing, order=16, packing_y=None):
    """Volume shared by the particle beds of an x-hole and a y-hole crossing at the same depth, m³.

    With z the height from the common axis and r(z) = √(R² − z²), both beds fill
    −R ≤ z ≤ H − R (H the fill height at ``packing``; with a different ``packing_y`` in the
    y-hole, the overlap reaches the lower of the two fill heights, that of min(Θ_x, Θ_y));
    at height z the x-hole's cross section covers |x − x_c| ≤ r(z) of its fill extent and
    the y-hole's |y − y_c| ≤ r(z), so V = ∫ L_x(z) L_y(z) dz by Gauss–Legendre (exact, a
    polynomial, when the crossing lies inside both extents or is cut at its centre: 16R³/3
    at full packing). Differentiable in the fill extents and packings.
    """
    radius = jnp.minimum(hole_x.radius, hole_y.radius)
    if packing_y is not None:
        packing = jnp.minimum(packing, packing_y)
    height = fill_height(packing, radius)
    xi, wi = np.polynomial.legendre.leggauss(order)
    half = 0.5 * height
    z = -radius + half * (jnp.asarray(xi) + 1.0)
    r = jnp.sqrt(jnp.maximum(radius**2 - z**2, 0.0))
    xc = 0.5 * plate.length + hole_y.lateral  # along the x-hole
    yc = 0.5 * plate.width + hole_x.lateral  # along the y-hole
    lx = _overlap(xc - r, xc + r, hole_x.fill_start, hole_x.fill_end)
    ly = _overlap(yc - r, yc + r, hole_y.fill_start, hole_y.fill_end)
    return jnp.sum(half * jnp.asarray(wi) * lx * ly)


def _check_depths(holes_x, holes_y):
    for i, hx in enumerate(holes_x):
        for j, hy in enumerate(holes_y):
            d = concrete(hx.offset - hy.offset)
            r = concrete(hx.radius + hy.radius)
            if d is not None and r is not None and 0.0 < abs(float(d)) < float(r):
                raise PdjaxInputError(
                    f"holes x{i} and y{j} cross at different depths (offset difference {float(d):g} m): "
                    "plate_system needs crossing holes at the same depth or at least a diameter apart")


def bed_volumes(bed, holes_x, holes_y, plate: Plate):
    """Particle volume carried by each filled hole (x-holes first), m³: Θ π R² × fill
    length, less half of the bed volume it shares with each crossing hole.

    ``bed`` is one ``ParticleBed`` for every hole or a tuple of them, one per hole (x-holes
    first: per-hole packing ratios, as in ``pdjax.tasks.plate_design``). Differentiable in the
    fill extents and packings."""
    beds = _per_hole(bed, holes_x + holes_y)
    nx = len(holes_x)
    own = [b.packing * math.pi * h.radius**2 * h.fill_length for b, h in zip(beds, holes_x + holes_y)]
    shared_x = [0.0] * len(holes_x)
    shared_y = [0.0] * len(holes_y)
    for i, hx in enumerate(holes_x):
        for j, hy in enumerate(holes_y):
            # same depth, or (``_check_depths``) a diameter or more apart: no overlap
            apart = jnp.abs(hx.offset - hy.offset) >= hx.radius + hy.radius
            v = jnp.where(apart, 0.0, crossing_volume(hx, hy, plate, beds[i].packing,
                                                      packing_y=beds[nx + j].packing))
            shared_x[i] = shared_x[i] + 0.5 * v
            shared_y[j] = shared_y[j] + 0.5 * v
    return jnp.stack([o - s for o, s in zip(own, shared_x + shared_y)])


def _per_hole(bed, holes):
    """One bed per hole: ``bed`` itself if it is a tuple (checked against the hole count),
    else ``bed`` repeated."""
    if isinstance(bed, tuple):
        if len(bed) != len(holes):
            raise PdjaxInputError(f"{len(bed)} beds given for {len(holes)} holes (one per hole, x-holes first)")
        return bed
    return (bed,) * len(holes)


def plate_system(plate: Plate, bed: ParticleBed | None = None, arrangement="full", num_modes: int = 12,
                 zeta=None, excitation_xy=EXCITATION_XY, measurement_xy=MEASUREMENT_XY, spheres_per_hole: int = 5,
                 restitution=None, contact_modulus=None, pressure_scale=None, shear_nodes: int = 24,
                 slip_rate_smoothing=SLIP_RATE_SMOOTHING, contact_smoothing=CONTACT_SMOOTHING, gravity=GRAVITY,
                 partial_fraction=PARTIAL_FRACTION, calibrated=True):
    """Assemble the modal model of ``plate`` (empty holes) with ``bed`` in the holes of ``arrangement``.

    **Arguments:** ``plate`` with empty holes (``line_mass`` 0: the particles come from
    ``bed``; ``None``: empty plate); ``arrangement`` "full" or "partial"
    (``arrangement_holes``); ``num_modes`` elastic modes (static); ``zeta`` their structural
    damping ratios (default ``PLATE_STRUCTURAL_DAMPING``); ``excitation_xy`` (x, y) and
    ``measurement_xy`` ((x, y), ...) in m; ``spheres_per_hole`` (static) for a fully filled
    hole (``sphere_counts``); the bed's closure ``restitution``, ``contact_modulus`` (Pa)
    and ``pressure_scale``, defaulting as in ``modal_system`` (``closure_defaults``: the
    beam's calibration, or the physical values with ``calibrated=False``); ``shear_nodes``
    Gauss points per hole; smoothing of slip rate (m/s) and
    contact (m); ``partial_fraction`` of the partial arrangement. ``num_modes`` must not
    keep only one mode of a repeated pair (raises).
    **Returns** a ``ModalSystem`` with ``rigid_modes = 3``: ``simulate``, ``frf_damping``
    and ``linear_damping`` apply unchanged.
    """
    check_range(num_modes, "num_modes", 1.0, float(plate.basis_size**2 - RIGID_BODY_MODES - 1))
    excitation_xy = _in_plate(excitation_xy, plate, "excitation_xy")
    measurement_xy = _in_plate(np.atleast_2d(np.asarray(measurement_xy, dtype=float)), plate, "measurement_xy")
    lm = concrete(jnp.concatenate([plate.line_mass_x, plate.line_mass_y]))
    if lm is not None and np.any(lm != 0.0):
        raise PdjaxInputError("plate line_mass_x/line_mass_y must be 0 for plate_system: the particles enter "
                              "through bed and arrangement (as equivalent spheres)")
    holes_x, holes_y = arrangement_holes(plate, arrangement, excitation_xy, partial_fraction)
    excitation_xy, measurement_xy = jnp.asarray(excitation_xy), jnp.asarray(measurement_xy)
    zeta = PLATE_STRUCTURAL_DAMPING if zeta is None else zeta
    zeta = check_range(jnp.broadcast_to(jnp.asarray(zeta, jnp.float64), (num_modes,)), "zeta", 0.0, 1.0,
                       hi_open=True)
    restitution, contact_modulus, pressure_scale = closure_defaults(restitution, contact_modulus, pressure_scale,
                                                                    calibrated)
    pressure_scale = check_range(pressure_scale, "pressure_scale", 0.0)
    if bed is not None:
        _check_depths(holes_x, holes_y)
        for hole in holes_x + holes_y:
            check_bed_in_hole(bed, hole)
    share = 1.0 if arrangement == "full" else float(partial_fraction)  # concrete, also under jit
    counts = tuple(sphere_counts([share] * (len(holes_x) + len(holes_y)), spheres_per_hole))
    sys, next_hz = _assemble(plate, bed, holes_x, holes_y, num_modes, zeta, excitation_xy, measurement_xy,
                             counts, _traced(restitution), _traced(contact_modulus), pressure_scale, shear_nodes,
                             _traced(slip_rate_smoothing), _traced(contact_smoothing), _traced(gravity))
    last, following = concrete(sys.omega[-1] / (2.0 * math.pi)), concrete(next_hz)
    if last is not None and following is not None and following - last < 1e-6 * following:
        raise PdjaxInputError(f"num_modes = {num_modes} keeps one mode of a repeated pair ({float(last):.1f} Hz): "
                              f"the result would depend on an arbitrary basis of the pair; use {num_modes - 1} "
                              f"or {num_modes + 1}")
    return sys


def _traced(x):
    return None if x is None else jnp.asarray(x, jnp.float64)


def mode_coefficients(plate: Plate, num_modes):
    """Ritz coefficients of the 3 rigid-body modes and the first ``num_modes`` elastic modes.

    The rigid modes are the M-orthonormalised functions X_0Y_0, X_1Y_0, X_0Y_1 (exact zero
    curvature: no eigensolver noise); the elastic ones are ``plate.modes``' columns after the
    three (numerically) zero eigenvalues. **Returns** ``(frequencies_hz, coefficients)``,
    (3 + num_modes,) with zeros first and (N², 3 + num_modes), cᵀMc = I.
    """
    n = plate.basis_size
    f, c = modes(plate)
    _, mass = stiffness_and_mass(plate)
    select = jnp.eye(n * n)[:, jnp.array([0, n, 1])]
    lower = jnp.linalg.cholesky(select.T @ mass @ select)
    rigid = select @ jnp.linalg.inv(lower).T
    elastic = slice(RIGID_BODY_MODES, RIGID_BODY_MODES + num_modes)
    return (jnp.concatenate([jnp.zeros(RIGID_BODY_MODES), f[elastic]]),
            jnp.concatenate([rigid, c[:, elastic]], axis=1))


def sphere_counts(shares, spheres_per_hole):
    """Equivalent spheres in each hole (static ints) from the filled ``shares`` of their
    lengths (Python floats): ``spheres_per_hole`` for a fully filled hole, proportionally
    fewer (at least one) for a part-filled one, so every sphere stands for about the same
    length of bed in every arrangement."""
    return [max(1, round(spheres_per_hole * float(share))) for share in shares]


def _on_axis(plate, hole, s, along_x):
    """(x, y) of points at axial coordinates ``s`` on a hole's axis line."""
    if along_x:
        return s, jnp.full_like(s, 0.5 * plate.width + hole.lateral)
    return jnp.full_like(s, 0.5 * plate.length + hole.lateral), s


@eqx.filter_jit
def _assemble(plate, bed, holes_x, holes_y, num_modes, zeta, excitation_xy, measurement_xy, counts,
              restitution, contact_modulus, pressure_scale, shear_nodes, slip_rate_smoothing, contact_smoothing,
              gravity):
    """The numerical core of ``plate_system``, compiled once per shape."""
    f, coefficients = mode_coefficients(plate, num_modes + 1)  # one more: to check a pair is not split
    next_hz, f, coefficients = f[-1], f[:-1], coefficients[:, :-1]
    omega = 2.0 * math.pi * f
    zeta = jnp.concatenate([jnp.zeros(RIGID_BODY_MODES), zeta])

    def shapes(x, y):
        return evaluate(plate, coefficients, x, y)[0]

    phi_force = shapes(excitation_xy[0], excitation_xy[1])
    phi_measure = shapes(measurement_xy[:, 0], measurement_xy[:, 1])
    common = {"slip_rate_smoothing": jnp.asarray(slip_rate_smoothing, jnp.float64),
              "contact_smoothing": jnp.asarray(contact_smoothing, jnp.float64),
              "gravity": jnp.asarray(gravity, jnp.float64), "rigid_modes": RIGID_BODY_MODES}
    holes = [(h, True) for h in holes_x] + [(h, False) for h in holes_y]
    if bed is None or not holes:
        empty = jnp.zeros((num_modes + RIGID_BODY_MODES, 0))
        z = jnp.zeros(0)
        return ModalSystem(omega, zeta, phi_force, phi_measure, empty, empty, z, z, sphere_mass=z, sphere_gap=z,
                           sphere_stiffness=z, sphere_alpha=z, **common), next_hz
    volumes = bed_volumes(bed, holes_x, holes_y, plate)
    if len(set(counts)) != 1:  # every filled hole of an arrangement has the same share
        raise PdjaxInputError(f"sphere counts {counts} differ between holes")
    parts = particle_terms(plate, coefficients, bed, jnp.full(len(holes), bed.packing), tuple(h for h, _ in holes),
                           tuple(a for _, a in holes), volumes, counts[0], restitution, contact_modulus,
                           pressure_scale, shear_nodes, contact_smoothing, gravity)
    return ModalSystem(omega, zeta, phi_force, phi_measure, **parts, **common), next_hz


def particle_terms(plate, coefficients, bed, packing, holes, along_x, volumes, count, restitution, contact_modulus,
                   pressure_scale, shear_nodes, contact_smoothing, gravity):
    """The particles' arrays of a plate ``ModalSystem`` (traceable in every array argument).

    **Arguments:** ``coefficients`` (N², modes) Ritz coefficients of the modes; ``bed`` the
    powder (one ``ParticleBed``), ``packing`` (holes,) its packing ratio Θ in each hole;
    ``holes`` a tuple of ``Hole``, one per filled hole, or one ``Hole`` with (holes,) leaves;
    ``along_x`` one bool per hole (its axis along x, else y); ``volumes`` (holes,) particle
    volume each hole's spheres carry (m³, ``bed_volumes``); ``count`` equivalent spheres per
    hole (static int, the same in every hole); the closure and model settings as
    ``plate_system``. The holes are mapped over (``vmap``: one compiled hole, not one per
    hole). **Returns** a dict of ``ModalSystem`` fields: ``phi_spheres``, ``psi_shear``,
    ``shear_weight``, ``layer_spacing``, ``sphere_mass``, ``sphere_gap``,
    ``sphere_stiffness``, ``sphere_alpha`` (spheres and shear nodes hole by hole).
    """

    def stack(items):
        return jax.tree.map(lambda *x: jnp.stack([jnp.asarray(v) for v in x]), *items)

    def on_axis(hole, s, ax):
        across_x = 0.5 * plate.length + hole.lateral  # a y-hole's x
        across_y = 0.5 * plate.width + hole.lateral  # an x-hole's y
        return jnp.where(ax, s, across_x), jnp.where(ax, across_y, s)

    def one(theta, hole, ax, volume):
        bed_ = eqx.tree_at(lambda b: b.packing, bed, theta)
        s = layer_spacing(bed_.filling_ratio, 0.5 * bed_.diameter)
        nodes, w = fill_quadrature(hole, shear_nodes)
        wx, wy = evaluate_slopes(plate, coefficients, *on_axis(hole, nodes, ax))
        psi = relative_slope(jnp.where(ax, wx, wy), w)
        t = pressure_scale * shear_force_per_length(bed_, hole, gravity)
        sp = equivalent_spheres(bed_, hole, plate.material, count, restitution, contact_modulus, contact_smoothing)
        phi = evaluate(plate, coefficients, *on_axis(hole, sp.positions, ax))[0]
        return (psi, w * s * t, jnp.full_like(w, s), phi, bed_.bulk_density * volume / count, sp.gap, sp.stiffness,
                sp.restitution)

    holes = holes if isinstance(holes, Hole) else stack(holes)
    psi, weight, spacing, phi, mass, gap, stiffness, restitution = jax.vmap(one)(
        jnp.asarray(packing, jnp.float64), holes, jnp.asarray(along_x), jnp.asarray(volumes))

    def by_hole(a):  # (holes, modes, k) -> (modes, holes * k), hole by hole
        return jnp.moveaxis(a, 0, 1).reshape(a.shape[1], -1)

    def rep(a):
        return jnp.repeat(a, count)

    return {"phi_spheres": by_hole(phi), "psi_shear": by_hole(psi), "shear_weight": weight.reshape(-1),
            "layer_spacing": spacing.reshape(-1), "sphere_mass": rep(mass), "sphere_gap": rep(gap),
            "sphere_stiffness": rep(stiffness), "sphere_alpha": jax.vmap(damping_coefficient)(rep(restitution))}


def particle_mass(sys: ModalSystem):
    """Total particle mass carried by a system's equivalent spheres, kg."""
    return jnp.sum(sys.sphere_mass)


def resonances(sys: ModalSystem, modes=8):
    """Undamped natural frequencies of the coupled plate–sphere system that track the first
    ``modes`` elastic modes, Hz (concrete; for placing the search bands).

    The coupled system's mass and stiffness are those of the linearised route (spheres on
    their gravity-preloaded contacts). Each elastic mode k is assigned the coupled mode with
    the largest share of its kinetic energy in modal coordinate k: the spheres shift the
    resonances (added mass, absorber coupling) by more than the half-spacing of the empty
    plate's close modes, so bands from the empty plate's frequencies would miss them.
    """
    mass, stiffness, _ = (np.asarray(a) for a in matrices(sys))
    scale = 1.0 / np.sqrt(np.diag(mass))  # the mass matrix is diagonal
    w2, v = np.linalg.eigh(stiffness * scale[:, None] * scale[None, :])
    r = sys.rigid_modes
    pick = np.argmax(v[r:r + modes] ** 2, axis=1)
    return np.sqrt(np.maximum(w2[pick], 0.0)) / (2.0 * math.pi)


_linear_damping = eqx.filter_jit(linear_damping)


def plate_damping(sys: ModalSystem, modes=8, measurement=POINT_2, resolution_hz=0.5, merge=0.01, **kwargs):
    """Frequencies (Hz) and damping ratios of the first ``modes`` elastic modes of a plate
    system, by ``linear.linear_damping`` (half-power fit of the linearised FRF at
    measurement point index ``measurement``, default #2) in bands around ``resonances``.

    Resonances within a relative ``merge`` of each other (the square plate's pairs, split
    slightly by a partial fill) share one band: both members report the same peak. A band
    without a resonance of its own (the fit's peak outside it, or ζ ≥ 1: a curve rising into
    a neighbour's hump) gives NaN (``frf.half_power_fit``). ``kwargs`` go to ``linear_frf``
    (``force_rms``, ``band_hz``, ``iterations``).
    """
    lo, hi = mode_bands(resonances(sys, modes), merge)
    return _linear_damping(sys, modes, resolution_hz, measurement, bands=(tuple(map(float, lo)), tuple(map(float, hi))),
                           **kwargs)
