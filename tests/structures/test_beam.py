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
