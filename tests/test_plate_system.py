"""Particles on the plate: ``plate_system`` against independent references (modal FRF from
``plate.modes``, filled volume by counting points, Rayleigh quotient, finite differences)."""

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import HOLE_RADIUS as R

from pdjax._validate import PdjaxInputError
from pdjax.app.cli import main
from pdjax.model.bands import mode_bands
from pdjax.model.frf import modal_frf
from pdjax.model.response import linear_damping
from pdjax.model.linear import linear_frf
from pdjax.bed.material import TUNGSTEN_CARBIDE
from pdjax.bed.packing import ParticleBed
from pdjax.structures.plate import evaluate, evaluate_slopes, modes
from pdjax.paper.specimens import paper_plate
from pdjax.model.bands import resonances
from pdjax.paper import PARTIAL_FRACTION_PRINTED, PLATE_SETUP, arrangement
from pdjax.paper import arrangement_system as plate_system
from pdjax.structures.base import TestSetup
from pdjax.structures.plate import mode_coefficients

EXCITATION_XY, MEASUREMENT_XY = np.asarray(PLATE_SETUP.excitation), np.asarray(PLATE_SETUP.measurement)


def arrangement_holes(plate, name):
    """The filled x- and y-holes of an arrangement."""
    p, filled, _ = arrangement(plate, name)
    nx = len(p.holes_x)
    return (tuple(h for h, f in zip(p.holes_x, filled[:nx]) if f),
            tuple(h for h, f in zip(p.holes_y, filled[nx:]) if f))

N = 8  # Ritz basis (64 functions): enough for the first three modes, fast
SMALL = {"num_modes": 5, "spheres_per_hole": 2, "shear_nodes": 8}
SIDE = 0.3
BULK = 0.625 * 16300.0  # ψ ρ of settled tungsten carbide, kg/m³


@pytest.fixture(scope="module")
def plate():
    return paper_plate(basis_size=N)


def bed(diameter=0.5e-3, packing=1.0):
    return ParticleBed(TUNGSTEN_CARBIDE, diameter, packing)


def test_empty_plate_is_the_modal_frf(plate):
    """No particles: the linearised FRF is the modal sum over ``plate.modes`` (its own rigid
    basis from the eigensolver, all N² modes' shapes evaluated independently)."""
    sys = plate_system(plate, None, **SMALL)
    f_all, c = modes(plate)
    keep = 3 + SMALL["num_modes"]
    phi_e = evaluate(plate, c[:, :keep], *EXCITATION_XY)[0]
    phi_m = evaluate(plate, c[:, :keep], *MEASUREMENT_XY[1])[0]
    omega = jnp.concatenate([jnp.zeros(3), 2 * math.pi * f_all[3:keep]])
    freqs = jnp.arange(300.0, 2000.0, 1.0)
    h = linear_frf(sys, freqs)[1]
    ha = modal_frf(freqs, omega, sys.zeta, phi_m, phi_e)
    assert float(jnp.max(jnp.abs(h - ha) / jnp.abs(ha))) < 1e-8
    assert sys.rigid_modes == 3 and np.all(np.asarray(sys.omega[:3]) == 0.0)
    np.testing.assert_allclose(sys.elastic_frequencies_hz(3), np.asarray(f_all[3:6]), rtol=1e-12)


def _union_volume(holes_x, holes_y, cells=48):
    """Filled volume of crossing cylinders: Σ cylinders − Σ pairwise overlaps, each overlap
    by counting cell centres inside both cylinders and both fill extents."""
    total = sum(math.pi * R**2 * float(h.fill_length) for h in holes_x + holes_y)
    u = (np.arange(cells) + 0.5) / cells * 2 - 1
    dx, dy, dz = np.meshgrid(R * u, R * u, R * u, indexing="ij")
    cell = (2 * R / cells) ** 3
    for hx in holes_x:
        yc = 0.5 * SIDE + float(hx.lateral)
        for hy in holes_y:
            xc = 0.5 * SIDE + float(hy.lateral)
            x, y = xc + dx, yc + dy
            inside = ((dy**2 + dz**2 <= R**2) & (dx**2 + dz**2 <= R**2)
                      & (x >= float(hx.fill_start)) & (x <= float(hx.fill_end))
                      & (y >= float(hy.fill_start)) & (y <= float(hy.fill_end)))
            total -= inside.sum() * cell
    return total


@pytest.mark.parametrize("arrangement, paper_kg", [("full", 0.671), ("partial", 0.402)])
def test_particle_mass_is_the_filled_volume(plate, arrangement, paper_kg):
    sys = plate_system(plate, bed(), arrangement, **SMALL)
    holes_x, holes_y = arrangement_holes(plate, arrangement)
    expected = BULK * _union_volume(holes_x, holes_y)
    assert float(sys.particle_mass) == pytest.approx(expected, rel=2e-3)
    if arrangement == "full":
        assert len(holes_x) == len(holes_y) == 4
        assert abs(float(sys.particle_mass) / paper_kg - 1) < 0.03  # measured 671 g
    else:  # three holes each way around the excitation, over 4/5 of their length from its edges
        assert len(holes_x) == len(holes_y) == 3
        for h in holes_x + holes_y:
            assert float(h.fill_start) == 0.0 and float(h.fill_end) == pytest.approx(0.24)
        assert sorted(0.15 + float(h.lateral) for h in holes_x) == pytest.approx([0.06, 0.12, 0.18])
        assert abs(float(sys.particle_mass) / paper_kg - 1) < 0.03  # measured 402 g
        # the printed 3/5 cannot hold the measured 402 g (docs/MODEL.md §11)
        printed = plate_system(plate, bed(), arrangement, partial_fraction=PARTIAL_FRACTION_PRINTED, **SMALL)
        assert float(printed.particle_mass) < 0.8 * paper_kg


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
    assert cc.shape == (N * N, 3 + SMALL["num_modes"]) and all_c.shape == (N * N, N * N)
    slope = (np.asarray(evaluate(plate, cc, s + d, yh)[0]) - np.asarray(evaluate(plate, cc, s - d, yh)[0])) / (2 * d)
    psi = slope - (slope @ wi)[:, None] / wi.sum()
    # modes 1-3 (not the repeated pair, whose basis is arbitrary); eigenvector signs are arbitrary too
    got = np.asarray(sys.psi_shear[3:6, :s.size])
    got = got * np.sign(np.sum(got * psi[3:6], axis=1))[:, None]
    np.testing.assert_allclose(got, psi[3:6], atol=1e-6 * np.abs(psi[3:6]).max())
    np.testing.assert_allclose(np.asarray(sys.psi_shear[:3, :s.size]), 0.0, atol=1e-9)  # rigid: no shear


def _zeta_fn(plate, bands):
    def zeta(diameter, restitution=0.6, modulus=2e10, pressure=5.0, packing=0.9):
        sys = plate_system(plate, bed(diameter, packing), "partial", restitution=restitution,
                           contact_modulus=modulus, pressure_scale=pressure, **SMALL)
        return linear_damping(sys, modes=3, resolution_hz=1.0, bands=bands)[1]
    return zeta


@pytest.mark.slow
def test_damping_gradient_matches_finite_differences(plate):
    sys = plate_system(plate, bed(0.3e-3, 0.9), "partial", contact_modulus=2e10, pressure_scale=5.0, **SMALL)
    bands = tuple(tuple(map(float, b)) for b in mode_bands(resonances(sys, 3)))
    zeta = _zeta_fn(plate, bands)
    z1 = jax.jit(lambda d: zeta(d)[0])
    d, h = 0.3e-3, 1e-7
    g = float(jax.grad(z1)(d))
    fd = (float(z1(d + h)) - float(z1(d - h))) / (2 * h)
    assert np.isfinite(g) and abs(g) > 0 and abs(g / fd - 1) < 1e-3, (g, fd)
    grads = jax.jit(jax.grad(lambda *p: jnp.sum(zeta(0.3e-3, *p)), argnums=(0, 1, 2, 3)))(0.6, 2e10, 5.0, 0.9)
    assert all(np.isfinite(float(x)) for x in grads), grads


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
    with pytest.raises(PdjaxInputError, match="excitation point x = 0.4 m"):
        plate_system(plate, None, setup=TestSetup(jnp.asarray((0.4, 0.1)), PLATE_SETUP.measurement))


@pytest.mark.slow
def test_cli_plate_damping_json_contract(capsys):
    masses = {}
    # at point #4 the fit in the band of modes 6/7 finds no peak of their own (ζ ≥ 1): null, not 1.01
    for arrangement, point in (("full", 2), ("partial", 4)):
        assert main(["damping", "--structure", "plate", "--arrangement", arrangement, "--point", str(point),
                     "--json"]) == 0
        data = json.loads(capsys.readouterr().out)
        assert data["structure"] == "plate" and data["arrangement"] == arrangement and data["route"] == "linear"
        assert [m["mode"] for m in data["modes"]] == list(range(1, 9))
        unresolved = data["unresolved_modes"]
        assert all(k >= 6 for k in unresolved)  # only inside the spheres' hump above 2 kHz
        for m in data["modes"]:
            assert set(m) == {"mode", "frequency_hz", "zeta"}
            assert m["zeta"] is None if m["mode"] in unresolved else 0.0 < m["zeta"] < 1.0
        f = [m["frequency_hz"] for m in data["modes"]]
        assert f == sorted(f) and 400 < f[0] < 500
        masses[arrangement] = data["particle_mass_kg"]
        assert data["config"]["arrangement"] == arrangement and len(data["config_hash"]) == 16
    assert masses["full"] == pytest.approx(BULK * _union_volume(*arrangement_holes(paper_plate(), "full")),
                                           rel=2e-3)
    assert masses["partial"] / masses["full"] == pytest.approx(402 / 671, rel=0.03)  # the paper's masses
    # a bad fraction is one line naming it, exit non-zero
    assert main(["damping", "--structure", "plate", "--arrangement", "partial", "--partial-fraction", "1.5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "partial_fraction = 1.5" in err[0]


def test_num_modes_must_not_split_a_repeated_pair(plate):
    with pytest.raises(PdjaxInputError, match="num_modes = 4 keeps one mode of a repeated pair"):
        plate_system(plate, None, num_modes=4)
