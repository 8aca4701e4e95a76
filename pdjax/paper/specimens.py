"""The paper's test specimens and test set-ups (Sections 7 and 8).

* The **beam**: steel 500 × 50 × 15 mm with three 6 mm through-holes, its modulus
  calibrated to the measured solid-beam frequencies, its structural damping the empty
  drilled beam's (Table 3); test points ``BEAM_SETUP``.
* The **plate**: steel 300 × 300 × 13 mm with four 6 mm holes each way; test points
  ``PLATE_SETUP``; the two arrangements of particles (``arrangement``): ``"full"``, every
  hole filled over its whole length, and ``"partial"``, the three holes of each direction
  nearest the excitation point filled over ``PARTIAL_FRACTION`` of their length from the
  edge nearer the excitation point: 4/5 by default, the fraction that holds the measured
  402 g (the paper prints 3/5, which holds 302 g and cannot hold 402 g at any packing of
  equal spheres; docs/MODEL.md §11).
"""

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from pdjax._validate import PdjaxInputError, check_range
from pdjax.bed.material import STEEL
from pdjax.bed.packing import Hole
from pdjax.model.system import modal_system
from pdjax.paper.tables import load
from pdjax.structures.base import TestSetup
from pdjax.structures.beam import Beam, Section, calibrated_modulus_scale
from pdjax.structures.plate import Plate

_DATA = load()
#: The paper's measured natural frequencies of the solid (undrilled) beam, Hz (Section 7.2).
SOLID_BEAM_FREQUENCIES_HZ = tuple(_DATA["solid_beam_frequencies_hz"]["values"])
#: Damping ratios of the empty drilled beam, modes 1–5 (Table 3, first row).
EMPTY_BEAM_DAMPING = tuple(_DATA["table3_damping"]["without_particles"])
#: Points of the paper's beam (Fig. 14 is missing; docs/MODEL.md): excitation 10 mm from
#: one end, measurement points #1–#3, all off the nodes of modes 1–5 (m along the beam).
BEAM_SETUP = TestSetup(jnp.asarray(0.01), jnp.asarray((0.49, 0.37, 0.13)))
#: Points of the paper's plate (Fig. 21(b) is missing; docs/MODEL.md §11), (x, y) in m from
#: the corner where the x- and y-holes start. The excitation lies in the quarter the partial
#: arrangement treats; it and measurement points #1–#4 are off the nodal lines of the first
#: eight elastic modes (for each repeated pair, the pair's summed modal constant at point #k
#: is at least 6 % of the largest in the plate).
PLATE_SETUP = TestSetup(jnp.asarray((0.020, 0.050)),
                        jnp.asarray(((0.280, 0.045), (0.205, 0.280), (0.020, 0.255), (0.280, 0.255))))
#: The paper shows the plate's points #2 and #4: their indices in ``PLATE_SETUP.measurement``.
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


def paper_beam(modulus_scale=None, hole_offset=0.0, hole_spacing=12.5e-3, theory="euler-bernoulli"):
    """The paper's test beam: steel 500 × 50 × 15 mm with three 6 mm through-holes.

    The hole layout (Fig. 12, missing) is assumed: axes on the mid-plane (``hole_offset``
    = 0) at lateral positions −12.5, 0, +12.5 mm. Default ``modulus_scale`` is calibrated
    to the measured solid-beam frequencies (modes 1–5). Drilled mass is 2.594 kg as measured.
    Structural damping: Table 3's empty drilled beam (modes 1–5; the fifth value above).
    ``theory="timoshenko"``: the Timoshenko beam at the nominal modulus unless
    ``modulus_scale`` is given, within 0.11 % of the solid finite-element model of the drilled
    beam (``validation/fe``); the paper's listed frequencies follow Euler–Bernoulli's mode
    ratios instead, which is why the calibrated predictions keep that theory (docs/MODEL.md §6).
    """
    length, width, height = 0.5, 0.05, 0.015
    holes = tuple(Hole(6e-3, length, offset=hole_offset, lateral=k * hole_spacing) for k in (-1, 0, 1))
    section = Section(width, height, holes)
    if modulus_scale is None and theory == "timoshenko":
        modulus_scale = 1.0
    if modulus_scale is None:
        modulus_scale = calibrated_modulus_scale(Beam(length, section, STEEL), SOLID_BEAM_FREQUENCIES_HZ[:5],
                                                 Section(width, height))
    return Beam(length, section, STEEL, modulus_scale, damping=EMPTY_BEAM_DAMPING, theory=theory)


def paper_plate(hole_offset=0.0, hole_pitch=60e-3, line_mass=0.0, basis_size=10, material=STEEL):
    """The paper's test plate: steel 300 × 300 × 13 mm, four 6 mm through-holes each way.

    "Uniformly spaced" is read as a 60 mm pitch: hole axes at 60, 120, 180, 240 mm from an
    edge (lateral −90, −30, 30, 90 mm), the same in x and y (Fig. 21 is missing). All
    holes lie at depth ``hole_offset`` (default the mid-plane) so the x- and y-holes cross:
    a 13 mm plate cannot stack two 6 mm holes with safe walls (docs/MODEL.md, packing).
    ``line_mass`` (kg/m) adds particles along the full length of every hole (smeared into
    the plate's own modes; leave it 0 to couple particles as beds).
    """
    side, thickness, diameter = 0.3, 13e-3, 6e-3
    lateral = tuple((k - 1.5) * hole_pitch for k in range(4))
    holes = tuple(Hole(diameter, side, offset=hole_offset, lateral=s) for s in lateral)
    masses = jnp.full(4, line_mass, jnp.float64)
    return Plate(side, side, thickness, material, holes, holes, masses, masses, basis_size=basis_size,
                 damping=PLATE_STRUCTURAL_DAMPING)


def arrangement(plate: Plate, name="full", excitation_xy=None, partial_fraction=PARTIAL_FRACTION):
    """The plate with the fill extents of arrangement ``name``, and which holes it fills.

    ``"full"``: every hole over its whole length. ``"partial"``: in each direction the
    ``PARTIAL_HOLES`` holes nearest ``excitation_xy`` (default ``PLATE_SETUP``'s), over
    ``partial_fraction`` of their length from the plate edge nearer the excitation point.
    **Returns** ``(plate, filled, share)``: the plate with those fill extents, one bool per
    hole (``plate.holes()`` order), and the filled share of a filled hole's length.
    **Raises** for an unknown arrangement, naming the allowed ones.
    """
    if name not in ARRANGEMENTS:
        raise PdjaxInputError(f"arrangement = {name!r} is not one of {', '.join(map(repr, ARRANGEMENTS))}")
    if name == "full":
        def full(holes):
            return tuple(Hole(h.diameter, h.length, 0.0, None, h.offset, h.lateral) for h in holes)

        return _with_holes(plate, full(plate.holes_x), full(plate.holes_y)), (True,) * len(plate.holes()), 1.0
    fraction = float(partial_fraction)
    check_range(fraction, "partial_fraction", 0.0, 1.0, lo_open=True)
    excitation_xy = PLATE_SETUP.excitation if excitation_xy is None else excitation_xy
    xe, ye = (float(v) for v in plate.check_points(excitation_xy, "excitation_xy"))
    out, filled = [], []
    for holes, along_e, across_e, along, across in ((plate.holes_x, xe, ye, plate.length, plate.width),
                                                    (plate.holes_y, ye, xe, plate.width, plate.length)):
        along, across = float(along), float(across)
        distance = [abs(0.5 * across + float(h.lateral) - across_e) for h in holes]
        chosen = set(int(i) for i in np.argsort(distance, kind="stable")[:PARTIAL_HOLES])
        new = []
        for i, h in enumerate(holes):
            extent = fraction * float(h.length)
            start = 0.0 if along_e <= 0.5 * along else float(h.length) - extent
            new.append(Hole(h.diameter, h.length, start, start + extent, h.offset, h.lateral) if i in chosen else h)
            filled.append(i in chosen)
        out.append(tuple(new))
    return _with_holes(plate, *out), tuple(filled), fraction


def _with_holes(plate, holes_x, holes_y):
    """``plate`` with its holes replaced (the same holes, other fill extents)."""
    return eqx.tree_at(lambda p: (p.holes_x, p.holes_y), plate, (holes_x, holes_y))


def sphere_count(share, spheres_per_hole):
    """Equivalent spheres in a hole filled over ``share`` of its length (static int):
    ``spheres_per_hole`` for a full hole, proportionally fewer (at least one), so every
    sphere stands for about the same length of bed in every arrangement."""
    return max(1, round(spheres_per_hole * float(share)))


def arrangement_system(plate: Plate, bed, name="full", num_modes: int = 12, setup: TestSetup | None = None,
                       spheres_per_hole: int = 5, partial_fraction=PARTIAL_FRACTION, **kwargs):
    """The modal model of the paper's plate test: ``plate`` (empty holes) with ``bed`` in the
    holes of arrangement ``name`` (``arrangement``; ``bed`` None: the empty plate), driven
    and measured at ``setup`` (default ``PLATE_SETUP``), ``spheres_per_hole`` for a fully
    filled hole (``sphere_count``). ``kwargs`` go to ``pdjax.model.system.modal_system``."""
    setup = PLATE_SETUP if setup is None else setup
    fraction = PARTIAL_FRACTION if partial_fraction is None else partial_fraction
    plate, filled, share = arrangement(plate, name, setup.excitation, fraction)
    beds = None if bed is None else tuple(bed if f else None for f in filled)
    return modal_system(plate, beds, num_modes, setup=setup, spheres_per_hole=sphere_count(share, spheres_per_hole),
                        **kwargs)


class Protocol(eqx.Module):
    """How the paper reads damping off a specimen: ``reported_modes`` elastic modes, a model
    of ``model_modes`` by default (at most ``max_modes``), search bands by ``band_rule``
    (``pdjax.model.bands.search_bands``), ``points`` measurement points of which
    ``default_point`` (1-based) is shown, and the specimen's particle ``arrangements``
    (empty: every hole filled)."""

    reported_modes: int = eqx.field(static=True)
    model_modes: int = eqx.field(static=True)
    max_modes: int = eqx.field(static=True)
    band_rule: str = eqx.field(static=True)
    points: int = eqx.field(static=True)
    default_point: int = eqx.field(static=True)
    arrangements: tuple = eqx.field(static=True, default=())


#: Ritz basis of the paper's plate in the command line's predictions (as ``pdjax modes``).
PLATE_BASIS = 12
PROTOCOLS = {"beam": Protocol(5, 6, 40, "modes", 3, 1),
             "plate": Protocol(8, 12, PLATE_BASIS**2 - 3, "resonances", 4, 2, ARRANGEMENTS)}
SPECIMENS = tuple(PROTOCOLS)


def specimen(name):
    """The paper's specimen ``name`` (``SPECIMENS``) as a structure: ``paper_beam()`` or
    ``paper_plate`` with the ``PLATE_BASIS`` Ritz basis."""
    if name not in PROTOCOLS:
        raise PdjaxInputError(f"structure = {name!r} is not one of {', '.join(map(repr, SPECIMENS))}")
    return paper_beam() if name == "beam" else paper_plate(basis_size=PLATE_BASIS)


def specimen_system(name, bed, num_modes=None, arrangement_name=None, partial_fraction=None, structure=None,
                    **kwargs):
    """The modal model of the paper's test on specimen ``name`` (``SPECIMENS``) with ``bed``
    in its holes (the plate: in the holes of ``arrangement_name``, default "full");
    ``num_modes`` default the protocol's; ``structure`` the specimen already built
    (``specimen(name)``: build it outside a traced function, whose checks need it concrete);
    ``kwargs`` go to ``modal_system``."""
    structure = specimen(name) if structure is None else structure
    protocol = PROTOCOLS[name]
    num_modes = protocol.model_modes if num_modes is None else num_modes
    check_range(num_modes, "num_modes", 1, protocol.max_modes)
    if name == "beam":
        return modal_system(structure, bed, int(num_modes), setup=BEAM_SETUP, **kwargs)
    return arrangement_system(structure, bed, arrangement_name or "full", int(num_modes),
                              partial_fraction=partial_fraction, **kwargs)
