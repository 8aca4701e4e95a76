"""The plate by Rayleigh–Ritz (paper Section 8): Kirchhoff and Mindlin, free, clamped and supported edges."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import HOLE_RADIUS as R

from pdjax._validate import PdjaxInputError
from pdjax.bed.material import STEEL, Material
from pdjax.bed.packing import Hole
from pdjax.paper import paper_plate
from pdjax.structures.plate import (
    Plate,
    elastic_frequencies,
    evaluate,
    mode_coefficients,
    modes,
    natural_frequencies,
    stiffness_and_mass,
)

SIDE, H, RHO, E, NU = 0.3, 13e-3, 7800.0, 2.0e11, 0.3
#: Free square plate, ν = 0.3, λ = ω a² √(ρh/D), first eight elastic modes (Leissa).
LEISSA = np.array([13.47, 19.60, 24.27, 34.80, 34.80, 61.09, 61.09, 63.69])
#: Basis size for the comparison: the beam-function basis forces w_xx = 0 (not
#: w_xx + ν w_yy = 0) on the edges, so convergence is algebraic; N = 12 is within 0.43 %.
N_LEISSA = 12
N_PAPER = 10

_freqs = eqx.filter_jit(natural_frequencies)
_modes = eqx.filter_jit(modes)
_matrices = eqx.filter_jit(stiffness_and_mass)
_evaluate = eqx.filter_jit(evaluate)


def square(side=SIDE, thickness=H, modulus=E, basis_size=N_LEISSA):
    return Plate(side, side, thickness, Material(RHO, modulus, NU), basis_size=basis_size)


def frequency_parameter(f_hz, side=SIDE, thickness=H, modulus=E):
    D = modulus * thickness**3 / (12.0 * (1.0 - NU**2))
    return 2.0 * math.pi * np.asarray(f_hz) * side**2 * math.sqrt(RHO * thickness / D)


def _gauss(order, length):
    xi, wi = np.polynomial.legendre.leggauss(order)
    return 0.5 * length * (xi + 1.0), 0.5 * length * wi


@pytest.fixture(scope="module")
def plain():
    return np.asarray(_freqs(square()))


@pytest.fixture(scope="module")
def drilled():
    return np.asarray(_freqs(paper_plate(basis_size=N_PAPER)))


# --------------------------------------------------------------------------- plain plate


def test_leissa_frequency_parameters(plain):
    lam = frequency_parameter(plain[3:11])
    np.testing.assert_allclose(lam, LEISSA, rtol=5e-3)
    assert np.all(lam >= LEISSA * (1 - 1e-4)), "Ritz values are upper bounds"
    # The symmetric pairs are degenerate to round-off.
    assert abs(lam[3] - lam[4]) < 1e-9 * lam[3] and abs(lam[5] - lam[6]) < 1e-9 * lam[5]


#: Square plates, ν = 0.3, λ = ω a² √(ρh/D), by edges (x = 0, x = a, y = 0, y = b): Leissa,
#: Vibration of Plates (NASA SP-160, 1969) and The free vibration of rectangular plates
#: (J. Sound Vib. 31, 1973); all simply supported: λ = π²(m² + n²) exactly.
LEISSA_EDGES = {
    ("simply-supported",) * 4: [2 * math.pi**2, 5 * math.pi**2, 5 * math.pi**2, 8 * math.pi**2, 10 * math.pi**2],
    ("clamped",) * 4: [35.992, 73.413, 73.413, 108.27, 131.64],
    ("clamped", "free", "free", "free"): [3.492, 8.525, 21.43, 27.33, 31.11],
    ("simply-supported", "simply-supported", "free", "free"): [9.631, 16.13, 36.73, 38.95, 46.74],
    ("simply-supported", "free", "simply-supported", "free"): [3.369, 17.41, 19.37, 38.29, 51.32],
}
#: Rigid-body modes the edges leave: a simply supported edge alone lets the plate turn about it.
RIGID_EDGES = {("simply-supported", "free", "free", "free"): 1,
               ("simply-supported", "simply-supported", "free", "free"): 0,
               ("free",) * 4: 3, ("clamped", "free", "free", "free"): 0}


@pytest.mark.parametrize("edges", LEISSA_EDGES)
def test_edge_conditions_against_leissa(edges):
    plate = Plate(SIDE, SIDE, H, Material(RHO, E, NU), basis_size=14, edges=edges)
    f = np.asarray(_freqs(plate))
    assert plate.rigid_modes == 0 and f[0] > 0.0
    np.testing.assert_allclose(frequency_parameter(f[:5]), LEISSA_EDGES[edges], rtol=5e-3)


@pytest.mark.parametrize("edges", RIGID_EDGES)
def test_rigid_body_modes_follow_the_edges(edges):
    plate = Plate(SIDE, SIDE, H, Material(RHO, E, NU), basis_size=8, edges=edges)
    f = np.asarray(_freqs(plate))
    r = RIGID_EDGES[edges]
    assert plate.rigid_modes == r and np.sum((f / f[r]) ** 2 < 1e-8) == r
    _, coefficients = mode_coefficients(plate, 2)
    _, mass = stiffness_and_mass(plate)
    np.testing.assert_allclose(coefficients.T @ mass @ coefficients, np.eye(r + 2), atol=1e-9)


def test_an_unknown_edge_is_one_line():
    with pytest.raises(PdjaxInputError, match=r"^edge y = 0 = 'glued' is not one of 'free', 'clamped'"):
        Plate(SIDE, SIDE, H, STEEL, edges=("free", "free", "glued", "free"))


def test_three_rigid_body_modes(plain, drilled):
    for f in (plain, drilled):
        ratio = (f / f[3]) ** 2
        assert np.sum(ratio < 1e-8) == 3
        assert ratio[3] == 1.0 and np.all(np.diff(f) >= 0)


def test_basis_convergence(plain):
    lam = [frequency_parameter(np.asarray(_freqs(square(basis_size=n)))[3:11]) for n in (6, 8, 10)]
    lam.append(frequency_parameter(plain[3:11]))
    lam.append(frequency_parameter(np.asarray(_freqs(square(basis_size=14)))[3:11]))
    lam = np.array(lam)
    # Nested bases: the Ritz upper bounds decrease monotonically with N.
    assert np.all(np.diff(lam, axis=0) < 1e-9 * lam[1:])
    assert np.max(np.abs(lam[-1] / lam[-2] - 1.0)) < 1e-3


def test_analytic_scalings(plain):
    f = plain[3:11]
    np.testing.assert_allclose(np.asarray(_freqs(square(modulus=4.0 * E)))[3:11], 2.0 * f, rtol=1e-10)
    np.testing.assert_allclose(np.asarray(_freqs(square(thickness=1.7 * H)))[3:11], 1.7 * f, rtol=1e-10)
    np.testing.assert_allclose(np.asarray(_freqs(square(side=1.5 * SIDE)))[3:11], f / 1.5**2, rtol=1e-10)


def test_narrow_strip_tends_to_the_beam():
    # A narrow free strip bends anticlastically, so its first bending frequency tends to the
    # Euler–Bernoulli beam's with E (not the plate's D = E h³/12(1 − ν²)), from above.
    f = np.asarray(_freqs(Plate(1.0, 0.05, H, STEEL, basis_size=N_LEISSA)))[3]
    beam = 4.730040745**2 * math.sqrt(E * H**2 / (12.0 * RHO)) / (2.0 * math.pi)
    assert 0.0 < f / beam - 1.0 < 0.01


# --------------------------------------------------------------------------- gradients


def _paper_frequencies(thickness, modulus):
    base = paper_plate(basis_size=N_PAPER)
    plate = Plate(base.length, base.width, thickness, Material(RHO, modulus, NU), base.holes_x, base.holes_y,
                  base.line_mass_x, base.line_mass_y, basis_size=N_PAPER)
    return elastic_frequencies(plate, 8)


_paper_f = jax.jit(_paper_frequencies)
_paper_grad = jax.jit(jax.grad(lambda h, e, w: w @ _paper_frequencies(h, e), argnums=(0, 1)))


@pytest.mark.parametrize("weights", [
    [1, 0, 0, 0, 0, 0, 0, 0],  # first mode
    [0, 0, 0, 1, 1, 0, 0, 0],  # a degenerate pair, summed
    [0, 0, 0, 0, 0, 1, 0, 0],  # one member of a degenerate pair
    [0, 0, 0, 0, 0, 0, 0, 1],
], ids=["mode1", "pair45", "mode6", "mode8"])
def test_frequency_gradients_match_finite_differences(weights):
    w = jnp.asarray(weights, jnp.float64)
    g_h, g_e = (float(g) for g in _paper_grad(H, E, w))
    assert math.isfinite(g_h) and math.isfinite(g_e)
    step_h, step_e = 1e-4 * H, 1e-4 * E
    fd_h = float(w @ (_paper_f(H + step_h, E) - _paper_f(H - step_h, E))) / (2 * step_h)
    fd_e = float(w @ (_paper_f(H, E + step_e) - _paper_f(H, E - step_e))) / (2 * step_e)
    assert g_h == pytest.approx(fd_h, rel=1e-5)
    assert g_e == pytest.approx(fd_e, rel=1e-5)
    # f ∝ √E exactly (mass does not depend on E, every stiffness term ∝ E).
    assert g_e == pytest.approx(float(w @ _paper_f(H, E)) / (2 * E), rel=1e-8)


def test_degenerate_pair_gradients_are_finite_and_equal():
    g_h4 = float(_paper_grad(H, E, jnp.eye(8)[3])[0])
    g_h5 = float(_paper_grad(H, E, jnp.eye(8)[4])[0])
    assert math.isfinite(g_h4) and g_h4 == pytest.approx(g_h5, rel=1e-6)


# --------------------------------------------------------------------------- holes and particles


def test_hole_mass_is_the_line_mass(drilled):
    plate = paper_plate(basis_size=N_PAPER)
    _, M = _matrices(plate)
    # eight holes, and 16 crossings of two equal cylinders, each sharing 16R³/3 (Steinmetz)
    expected = RHO * (SIDE * SIDE * H - 8 * math.pi * R**2 * SIDE + 16 * 16 * R**3 / 3)
    assert float(M[0, 0]) == pytest.approx(expected, rel=1e-12)  # X_0Y_0 = 1: rigid translation
    assert float(plate.mass) == pytest.approx(expected, rel=1e-14)
    assert float(plate.mass) == pytest.approx(_fe_levels("plate")[-1]["mass_kg"], rel=1e-4)  # the meshed solid
    # the paper's "5.8 % of the volume" counts the crossings twice
    assert 1.0 - expected / (RHO * SIDE * SIDE * H) == pytest.approx(0.056, abs=1e-3)


def test_holes_change_frequencies_by_a_few_percent(drilled):
    solid = np.asarray(_freqs(square(basis_size=N_PAPER)))[3:11]
    change = drilled[3:11] / solid - 1.0
    assert np.all(np.abs(change) < 0.05) and np.max(np.abs(change)) > 1e-3
    # Mid-plane holes remove 5.8 % of mass but far less stiffness: frequencies rise.
    assert np.all(change > 0)


def test_deeper_holes_remove_more_stiffness(drilled):
    deep = np.asarray(_freqs(paper_plate(hole_offset=2.5e-3, basis_size=N_PAPER)))
    assert np.all(deep[3:11] < drilled[3:11])


def test_particle_line_mass_lowers_frequencies(drilled):
    mu = 0.625 * 16300.0 * math.pi * R**2  # tungsten carbide at Θ = 1, kg/m
    plate = paper_plate(line_mass=mu, basis_size=N_PAPER)
    filled = np.asarray(_freqs(plate))
    assert np.all(filled[3:11] < drilled[3:11])
    _, M = _matrices(plate)
    assert float(M[0, 0]) == pytest.approx(float(plate.mass), rel=1e-12)
    added = float(plate.mass) - float(paper_plate(basis_size=N_PAPER).mass)
    assert added == pytest.approx(8 * mu * SIDE, rel=1e-12)


def test_partial_fill_mass():
    base = paper_plate(basis_size=N_PAPER)
    holes = tuple(Hole(2 * R, SIDE, fill_start=0.0, fill_end=0.18, lateral=h.lateral) for h in base.holes_x)
    plate = Plate(SIDE, SIDE, H, STEEL, holes, base.holes_y, [0.3, 0.3, 0.3, 0.0], None, basis_size=N_PAPER)
    _, M = _matrices(plate)
    assert float(M[0, 0]) == pytest.approx(float(base.mass) + 3 * 0.3 * 0.18, rel=1e-12)


# --------------------------------------------------------------------------- mode shapes


def test_modes_are_mass_normalised_and_satisfy_the_energies():
    """Integrate T and U from ``evaluate`` on a grid and along the holes (independent of K, M)."""
    plate = paper_plate(basis_size=N_PAPER)
    f, c = _modes(plate)
    f, c = np.asarray(f), np.asarray(c)[:, 3:9]
    xg, wg = _gauss(80, SIDE)
    X, Y = np.meshgrid(xg, xg, indexing="ij")
    W2 = np.outer(wg, wg)
    w, wxx, wyy, wxy = (np.asarray(a) for a in _evaluate(plate, c, X, Y))
    D = float(plate.flexural_rigidity)
    T = RHO * H * np.sum(W2 * w**2, axis=(1, 2))
    U = D * np.sum(W2 * (wxx**2 + wyy**2 + 2 * NU * wxx * wyy + 2 * (1 - NU) * wxy**2), axis=(1, 2))
    area, second = math.pi * R**2, math.pi * R**4 / 4.0
    for hole in plate.holes_x:  # line y = b/2 + lateral
        lw, lxx, _, _ = (np.asarray(a) for a in _evaluate(plate, c, xg, 0.5 * SIDE + float(hole.lateral)))
        T -= RHO * area * np.sum(wg * lw**2, axis=1)
        U -= E * second * np.sum(wg * lxx**2, axis=1)
    for hole in plate.holes_y:  # line x = a/2 + lateral
        lw, _, lyy, _ = (np.asarray(a) for a in _evaluate(plate, c, 0.5 * SIDE + float(hole.lateral), xg))
        T -= RHO * area * np.sum(wg * lw**2, axis=1)
        U -= E * second * np.sum(wg * lyy**2, axis=1)
    for hx in plate.holes_x:  # each crossing's shared volume, removed twice above, once in the plate
        for hy in plate.holes_y:
            lw = np.asarray(_evaluate(plate, c, 0.5 * SIDE + float(hy.lateral), 0.5 * SIDE + float(hx.lateral))[0])
            T += RHO * 16 * R**3 / 3 * lw**2
    np.testing.assert_allclose(T, 1.0, rtol=1e-9)
    np.testing.assert_allclose(U, (2 * math.pi * f[3:9]) ** 2, rtol=1e-9)


def test_curvatures_are_derivatives_of_w():
    plate = square(basis_size=N_PAPER)
    _, c = _modes(plate)
    c = c[:, 3]
    x0, y0, d = 0.07, 0.19, 1e-4
    w = lambda x, y: float(_evaluate(plate, c, x, y)[0])  # noqa: E731
    _, wxx, wyy, wxy = (float(a) for a in _evaluate(plate, c, x0, y0))
    assert wxx == pytest.approx((w(x0 + d, y0) - 2 * w(x0, y0) + w(x0 - d, y0)) / d**2, rel=1e-5)
    assert wyy == pytest.approx((w(x0, y0 + d) - 2 * w(x0, y0) + w(x0, y0 - d)) / d**2, rel=1e-5)
    fd_xy = (w(x0 + d, y0 + d) - w(x0 + d, y0 - d) - w(x0 - d, y0 + d) + w(x0 - d, y0 - d)) / (4 * d**2)
    assert wxy == pytest.approx(fd_xy, rel=1e-5)


# --------------------------------------------------------------------------- validation


@pytest.mark.parametrize("make, name", [
    (lambda: Plate(0.3, 0.3, 0.0), "plate thickness"),
    (lambda: Plate(-0.3, 0.3, H), "plate length"),
    (lambda: Plate(0.3, 0.0, H), "plate width"),
    (lambda: Plate(0.3, 0.3, H, Material(RHO, E, -0.1)), "plate poisson_ratio"),
    (lambda: Plate(0.3, 0.3, H, basis_size=2), "basis_size"),
    (lambda: paper_plate(hole_offset=3.2e-3), "hole x0 wall (top/bottom)"),
    (lambda: Plate(0.3, 0.3, H, holes_y=(Hole(2 * R, 0.3, lateral=0.148),)), "hole y0 wall (side)"),
    (lambda: Plate(0.3, 0.3, H, holes_x=(Hole(2 * R, 0.31),)), "plate length - hole x0 length"),
    (lambda: Plate(0.3, 0.3, H, holes_x=(Hole(2 * R, 0.3), Hole(2 * R, 0.3, lateral=6.2e-3))),
     "wall between holes x0 and x1"),
    (lambda: Plate(0.3, 0.3, H, holes_x=(Hole(2 * R, 0.3),), line_mass_x=[-0.1]), "line_mass_x"),
])
def test_bad_inputs_name_the_parameter(make, name):
    with pytest.raises(PdjaxInputError, match=name.replace("(", r"\(").replace(")", r"\)")):
        make()


def test_poisson_ratio_upper_bound():
    with pytest.raises(PdjaxInputError, match="poisson_ratio"):
        Plate(0.3, 0.3, H, Material(RHO, E, 0.5))


def test_modes_are_the_leading_ritz_eigenpairs(plate):
    """``plate.modes(k)`` (what ``modal_system`` couples) against the full Ritz eigensolve
    ``modes(plate)`` (all N² modes, shapes evaluated independently): the same frequencies,
    exact zeros for the three rigid modes, and the same modal FRF between the paper's points
    (a sum over each repeated pair, whose basis is arbitrary)."""
    from pdjax.model.frf import modal_frf
    from pdjax.paper import PLATE_SETUP

    k = 5
    m = plate.modes(k)
    f_all, c = _modes(plate)
    keep = 3 + k
    assert np.all(np.asarray(m.omega[:3]) == 0.0)
    np.testing.assert_allclose(np.asarray(m.omega[3:]) / (2 * math.pi), np.asarray(f_all[3:keep]), rtol=1e-12)
    excitation, measurement = np.asarray(PLATE_SETUP.excitation), np.asarray(PLATE_SETUP.measurement)
    phi_e = _evaluate(plate, c[:, :keep], *excitation)[0]
    phi_m = _evaluate(plate, c[:, :keep], *measurement[1])[0]
    omega = jnp.concatenate([jnp.zeros(3), 2 * math.pi * f_all[3:keep]])
    zeta = jnp.full(keep, 1e-3)
    freqs = jnp.arange(300.0, 2000.0, 1.0)
    reference = modal_frf(freqs, omega, zeta, phi_m, phi_e)
    h = modal_frf(freqs, m.omega, zeta, plate.deflection(m, measurement[1]), plate.deflection(m, excitation))
    assert float(jnp.max(jnp.abs(h - reference) / jnp.abs(reference))) < 1e-8


def test_default_points_of_a_clamped_plate_see_every_mode():
    """Off the free plate's fractions: no default point on a clamped edge or a nodal line."""
    plate = Plate(SIDE, 0.8 * SIDE, H, STEEL, basis_size=8, edges=("clamped", "free", "clamped", "free"))
    setup = plate.default_setup()
    points = np.concatenate([np.asarray(setup.excitation)[None], np.asarray(setup.measurement)])
    _, coefficients = mode_coefficients(plate, 8)
    w = np.abs(np.asarray(_evaluate(plate, coefficients, points[:, 0], points[:, 1])[0]))
    peak = np.abs(np.asarray(_evaluate(plate, coefficients, *np.meshgrid(np.linspace(0, SIDE, 31),
                                                                          np.linspace(0, 0.8 * SIDE, 31)))[0]))
    assert np.all(w >= 0.05 * peak.reshape(8, -1).max(axis=1)[:, None])
    assert len({tuple(p) for p in np.round(points, 6)}) == 5


def _fe_result(name):
    import json
    import pathlib

    path = pathlib.Path(__file__).resolve().parents[2] / "validation" / "fe" / "results" / f"{name}.json"
    return json.loads(path.read_text())


def _fe_plate(name):
    return np.array(_fe_result(name)["elastic_hz"][:8])


def _fe_levels(name):
    return _fe_result(name)["levels"]


def test_the_kirchhoff_plate_against_the_solid_fe_model():
    """The paper's plate (Kirchhoff, strip-model holes) against the converged 3-D solid FE model
    of the drilled plate: 1.6–5.6 % high (the solid plate 1.0–4.2 %: the shear and rotary
    inertia Kirchhoff theory leaves out at a/h = 23; the strip holes another 0.6–1.5 %)."""
    f = np.asarray(_freqs(paper_plate(basis_size=N_LEISSA)))[3:11]
    ratio = f / _fe_plate("plate")
    assert np.all(ratio > 1.0) and np.all(ratio < 1.06), ratio


def _mindlin_pinned(m, n, a, b, h, material):
    """Lowest ω (rad/s) of mode (m, n) of a simply supported Mindlin plate: the 3 × 3 problem of
    w ∝ sin sin, ψ_x ∝ cos sin, ψ_y ∝ sin cos (κ = 5/6)."""
    from scipy.linalg import eigh

    e, nu, rho = (float(v) for v in (material.youngs_modulus, material.poisson_ratio, material.density))
    d, s = e * h**3 / (12 * (1 - nu**2)), 5 / 6 * e / (2 * (1 + nu)) * h
    kx, ky = m * math.pi / a, n * math.pi / b
    k = np.array([[s * (kx**2 + ky**2), -s * kx, -s * ky],
                  [-s * kx, d * (kx**2 + 0.5 * (1 - nu) * ky**2) + s, 0.5 * d * (1 + nu) * kx * ky],
                  [-s * ky, 0.5 * d * (1 + nu) * kx * ky, d * (ky**2 + 0.5 * (1 - nu) * kx**2) + s]])
    return math.sqrt(eigh(k, np.diag([rho * h, rho * h**3 / 12, rho * h**3 / 12]), eigvals_only=True)[0])


def test_mindlin_plate_is_the_exact_simply_supported_solution():
    """A thick simply supported plate (a/h = 10): the Ritz modes on the beam functions and
    their slopes equal the closed-form Mindlin frequencies; Kirchhoff's are 4–12 % higher."""
    plate = Plate(0.3, 0.2, 0.03, STEEL, basis_size=6, edges="simply-supported", theory="mindlin")
    f = np.sort(np.asarray(_freqs(plate)))[:5]
    exact = np.sort([_mindlin_pinned(m, n, 0.3, 0.2, 0.03, STEEL) / (2 * math.pi)
                     for m in range(1, 5) for n in range(1, 5)])[:5]
    np.testing.assert_allclose(f, exact, rtol=1e-8)
    kirchhoff = np.asarray(_freqs(Plate(0.3, 0.2, 0.03, STEEL, basis_size=6, edges="simply-supported")))[:5]
    assert np.all(kirchhoff > 1.04 * f)


def test_mindlin_tends_to_kirchhoff_for_a_thin_plate():
    """A 1 mm free square plate (a/h = 300): Mindlin's frequencies within 0.3 % of Kirchhoff's on
    the same beam functions, and below them — up to 0.17 % on the twisting modes, the Kirchhoff
    basis's own excess (it forces w_xx = 0 at a free edge; Mindlin's rotations do not)."""
    thin = (0.3, 0.3, 1e-3, Material(RHO, E, NU))
    f_m = np.asarray(_freqs(Plate(*thin, basis_size=8, theory="mindlin")))[3:11]
    f_k = np.asarray(_freqs(Plate(*thin, basis_size=8)))[3:11]
    np.testing.assert_allclose(f_m, f_k, rtol=3e-3)
    assert np.all(f_m <= f_k * (1 + 1e-9))


def _mindlin_paper_plate(holes=True, basis_size=12):
    base = paper_plate(basis_size=basis_size)
    return Plate(base.length, base.width, base.thickness, Material(RHO, E, NU), *((base.holes_x, base.holes_y)
                 if holes else ((), ())), basis_size=basis_size, theory="mindlin")


def test_mindlin_plate_against_the_solid_fe_model():
    """Mindlin's plate on 12 × 12 functions (a structure file's basis) against the converged 3-D
    solid FE model, modes 1–8: the undrilled plate within 0.25 % (the free edges' moment and
    boundary-layer functions of ``rotation_basis``; without them +0.9 … +1.3 %), the drilled one
    within 1 % (+0.47 … +0.86 %: the holes as lines of what their material carried)."""
    solid = np.asarray(_freqs(_mindlin_paper_plate(holes=False)))
    np.testing.assert_allclose(solid[:3], 0.0, atol=1e-2)
    np.testing.assert_allclose(solid[3:11], _fe_plate("plate_solid"), rtol=2.5e-3)
    drilled = np.asarray(_freqs(_mindlin_paper_plate()))[3:11]
    np.testing.assert_allclose(drilled, _fe_plate("plate"), rtol=1e-2)
    assert np.all(drilled > _fe_plate("plate"))  # a Ritz model: an upper bound, the holes' series compliance missing


def test_rotation_basis_derivatives_match_autodiff():
    """``rotation_basis``'s derivatives (normal and tangential, with each end free, clamped or
    pinned) equal forward-mode derivatives of its functions."""
    from pdjax.structures.plate import rotation_basis

    x = jnp.linspace(0.0, SIDE, 7)
    for ends in (("free", "free"), ("clamped", "free"), ("free", "pinned")):
        values = rotation_basis(x, SIDE, 5, ends, 4e-3)
        for f, df in ((0, 1), (2, 3)):
            auto = jax.vmap(jax.jacfwd(lambda t, f=f, e=ends: rotation_basis(t, SIDE, 5, e, 4e-3)[f]), out_axes=1)(x)
            np.testing.assert_allclose(values[df], auto, rtol=1e-9, atol=1e-9 * float(jnp.max(jnp.abs(auto))))
        # a held end holds the tangential rotation: every tangential function vanishes there
        for end, at in ((0, 0), (1, -1)):
            if ends[end] != "free":
                np.testing.assert_allclose(values[2][:, at], 0.0, atol=1e-12)


def test_mindlin_rigid_modes_carry_no_strain_energy():
    """The free Mindlin plate's rigid modes (w and ψ = ∇w) have zero strain energy and unit mass."""
    plate = _mindlin_paper_plate(basis_size=6)
    K, M = _matrices(plate)
    _, c = mode_coefficients(plate, 2)
    rigid = c[:, :3]
    np.testing.assert_allclose(rigid.T @ M @ rigid, np.eye(3), atol=1e-10)
    assert float(jnp.max(jnp.abs(rigid.T @ K @ rigid))) < 1e-8 * float(jnp.max(jnp.abs(c[:, 3:].T @ K @ c[:, 3:])))


def test_an_unknown_plate_theory_is_one_line():
    with pytest.raises(PdjaxInputError, match=r"^theory = 'reissner' is not one of 'kirchhoff', 'mindlin'"):
        Plate(SIDE, SIDE, H, STEEL, theory="reissner")


def test_mindlin_frequency_gradient_matches_central_differences():
    """∂f/∂h of a clamped–free Mindlin plate's first elastic mode (no repeated pair): autodiff
    equals central differences at two step sizes."""
    from helpers import central_difference

    def first(h):
        plate = Plate(SIDE, 0.8 * SIDE, h, STEEL, basis_size=6, edges=("clamped", "free", "free", "free"),
                      theory="mindlin")
        return _freqs(plate)[0]

    grad = float(jax.grad(first)(jnp.asarray(H)))
    assert math.isfinite(grad) and grad > 0
    for step in (1e-6, 1e-7):
        assert grad == pytest.approx(central_difference(first, H, step), rel=1e-5)


def test_holes_a_diameter_apart_in_depth_share_no_volume():
    """An x-hole 4 mm above the mid-plane and a y-hole 4 mm below (8 mm apart, > 6 mm) do not
    meet: the empty mass is the solid's less both holes, also when computed under jit."""
    x = Hole(2 * R, SIDE, offset=4e-3, lateral=0.0)
    y = Hole(2 * R, SIDE, offset=-4e-3, lateral=0.0)
    plate = Plate(SIDE, SIDE, 0.02, Material(RHO, E, NU), (x,), (y,), basis_size=4)
    expected = RHO * (SIDE * SIDE * 0.02 - 2 * math.pi * R**2 * SIDE)
    assert float(plate.empty_mass) == pytest.approx(expected, rel=1e-12)
    assert float(eqx.filter_jit(lambda p: p.empty_mass)(plate)) == pytest.approx(expected, rel=1e-12)
    _, M = _matrices(plate)
    assert float(M[0, 0]) == pytest.approx(expected, rel=1e-12)
