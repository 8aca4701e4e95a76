"""The one coupling ``modal_system(structure, ...)`` on the beam and the plate alike, against
independent references (the analytic modal FRF from ``structure.modes``/``structure.deflection``,
filled volumes by counting points, central finite differences, the common rigid null space,
points off the structure); then the plate's own checks (arrangements, Rayleigh quotient,
slopes along the holes, repeated pairs, the plate's CLI contract).

Each beam × plate test is one test parametrised over ``SPECIMENS``: only the ``specimen``
fixture knows which structure it builds; the tests use the abstract interface."""

import dataclasses
import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import HOLE_RADIUS as R

from pdjax._validate import PdjaxInputError
from pdjax.app.cli import main
from pdjax.bed.closure import load
from pdjax.bed.material import TUNGSTEN_CARBIDE
from pdjax.bed.packing import ParticleBed
from pdjax.model.bands import mode_bands, resonances
from pdjax.model.frf import modal_frf
from pdjax.model.linear import linear_frf, matrices, rigid_motions
from pdjax.model.response import linear_damping
from pdjax.model.system import modal_system
from pdjax.paper import PARTIAL_FRACTION_PRINTED, PLATE_SETUP, arrangement
from pdjax.paper import arrangement_system as plate_system
from pdjax.paper.specimens import paper_plate, sphere_count
from pdjax.structures.base import TestSetup
from pdjax.structures.plate import evaluate, evaluate_slopes, mode_coefficients, modes

SIDE = 0.3
BULK = 0.625 * 16300.0  # ψ ρ of settled tungsten carbide, kg/m³
SPHERES, SHEAR_NODES = 2, 8
#: The plate's small systems (test-local: arrangement_system with these keeps its 64-function basis fast).
SMALL = {"num_modes": 5, "spheres_per_hole": SPHERES, "shear_nodes": SHEAR_NODES}


def bed(diameter=0.5e-3, packing=1.0):
    return ParticleBed(TUNGSTEN_CARBIDE, diameter, packing)


# --------------------------------------------------------------------------- the specimens


@dataclasses.dataclass(frozen=True)
class Specimen:
    """A structure with the fill extents of a test, and what the tests compare on it."""

    structure: object  # an AbstractStructure (the plate with an arrangement's fill extents)
    setup: TestSetup  # its default_setup(), concrete (built outside jit)
    filled: tuple  # one bool per hole, structure.holes() order
    spheres_per_hole: int  # in each filled hole (proportionally fewer in a part-filled one)
    num_modes: int  # elastic modes of the small bed systems
    empty_modes: int  # elastic modes of the empty system
    resolved: int  # leading elastic modes whose ζ the empty system's half-power fits recover
    point: int  # the measurement point of those fits
    frf_hz: tuple  # band of the empty FRF comparison
    frf_rtol: float
    mode: int  # elastic mode (0-based) whose ζ the gradient test differentiates
    closure: tuple  # (restitution, contact modulus Pa, pressure scale) of the gradient test
    fd_rtol: float
    paper_mass: float  # measured particle mass at Θ = 100 %, kg
    bad_points: tuple  # (excitation, measurement) off the structure, and the messages they raise

    def beds(self, bed):
        return tuple(bed if f else None for f in self.filled)

    def system(self, bed, **kwargs):
        """``modal_system`` of this specimen with ``bed`` in its filled holes (``None``: empty)."""
        beds = None if bed is None else self.beds(bed)
        kwargs = {"num_modes": self.num_modes, "setup": self.setup, "spheres_per_hole": self.spheres_per_hole,
                  "shear_nodes": SHEAR_NODES} | kwargs
        return modal_system(self.structure, beds, **kwargs)


def build(name, beam, plate):
    if name == "beam":
        shipped = load()  # the calibrated closure (modal_system's default), at 5 × the pressure
        return Specimen(beam, beam.default_setup(), (True,) * len(beam.holes()), SPHERES, 4, 5, 5, 0, (100.0, 6000.0), 1e-10, 2,
                        (float(shipped.restitution), float(shipped.contact_modulus), 5.0), 1e-4, 0.432,  # Section 7: 432 g at Θ = 100 % (0.1 mm; ψ is size-free)
                        ((0.6, [0.49]), (0.01, [0.55]), "excitation point = 0.6 m", "measurement points = 0.55 m"))
    arranged, filled, share = arrangement(plate, name.split("-")[1])
    paper_kg = {"plate-full": 0.671, "plate-partial": 0.402}[name]  # measured 671 g and 402 g
    return Specimen(arranged, arranged.default_setup(), tuple(bool(f) for f in filled), sphere_count(share, SPHERES), 5, 5, 3, 3,
                    (300.0, 2000.0), 1e-8, 0, (0.6, 2e10, 5.0), 1e-3, paper_kg,
                    (((0.4, 0.1), PLATE_SETUP.measurement), (PLATE_SETUP.excitation, [(0.1, 0.35)]),
                     "excitation point x = 0.4 m", "measurement points y = 0.35 m"))


@pytest.fixture(scope="module")
def specimen(request, beam, plate):
    return build(request.param, beam, plate)


def over(*names, slow=()):
    """Parametrise a test over the named specimens (those in ``slow`` marked slow)."""
    return pytest.mark.parametrize("specimen", [pytest.param(n, marks=pytest.mark.slow) if n in slow else n
                                                for n in names], indirect=True)


# --------------------------------------------------------------------------- beam × plate


@over("beam", "plate-full")
def test_empty_structure_is_the_modal_frf(specimen):
    """No particles: the linearised FRF at every measurement point is the modal sum over
    ``structure.modes`` with the shapes of ``structure.deflection``, and half-power fits
    of it recover the structural ζ of the resolved modes (the plate's at point #4)."""
    structure, k = specimen.structure, specimen.empty_modes
    sys = modal_system(structure, None, num_modes=k)  # at the structure's default_setup()
    setup, m, r = specimen.setup, structure.modes(k), structure.rigid_modes
    assert sys.rigid_modes == r and np.all(np.asarray(sys.omega[:r]) == 0.0)
    np.testing.assert_allclose(sys.elastic_frequencies_hz(k), np.asarray(m.omega[r:]) / (2 * math.pi), rtol=1e-12)
    f = jnp.arange(*specimen.frf_hz, 1.0)
    h = linear_frf(sys, f)
    phi_e = structure.deflection(m, setup.excitation)
    phi_m = structure.deflection(m, setup.measurement)
    assert h.shape[0] == phi_m.shape[1] > 1
    for j in range(phi_m.shape[1]):
        ha = modal_frf(f, m.omega, sys.zeta, phi_m[:, j], phi_e)
        assert float(jnp.max(jnp.abs(h[j] - ha) / jnp.abs(ha))) < specimen.frf_rtol, j
    n = specimen.resolved
    zeta = linear_damping(sys, modes=n, measurement=specimen.point).zeta
    # the half-power fit reads the other modes' tails too: 0.2-0.3 % at ζ = 0.001 on the plate
    np.testing.assert_allclose(np.asarray(zeta), np.asarray(sys.zeta[r:r + n]), rtol=3e-3)


@over("beam", "plate-partial", slow=("plate-partial",))
def test_damping_gradient_matches_finite_differences(specimen):
    """dζ/d(diameter) of one mode by reverse mode equals central differences at two step
    sizes; the whole Jacobian over diameter, restitution, contact modulus, pressure scale and
    packing is finite (one compiled ``jacrev``)."""
    e0, k0, p0 = specimen.closure
    n, d0 = specimen.mode + 1, 0.3e-3
    bands = tuple(tuple(map(float, b)) for b in mode_bands(resonances(
        specimen.system(bed(d0, 0.9), restitution=e0, contact_modulus=k0, pressure_scale=p0), n)))

    def zeta(diameter, restitution=e0, modulus=k0, pressure=p0, packing=0.9):
        sys = specimen.system(bed(diameter, packing), restitution=restitution, contact_modulus=modulus,
                              pressure_scale=pressure)
        return linear_damping(sys, modes=n, resolution_hz=1.0, bands=bands).zeta

    mode = jax.jit(lambda d: zeta(d)[specimen.mode])
    jac = jax.jit(jax.jacrev(zeta, argnums=(0, 1, 2, 3, 4)))(d0, e0, k0, p0, 0.9)
    jac = np.array([np.asarray(j) for j in jac])  # (arguments, modes)
    assert np.all(np.isfinite(jac)), jac
    g = float(jac[0, specimen.mode])
    assert abs(g) > 0
    for h in (1e-7, 2.5e-8):
        fd = (float(mode(d0 + h)) - float(mode(d0 - h))) / (2 * h)
        assert abs(g / fd - 1) < specimen.fd_rtol, (h, g, fd)


def union_volume(structure, filled, cells=48):
    """Filled volume of the holes: Σ cylinders over their fill extents − Σ overlaps of an
    x-hole with a y-hole where they cross, each by counting cell centres inside both
    cylinders and both fill extents (an axis at ``length/2 + lateral`` across the other)."""
    holes = [(h, ax) for h, ax, f in zip(structure.holes(), structure.hole_axes(), filled) if f]
    total = sum(math.pi * float(h.radius) ** 2 * float(h.fill_length) for h, _ in holes)
    u = (np.arange(cells) + 0.5) / cells * 2 - 1
    dx, dy, dz = np.meshgrid(R * u, R * u, R * u, indexing="ij")
    cell = (2 * R / cells) ** 3
    for hx in (h for h, ax in holes if ax):
        yc = 0.5 * float(hx.length) + float(hx.lateral)
        for hy in (h for h, ax in holes if not ax):
            xc = 0.5 * float(hy.length) + float(hy.lateral)
            x, y = xc + dx, yc + dy
            inside = ((dy**2 + dz**2 <= R**2) & (dx**2 + dz**2 <= R**2)
                      & (x >= float(hx.fill_start)) & (x <= float(hx.fill_end))
                      & (y >= float(hy.fill_start)) & (y <= float(hy.fill_end)))
            total -= inside.sum() * cell
    return total


@over("beam", "plate-full", "plate-partial")
def test_particle_mass_is_the_filled_volume(specimen):
    """The system's particle mass is the counted filled volume × ψρ, and within 3 % of the
    paper's measured mass."""
    sys = specimen.system(bed())
    assert any(specimen.filled) and sys.num_spheres > 0
    expected = BULK * union_volume(specimen.structure, specimen.filled)
    assert float(sys.particle_mass) == pytest.approx(expected, rel=2e-3)
    assert abs(float(sys.particle_mass) / specimen.paper_mass - 1) < 0.03


@over("beam", "plate-full")
def test_rigid_motions_are_the_common_null_space(specimen):
    """The eigen-expansion splits off the rigid motions of structure and spheres together;
    that is exact only if they carry no stiffness, damping or shear (``rigid_motions``)."""
    sys = specimen.system(bed(), pressure_scale=5.0)
    mass, stiffness, damping = matrices(sys)
    null = rigid_motions(sys)
    assert sys.rigid_modes == specimen.structure.rigid_modes
    assert null.shape == (sys.num_modes + sys.num_spheres, sys.rigid_modes)
    for matrix in (stiffness, damping):
        assert float(jnp.max(jnp.abs(matrix @ null))) < 1e-12 * float(jnp.max(jnp.abs(matrix)))
    psi = jnp.abs(sys.psi_shear)
    assert float(jnp.max(psi[:sys.rigid_modes])) < 1e-12 * float(jnp.max(psi))  # rigid modes: no shear
    assert float(jnp.max(psi[:sys.rigid_modes])) < 1e-9


@over("beam", "plate-full")
def test_points_off_the_structure_raise(specimen):
    """An excitation or measurement point off the structure raises, naming the point."""
    (exc, meas), (exc2, meas2), needle, needle2 = specimen.bad_points
    for (e, m), message in (((exc, meas), needle), ((exc2, meas2), needle2)):
        with pytest.raises(PdjaxInputError, match=message):
            modal_system(specimen.structure, None, num_modes=2,
                         setup=TestSetup(jnp.asarray(e, jnp.float64), jnp.asarray(m, jnp.float64)))


# --------------------------------------------------------------------------- the plate's own


def arrangement_holes(plate, name):
    """The filled x- and y-holes of an arrangement."""
    p, filled, _ = arrangement(plate, name)
    nx = len(p.holes_x)
    return (tuple(h for h, f in zip(p.holes_x, filled[:nx]) if f),
            tuple(h for h, f in zip(p.holes_y, filled[nx:]) if f))


def test_partial_arrangement_is_three_holes_each_way_over_four_fifths(plate):
    """Three holes each way around the excitation, over 4/5 of their length from its edges
    (its mass: test_particle_mass_is_the_filled_volume[plate-partial]); the printed 3/5
    cannot hold the measured 402 g (docs/MODEL.md §11)."""
    full_x, full_y = arrangement_holes(plate, "full")
    assert len(full_x) == len(full_y) == 4
    holes_x, holes_y = arrangement_holes(plate, "partial")
    assert len(holes_x) == len(holes_y) == 3
    for h in holes_x + holes_y:
        assert float(h.fill_start) == 0.0 and float(h.fill_end) == pytest.approx(0.24)
    assert sorted(0.15 + float(h.lateral) for h in holes_x) == pytest.approx([0.06, 0.12, 0.18])
    printed = plate_system(plate, bed(), "partial", partial_fraction=PARTIAL_FRACTION_PRINTED, **SMALL)
    assert float(printed.particle_mass) < 0.8 * 0.402


def test_frequencies_drop_by_the_rayleigh_quotient(plate):
    """Spheres on a very stiff contact move with the plate: each low mode's frequency drops
    as the Rayleigh quotient with the spheres as point masses, f/√(1 + Σ m_j φ_k(a_j)²)."""
    sys = plate_system(plate, bed(), "full", contact_modulus=1e15, **SMALL)
    empty = sys.elastic_frequencies_hz(3)
    ratio = 1.0 + np.asarray(sys.sphere_mass @ (sys.phi_spheres[3:6] ** 2).T)
    coupled = resonances(sys, 3)
    assert np.all(coupled < empty * (1 - 0.005))
    np.testing.assert_allclose(coupled, empty / np.sqrt(ratio), rtol=3e-3)


def test_slopes_and_relative_slope_are_derivatives_of_w(plate):
    _, c = modes(plate)
    c = c[:, 3:6]
    x0, y0, d = 0.11, 0.07, 1e-5
    wx, wy = (np.asarray(a) for a in evaluate_slopes(plate, c, x0, y0))

    def w(x, y):
        return np.asarray(evaluate(plate, c, x, y)[0])

    np.testing.assert_allclose(wx, (w(x0 + d, y0) - w(x0 - d, y0)) / (2 * d), rtol=1e-6)
    np.testing.assert_allclose(wy, (w(x0, y0 + d) - w(x0, y0 - d)) / (2 * d), rtol=1e-6)
    # ψ of the first x-hole: finite-difference slope along its axis minus its fill mean
    sys = plate_system(plate, bed(), "full", **SMALL)
    hole = plate.holes_x[0]
    xi, wi = np.polynomial.legendre.leggauss(SMALL["shear_nodes"])
    s = 0.5 * SIDE * (xi + 1.0)
    yh = 0.5 * SIDE + float(hole.lateral)
    all_c = np.asarray(modes(plate)[1])
    cc = np.asarray(mode_coefficients(plate, SMALL["num_modes"])[1])
    n = plate.basis_size
    assert cc.shape == (n * n, 3 + SMALL["num_modes"]) and all_c.shape == (n * n, n * n)
    slope = (np.asarray(evaluate(plate, cc, s + d, yh)[0]) - np.asarray(evaluate(plate, cc, s - d, yh)[0])) / (2 * d)
    psi = slope - (slope @ wi)[:, None] / wi.sum()
    # modes 1-3 (not the repeated pair, whose basis is arbitrary); eigenvector signs are arbitrary too
    got = np.asarray(sys.psi_shear[3:6, :s.size])
    got = got * np.sign(np.sum(got * psi[3:6], axis=1))[:, None]
    np.testing.assert_allclose(got, psi[3:6], atol=1e-6 * np.abs(psi[3:6]).max())
    # the rigid modes' ψ: test_rigid_motions_are_the_common_null_space


def test_mode_bands_merge_repeated_pairs():
    lo, hi = mode_bands([480.0, 700.0, 1250.0, 1250.0 * (1 + 1e-9), 2200.0])
    assert lo[2] == lo[3] and hi[2] == hi[3]
    assert hi[1] == pytest.approx(975.0) and lo[4] == pytest.approx(1725.0)
    lo, hi = mode_bands([324.0, 893.0, 1750.0])  # well separated: unchanged midpoints
    np.testing.assert_allclose(lo, [162.0, 608.5, 1321.5])


def test_unknown_arrangement_names_parameter_value_and_choices(plate, capsys):
    with pytest.raises(PdjaxInputError, match=r"arrangement = 'half' is not one of 'full', 'partial'"):
        plate_system(plate, bed(), "half")
    assert main(["damping", "--structure", "plate", "--arrangement", "half", "--json"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "arrangement = 'half'" in err[0] and "'full', 'partial'" in err[0]
    with pytest.raises(PdjaxInputError, match="excitation point x = 0.4 m"):  # through the paper's entry too
        plate_system(plate, None, setup=TestSetup(jnp.asarray((0.4, 0.1)), PLATE_SETUP.measurement))


@pytest.mark.slow
def test_cli_plate_damping_json_contract(capsys):
    masses = {}
    # at point #4 the point's fit in the band of modes 6/7 finds no peak of their own (ζ ≥ 1): their
    # own coordinates take over (point_weight < 1), not 1.01 and not null
    for name, point in (("full", 2), ("partial", 4)):
        assert main(["damping", "--structure", "plate", "--arrangement", name, "--point", str(point),
                     "--json"]) == 0
        data = json.loads(capsys.readouterr().out)
        assert data["structure"] == "plate" and data["arrangement"] == name and data["route"] == "linear"
        assert [m["mode"] for m in data["modes"]] == list(range(1, 9))
        assert data["unresolved_modes"] == []
        # handed over only inside the spheres' hump above 2 kHz
        assert all(m["mode"] >= 6 for m in data["modes"] if m["point_weight"] < 1.0)
        for m in data["modes"]:
            assert set(m) == {"mode", "frequency_hz", "zeta", "zeta_std", "point_weight"}
            assert 0.0 < m["zeta"] < 1.0 and 0.0 <= m["point_weight"] <= 1.0
        f = [m["frequency_hz"] for m in data["modes"]]
        assert f == sorted(f) and 400 < f[0] < 500
        masses[name] = data["particle_mass_kg"]
        assert data["config"]["arrangement"] == name and len(data["config_hash"]) == 16
    full, filled, _ = arrangement(paper_plate(), "full")
    assert masses["full"] == pytest.approx(BULK * union_volume(full, filled), rel=2e-3)
    assert masses["partial"] / masses["full"] == pytest.approx(402 / 671, rel=0.03)  # the paper's masses
    # a bad fraction is one line naming it, exit non-zero
    assert main(["damping", "--structure", "plate", "--arrangement", "partial", "--partial-fraction", "1.5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "partial_fraction = 1.5" in err[0]


def test_num_modes_must_not_split_a_repeated_pair(plate):
    with pytest.raises(PdjaxInputError, match="num_modes = 4 keeps one mode of a repeated pair"):
        modal_system(plate, None, num_modes=4)
