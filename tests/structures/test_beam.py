"""The beam's boundary conditions against the classical beam functions."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

from pdjax._validate import PdjaxInputError
from pdjax.bed.material import STEEL
from pdjax.structures.beam import BOUNDARIES, Beam, Section, bending_shapes

#: β_n L of the classical Euler–Bernoulli beam functions (Blevins, Formulas for Natural
#: Frequency and Mode Shape, Table 8-1), modes 1–5.
CLASSICAL = {
    "free-free": (4.73004074, 7.85320462, 10.9956078, 14.1371655, 17.2787597),
    "clamped-free": (1.87510407, 4.69409113, 7.85475744, 10.9955407, 14.1371684),
    "pinned-pinned": tuple(n * math.pi for n in range(1, 6)),
    "clamped-clamped": (4.73004074, 7.85320462, 10.9956078, 14.1371655, 17.2787597),
}
LENGTH = 0.4


def _beam(boundary):
    return Beam(LENGTH, Section(0.04, 0.02), STEEL, boundary=boundary)


@pytest.mark.parametrize("boundary", BOUNDARIES)
def test_frequencies_are_the_classical_roots(boundary):
    beam = _beam(boundary)
    ei, mu = float(beam.bending_stiffness), float(beam.mass_per_length)
    analytic = np.array(CLASSICAL[boundary]) ** 2 / (2 * math.pi * LENGTH**2) * math.sqrt(ei / mu)
    modes = beam.modes(5)
    assert beam.rigid_modes == (2 if boundary == "free-free" else 0)
    np.testing.assert_array_equal(np.asarray(modes.omega[:beam.rigid_modes]), 0.0)
    np.testing.assert_allclose(np.asarray(modes.omega[beam.rigid_modes:]) / (2 * math.pi), analytic, rtol=1e-7)


@pytest.mark.parametrize("boundary", BOUNDARIES)
def test_shapes_meet_their_end_conditions_and_are_orthonormal(boundary):
    """φ, φ′, φ″ (and φ‴ by a central difference of φ″) vanish where the end conditions say;
    ∫φ_iφ_j = L δ_ij and the Rayleigh quotient ∫φ″²/∫φ² = β⁴ by Gauss–Legendre quadrature."""
    ends, count = BOUNDARIES[boundary], 5
    phi0, dphi0, ddphi0 = (np.asarray(a) for a in bending_shapes(jnp.array([0.0, LENGTH]), LENGTH, count, ends))
    h = 1e-6
    third = (np.asarray(bending_shapes(jnp.array([h, LENGTH + h]), LENGTH, count, ends)[2])
             - np.asarray(bending_shapes(jnp.array([-h, LENGTH - h]), LENGTH, count, ends)[2])) / (2 * h)
    bl = np.array(CLASSICAL[boundary])
    beta = bl / LENGTH
    # dimensionless derivatives L^p φ^(p), of order (βL)^p at their peaks
    derivative = {0: phi0, 1: dphi0 * LENGTH, 2: ddphi0 * LENGTH**2, 3: third * LENGTH**3}
    vanish = {"free": (2, 3), "clamped": (0, 1), "pinned": (0, 2)}
    for side, end in enumerate(ends):
        for p in vanish[end]:
            tol = 1e-9 if p < 3 else 1e-4  # the difference quotient's error
            assert np.all(np.abs(derivative[p][:, side]) < tol * bl**p), (end, p)
    xi, w = np.polynomial.legendre.leggauss(200)
    x = 0.5 * LENGTH * (xi + 1.0)
    phi, _, ddphi = (np.asarray(a) for a in bending_shapes(jnp.asarray(x), LENGTH, count, ends))
    gram = (phi * 0.5 * LENGTH * w) @ phi.T
    np.testing.assert_allclose(gram, LENGTH * np.eye(count), atol=1e-9 * LENGTH)
    quotient = np.sum(ddphi**2 * w, axis=1) / np.sum(phi**2 * w, axis=1)
    np.testing.assert_allclose(quotient ** 0.25, beta, rtol=1e-7)


def test_an_unknown_boundary_is_one_line():
    with pytest.raises(PdjaxInputError, match=r"^boundary = 'fixed-free' is not one of 'free-free', 'clamped-free'"):
        _beam("fixed-free")


@pytest.mark.parametrize("boundary", ["clamped-free", "pinned-pinned", "clamped-clamped"])
def test_default_test_points_avoid_the_nodes(boundary):
    """The default force and response points see every one of modes 1–5 (|φ| ≥ 0.1 of its peak)."""
    beam = _beam(boundary)
    setup = beam.default_setup()
    points = jnp.concatenate([setup.excitation[None], setup.measurement])
    phi = np.abs(np.asarray(bending_shapes(points, LENGTH, 5, BOUNDARIES[boundary])[0]))
    assert phi.min() > 0.1 * 2.0
    assert len(set(np.round(np.asarray(points), 6))) == 4


def _timoshenko_pinned(n, length, b, h, material=STEEL):
    """The n-th bending frequency of a simply supported Timoshenko beam, Hz: the lower root in
    ω² of (κGA k² − ρAω²)(EI k² + κGA − ρIω²) = (κGA k)², k = nπ/L (w ∝ sin kx, ψ ∝ cos kx)."""
    from scipy.optimize import brentq

    from pdjax.structures.beam import shear_coefficient

    e, nu, rho = float(material.youngs_modulus), float(material.poisson_ratio), float(material.density)
    a, i = b * h, b * h**3 / 12
    kga = shear_coefficient(nu) * e / (2 * (1 + nu)) * a
    k = n * math.pi / length

    def det(w):
        return (kga * k**2 - rho * a * w**2) * (e * i * k**2 + kga - rho * i * w**2) - (kga * k) ** 2

    return brentq(det, 1e-3, k**2 * math.sqrt(e * i / (rho * a)) * 1.0001) / (2 * math.pi)


def test_timoshenko_beam_is_the_exact_simply_supported_solution():
    """A stocky beam (L/h = 8): the Ritz modes on the beam functions equal the closed-form
    Timoshenko frequencies, 2.5–32 % below Euler–Bernoulli's, more so the higher the mode."""
    beam = Beam(0.16, Section(0.04, 0.02), STEEL, boundary="pinned-pinned", theory="timoshenko")
    f = np.asarray(beam.modes(5).omega) / (2 * math.pi)
    exact = [_timoshenko_pinned(n, 0.16, 0.04, 0.02) for n in range(1, 6)]
    np.testing.assert_allclose(f, exact, rtol=1e-8)
    euler = np.asarray(Beam(0.16, Section(0.04, 0.02), STEEL, boundary="pinned-pinned").modes(5).omega) / (2 * math.pi)
    assert np.all(f < 0.98 * euler) and np.all(np.diff(f / euler) < 0)


@pytest.mark.parametrize("boundary", BOUNDARIES)
def test_timoshenko_tends_to_euler_bernoulli_for_a_slender_beam(boundary):
    """L/h = 500: shear and rotary inertia change the first five modes by < 0.1 %; the shapes are
    mass-normalised (∫ρA w² → 1) and the rigid modes exact."""
    section = Section(0.04, 0.002)
    thin = Beam(1.0, section, STEEL, boundary=boundary, theory="timoshenko")
    euler = Beam(1.0, section, STEEL, boundary=boundary)
    f_t, f_e = (np.asarray(b.modes(5).omega) for b in (thin, euler))
    r = thin.rigid_modes
    np.testing.assert_array_equal(f_t[:r], 0.0)
    np.testing.assert_allclose(f_t[r:], f_e[r:], rtol=1e-3)
    assert np.all(f_t[r:] <= f_e[r:] * (1 + 1e-9))
    xi, w = np.polynomial.legendre.leggauss(300)
    x = 0.5 * (xi + 1.0)
    shapes, _ = thin._shapes(thin.modes(5), jnp.asarray(x))
    np.testing.assert_allclose(np.sum(np.asarray(shapes) ** 2 * 0.5 * w, axis=1) * float(thin.mass_per_length),
                               1.0, atol=2e-3)


def test_an_unknown_theory_is_one_line():
    with pytest.raises(PdjaxInputError, match=r"^theory = 'reissner' is not one of 'euler-bernoulli', 'timoshenko'"):
        Beam(0.5, Section(0.05, 0.015), theory="reissner")


# --------------------------------------------------------------------------- against the finite-element reference

FE_RESULTS = __import__("pathlib").Path(__file__).resolve().parents[2] / "validation" / "fe" / "results"


def _fe(name, key="bending_hz"):
    import json

    return np.array(json.loads((FE_RESULTS / f"{name}.json").read_text())[key])


def test_the_drilled_paper_beam_as_timoshenko_matches_the_solid_fe_model():
    """Modes 1–6 of the paper's drilled beam at the nominal modulus: the Timoshenko model within
    0.2 % of the converged 3-D solid FE model that resolves the holes (validation/fe); the
    Euler–Bernoulli model is 0.4–6.8 % high."""
    from pdjax.paper.specimens import paper_beam

    fe = _fe("beam")
    timoshenko = paper_beam(theory="timoshenko")
    f = np.asarray(timoshenko.modes(6).omega)[2:] / (2 * math.pi)
    np.testing.assert_allclose(f, fe, rtol=2e-3)
    euler = paper_beam(modulus_scale=1.0)
    f_eb = np.asarray(euler.modes(6).omega)[2:] / (2 * math.pi)
    assert np.all(f_eb / fe - 1 > 0.003) and f_eb[-1] / fe[-1] - 1 > 0.06


def test_a_user_cantilever_with_holes_matches_the_solid_fe_model():
    """The 400 × 40 × 20 mm cantilever with two 6 mm holes (the structure-file example's
    geometry): Timoshenko within 1 % of FE at modes 1–6 (Euler–Bernoulli: up to 14 % high)."""
    from pdjax.bed.material import Material
    from pdjax.bed.packing import Hole

    holes = tuple(Hole(6e-3, 0.4, lateral=s) for s in (-10e-3, 10e-3))
    beam = Beam(0.4, Section(0.04, 0.02, holes), Material(7800.0, 2e11, 0.3), boundary="clamped-free",
                theory="timoshenko")
    f = np.asarray(beam.modes(6).omega) / (2 * math.pi)
    np.testing.assert_allclose(f, _fe("cantilever"), rtol=1e-2)


@pytest.mark.parametrize("boundary", ["free-free", "clamped-free"])
def test_timoshenko_frequency_gradient_matches_central_differences(boundary):
    """∂(Σ f_k)/∂h of the Timoshenko beam (modes 1–4, a drilled section): autodiff equals central
    differences at two step sizes, and is finite."""
    import jax
    from helpers import central_difference

    from pdjax.bed.packing import Hole

    def total(h):
        section = Section(0.04, h, (Hole(6e-3, 0.4, lateral=-10e-3), Hole(6e-3, 0.4, lateral=10e-3)))
        beam = Beam(0.4, section, STEEL, boundary=boundary, theory="timoshenko")
        return jnp.sum(beam.modes(4).omega[beam.rigid_modes:])

    h0 = 0.02
    grad = float(jax.grad(total)(jnp.asarray(h0)))
    assert math.isfinite(grad) and grad > 0
    for step in (1e-5, 1e-6):
        assert grad == pytest.approx(central_difference(total, h0, step), rel=1e-5)
