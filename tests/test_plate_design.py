"""Plate design optimisation (pdjax.tasks.plate_design, pdjax.app.plate_study): gradients against finite
differences, finite gradients at the box's edges (Θ = 1, empty and full-length fills),
feasibility by construction, the traced system equal to ``plate_system`` at the paper's
arrangements, exact resume, the time-domain check, the CLI study (its config errors: test_design.py).

Small models only: Ritz basis 6, eight modes, one sphere per hole, two shear nodes, 4 Hz lines,
one pass of the shear linearisation.
"""

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import run_study
from jax.flatten_util import ravel_pytree

from pdjax.tasks import design
from pdjax.tasks import plate_design as pd
from pdjax.bed.material import TUNGSTEN_CARBIDE
from pdjax.bed.packing import ParticleBed
from pdjax.model.plate_system import particle_mass, plate_system

SMALL = {"basis_size": 6, "num_modes": 8, "spheres_per_hole": 1, "shear_nodes": 2, "resolution_hz": 4.0,
         "iterations": 1}
WC = design.as_material("tungsten_carbide")


@pytest.fixture(scope="module")
def problem():
    return pd.plate_problem(**SMALL)


@pytest.fixture(scope="module")
def objective(problem):
    return design.rms_accelerance(band=(problem.bands[0][1], float(problem.freqs[-1])), point=1)


LR = 0.2


@pytest.fixture(scope="module")
def step(problem, objective):
    """The optimiser's compiled step (shared with the resume test: one compilation)."""
    return design.make_step(problem, design.loss_from(*objective), "adam", LR, key=objective)


def value_and_grad(step, d):
    """Loss and the gradient the optimiser sees: Adam's first moment after one step from
    its zero state is (1 − β1)·g = 0.1·g (zero if the gradient was not finite)."""
    optimiser, run_step, _ = step
    _, state, value = run_step(d, optimiser.init(d), WC)
    return float(value), ravel_pytree(state[0].mu)[0] / 0.1


def test_gradient_matches_central_differences_and_is_finite_at_edges(problem, step):
    """d(ln RMS accelerance)/d(design leaves) through the mass-budget bisection, the traced
    crossings and spheres and the linearised FRF, against central differences; and finite
    gradients at Θ → 1, empty holes (σ underflows: extent exactly 0) and full-length fills."""
    d0 = pd.PlateDesign.random(problem.holes, [3], 1.0)
    value, g = value_and_grad(step, d0)
    flat, unravel = ravel_pytree(d0)
    v = np.random.default_rng(0).standard_normal(flat.shape)
    v /= np.linalg.norm(v)
    h = 1e-5
    fd = (value_and_grad(step, unravel(flat + h * v))[0] - value_and_grad(step, unravel(flat - h * v))[0]) / (2 * h)
    assert math.isfinite(value) and abs(float(g @ v) - fd) <= 1e-5 * max(abs(fd), 1e-2), (float(g @ v), fd)
    n = problem.holes
    for packing, length, position in ((40.0, 40.0, 40.0), (40.0, -800.0, -40.0), (-40.0, 40.0, 0.0)):
        edge = pd.PlateDesign(jnp.asarray(40.0), jnp.full(n, packing), jnp.full(n, length).at[0].set(2.0),
                              jnp.full(n, position))
        value, g = value_and_grad(step, edge)
        assert math.isfinite(value) and np.all(np.isfinite(g)) and np.any(g != 0), (packing, length, g)
    p = pd.to_physical(pd.PlateDesign(jnp.asarray(40.0), jnp.full(n, 40.0), jnp.full(n, -800.0), jnp.zeros(n)),
                       problem, WC)
    assert np.all(np.asarray(p.fill_end - p.fill_start) == 0.0) and float(p.packing[0]) > 1 - 1e-8


def test_constraints_hold_for_random_unconstrained_designs(problem):
    """Property: any unconstrained point (extreme ones included) maps to a feasible design:
    mass ≤ budget (binding when too heavy), extents inside the holes, Θ in [Θ_min, 1]."""
    to_phys = jax.jit(lambda d: pd.to_physical(d, problem, WC))
    mass = jax.jit(lambda p: pd.particle_mass(p, problem, WC))
    problem = dataclasses.replace(problem, mass_budget=0.2)  # binds for about half the draws
    rng = np.random.default_rng(11)
    binding = 0
    for trial in range(24):
        d = pd.PlateDesign.random(problem.holes, [5, trial], [0.3, 1.0, 5.0, 40.0][trial % 4])
        if trial % 6 == 0:
            d = jax.tree.map(lambda x: jnp.sign(jnp.asarray(rng.standard_normal(x.shape))) * 60.0, d)
        p = to_phys(d)
        m = float(mass(p))
        assert m <= problem.mass_budget
        binding += float(p.mass_scale) < 1.0
        assert 0.999 * problem.mass_budget < m or float(p.mass_scale) == 1.0
        assert np.all(np.asarray(p.fill_start) >= 0.0) and np.all(np.asarray(p.fill_end) <= problem.length)
        assert np.all(np.asarray(p.fill_end - p.fill_start) >= 0.0)
        assert np.all(np.asarray(p.packing) >= problem.packing_min) and np.all(np.asarray(p.packing) <= 1.0)
        lo, hi = problem.diameter_range
        assert lo <= float(p.diameter) <= hi
    assert binding >= 3
    rows = pd.constraints(p, problem, WC)  # the reported list agrees (last design)
    assert rows and all(r["satisfied"] for r in rows)


@pytest.mark.parametrize("arrangement", ["full", "partial"])
def test_traced_system_equals_plate_system_at_the_papers_arrangements(problem, arrangement):
    """Masses equal to rounding; every sphere and shear array of the filled holes equal to
    1e-9 (the 1 µm extent floor changes a real fill by (1 µm/ℓ)²/2); the empty holes of
    the partial arrangement carry spheres of ≤ 0.3 mg in total."""
    physical = pd.paper_physical(problem, arrangement)
    sys = eqx.filter_jit(pd.system)(physical, problem, WC)
    plate = problem.modes.plate
    ref = plate_system(plate, ParticleBed(TUNGSTEN_CARBIDE, 0.5e-3, 1.0), arrangement, num_modes=problem.num_modes,
                       spheres_per_hole=problem.spheres_per_hole, shear_nodes=problem.shear_nodes)
    if arrangement == "partial":  # plate_system gives a 4/5 fill round(0.8 × spheres) spheres: 1 here too
        assert ref.num_spheres == 6
    mass = float(pd.particle_mass(physical, problem, WC))
    assert mass == pytest.approx(float(particle_mass(ref)), rel=1e-13)
    assert mass == pytest.approx(0.6678 if arrangement == "full" else 0.4016, abs=1e-4)
    filled = np.flatnonzero(np.asarray(physical.fill_end - physical.fill_start) > 0)
    c = problem.spheres_per_hole
    spheres = np.concatenate([np.arange(i * c, (i + 1) * c) for i in filled])
    nodes = np.concatenate([np.arange(i * problem.shear_nodes, (i + 1) * problem.shear_nodes) for i in filled])
    for name, idx in (("sphere_mass", spheres), ("sphere_stiffness", spheres), ("sphere_gap", spheres),
                      ("sphere_alpha", spheres), ("shear_weight", nodes), ("layer_spacing", nodes)):
        np.testing.assert_allclose(np.asarray(getattr(sys, name))[idx], np.asarray(getattr(ref, name)), rtol=1e-9)
    # mode shapes enter through sums over modes (a repeated pair's basis and the signs are
    # arbitrary and differ between the two eigensolver calls): compare those Gram matrices
    pairs = (("phi_spheres", spheres, "phi_spheres", spheres), ("psi_shear", nodes, "psi_shear", nodes),
             ("phi_spheres", spheres, "psi_shear", nodes))
    for a_name, ia, b_name, ib in pairs:
        a = np.asarray(getattr(sys, a_name))[:, ia].T @ np.asarray(getattr(sys, b_name))[:, ib]
        b = np.asarray(getattr(ref, a_name)).T @ np.asarray(getattr(ref, b_name))
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9 * np.abs(b).max())
    np.testing.assert_allclose(np.asarray(sys.omega), np.asarray(ref.omega), rtol=1e-12)
    empty = np.setdiff1d(np.arange(problem.holes), filled)
    assert float(np.sum(np.asarray(sys.sphere_mass)[empty])) <= 3e-7 * len(empty)


def test_resume_equals_uninterrupted(problem, objective, step, tmp_path):
    kwargs = dict(materials=("tungsten_carbide",), steps=2, num_starts=2, seed=5, learning_rate=LR,
                  checkpoint_every=1, config={"plate": 1}, progress=lambda s: None)
    full = design.run(problem, objective, checkpoint=str(tmp_path / "a.npz"), **kwargs)
    path = str(tmp_path / "b.npz")
    assert design.run(problem, objective, checkpoint=path, stop_after=3, **kwargs) is None  # in the 2nd run
    resumed = design.run(problem, objective, checkpoint=path, resume=True, **kwargs)
    assert full["runs"][0]["loss"] < full["runs"][0]["history"][0]  # improves
    for a, b in zip(full["runs"], resumed["runs"]):
        assert a["history"] == b["history"]
        for x, y in zip(jax.tree.leaves(a["design"]), jax.tree.leaves(b["design"])):
            np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=0, atol=1e-12)


def test_budget_scale_is_exact_and_lower_budget_binds(problem):
    """The bisected scale meets a binding budget to 1e-9 relative, from below."""
    tight = dataclasses.replace(problem, mass_budget=0.1)
    p = pd.to_physical(pd.PlateDesign.zeros(problem.holes), tight, WC)
    m = float(pd.particle_mass(p, tight, WC))
    assert 0.1 * (1 - 1e-9) < m <= 0.1 and 0 < float(p.mass_scale) < 1



@pytest.mark.slow
def test_time_domain_check_agrees_with_the_linearised_route(problem, objective):
    """The study's time-domain re-evaluation (simulated test of the same traced system, H1 at
    point #2) against the optimiser's linearised route on the same lines, arrangement 2 at the
    test level: the band-RMS accelerance within 5 % (docs/MODEL.md §15.1: 1–2 % at the
    default size)."""
    from pdjax.model.linear import linear_frf
    from pdjax.app.plate_study import _time_domain

    value_fn, _ = objective
    physical = pd.paper_physical(problem, "partial")
    zeta, freqs, simulated, out = _time_domain(problem, physical, WC, value_fn)
    lines = out.freqs[1:]  # not 0 Hz
    frf = linear_frf(pd.system(physical, problem, WC), lines, force_rms=problem.force_rms,
                     band_hz=problem.band_hz, iterations=6)  # converged (the small problem uses 1 pass)
    linear = float(value_fn(dataclasses.replace(out, freqs=lines, accelerance=frf)))
    assert len(zeta) == len(freqs) == 5
    assert abs(simulated / linear - 1) < 0.05, (simulated, linear)


@pytest.mark.slow
def test_cli_plate_study_writes_every_output_with_constraint_margins(tmp_path, capsys):
    """``pdjax optimise`` on a plate configuration end to end (tiny model, one step): the
    result files, every constraint satisfied with its margin, the paper's arrangements."""
    _, record = run_study('structure = "plate"\nmaterials = ["tungsten_carbide"]\nsteps = 1\nstarts = 1\n'
                          + "".join(f"{k} = {v}\n" for k, v in SMALL.items() if k != "iterations")  # not a key
                          + "time_domain = false\n", tmp_path, capsys)
    best = record["optimum"]
    assert record["structure"] == "plate" and record["all_constraints_satisfied"]
    assert all(c["margin"] >= 0 for c in best["constraints"])
    assert best["particle_mass_kg"] <= record["problem"]["mass_budget_kg"]
    assert set(record["paper_arrangements"]) == {"full", "partial"} and len(best["zeta"]) == 8
    assert record["improvement_factor_time_domain"] is None
