"""Design optimisation (pdjax.tasks.design, pdjax.app.study, ``pdjax optimise``): gradients, feasibility
by construction, exact resume, improvement, config errors, finite gradients at the edges.

Small models only: two holes, five modes, one sphere per hole, four shear nodes, 2 Hz lines.
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import run_study

from pdjax.tasks import design
from pdjax.structures.beam import paper_beam
from pdjax.app.cli import main
from pdjax.bed.material import TUNGSTEN_CARBIDE
from pdjax.bed.packing import ParticleBed
from pdjax.model.simulate import modal_system


@pytest.fixture(scope="module")
def problem():
    return design.beam_problem(holes=2, num_modes=5, spheres_per_hole=1, shear_nodes=4, resolution_hz=2.0)


@pytest.fixture(scope="module")
def objective():
    return design.min_damping(modes=(1, 2, 3, 4, 5), tau=0.05)


@pytest.fixture(scope="module")
def value_and_grad(problem, objective):
    loss = design.loss_from(*objective)
    return eqx.filter_jit(jax.value_and_grad(lambda d, m: loss(design.evaluate(d, problem, m))))


WC = design.as_material("tungsten_carbide")


def test_one_bed_per_hole_equals_shared_bed():
    beam = paper_beam()
    bed = ParticleBed(TUNGSTEN_CARBIDE, 0.3e-3, 0.9)
    a = modal_system(beam, bed, num_modes=3, spheres_per_hole=1, shear_nodes=4)
    b = modal_system(beam, (bed,) * 3, num_modes=3, spheres_per_hole=1, shear_nodes=4)
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    with pytest.raises(ValueError, match="2 beds given for 3 holes"):
        modal_system(beam, (bed, bed), num_modes=3)


@pytest.mark.parametrize("name", ["tungsten_carbide", "stainless_steel", "aluminium"])
def test_constraints_hold_for_random_unconstrained_designs(name):
    """Property: any unconstrained point (including extreme ones) maps to a feasible design,
    and the structure and beds build eagerly (their own range checks pass)."""
    problem = design.beam_problem(holes=3)
    material = design.as_material(name)
    to_phys = jax.jit(lambda d: design.to_physical(d, problem, material))
    rng = np.random.default_rng(123)
    for trial in range(60):
        scale = [0.1, 1.0, 5.0, 40.0][trial % 4]
        d = design.Design.random(3, [7, trial], scale)
        if trial % 10 == 0:  # every leaf saturated at a corner of the box
            d = jax.tree.map(lambda x: jnp.sign(jnp.asarray(rng.standard_normal(x.shape))) * 60.0, d)
        physical = to_phys(d)
        rows = design.constraints(physical, problem, material)
        bad = [r for r in rows if not r["satisfied"]]
        assert not bad, bad
        design.build(physical, problem, material)  # Section/Hole/ParticleBed checks, eagerly


def test_mass_budget_binds_at_full_fill():
    problem = design.beam_problem(holes=3)  # 15 % of 2.594 kg = 389 g < 432 g of a full WC fill
    full = design.Design(jnp.zeros(()), jnp.full(3, 30.0), jnp.full(3, 30.0), jnp.zeros(3), jnp.zeros(3),
                         jnp.zeros(4))
    physical = design.to_physical(full, problem, WC)
    mass = float(design.particle_mass(physical, problem, WC))
    assert 0.98 * problem.mass_budget < mass <= problem.mass_budget
    assert float(physical.mass_scale) < 1.0


@pytest.mark.slow
def test_gradient_matches_central_differences_and_is_finite_at_edges(problem, value_and_grad):
    """Gradient of the objective through to_physical → Section/beds → modal_system →
    linear FRF → half-power fit, against central differences along random directions; and
    finite gradients at Θ → 1 and fills reaching both hole ends."""
    d0 = design.Design.random(problem.holes, [3], 0.5)
    value, grad = value_and_grad(d0, WC)
    assert math.isfinite(float(value))
    rng = np.random.default_rng(0)
    flat, unravel = jax.flatten_util.ravel_pytree(d0)
    g = jax.flatten_util.ravel_pytree(grad)[0]
    for _ in range(2):
        v = rng.standard_normal(flat.shape)
        v /= np.linalg.norm(v)
        h = 1e-5
        fp = float(value_and_grad(unravel(flat + h * v), WC)[0])
        fm = float(value_and_grad(unravel(flat - h * v), WC)[0])
        fd = (fp - fm) / (2 * h)
        assert abs(float(g @ v) - fd) <= 1e-4 * max(abs(fd), 1e-2), (float(g @ v), fd)
    # edges: Θ → 1, fill from 0 to L (length saturated, position both ways), diameter at both ends
    for position, diameter in ((40.0, 40.0), (-40.0, -40.0)):
        n = problem.holes
        edge = design.Design(jnp.asarray(diameter), jnp.full(n, 40.0), jnp.full(n, 40.0), jnp.full(n, position),
                             jnp.full(n, 40.0), jnp.full(n + 1, 0.0))
        value, grad = value_and_grad(edge, WC)
        assert math.isfinite(float(value))
        for leaf in jax.tree.leaves(grad):
            assert np.all(np.isfinite(np.asarray(leaf))), grad
    # the last edge design really is at the edges: fill from the hole's start, Θ → 1
    p = design.to_physical(edge, problem, WC)
    assert float(p.fill_start[0]) < 1e-9 and float(p.packing[0]) > 1 - 1e-8


@pytest.fixture(scope="module")
def uninterrupted(problem, objective, tmp_path_factory):
    path = str(tmp_path_factory.mktemp("opt") / "ckpt.npz")
    out = design.run(problem, objective, materials=("tungsten_carbide",), steps=3, num_starts=2, seed=5,
                     learning_rate=0.2, checkpoint=path, checkpoint_every=1, config={"t": 1}, progress=lambda s: None)
    return out


@pytest.mark.slow
def test_tiny_optimisation_improves_the_objective(uninterrupted):
    for r in uninterrupted["runs"]:
        assert r["loss"] < r["history"][0] - 1e-4, r["history"]
    assert uninterrupted["best"]["loss"] == min(r["loss"] for r in uninterrupted["runs"])


@pytest.mark.slow
def test_resume_equals_uninterrupted(problem, objective, uninterrupted, tmp_path):
    path = str(tmp_path / "ckpt.npz")
    kwargs = dict(materials=("tungsten_carbide",), steps=3, num_starts=2, seed=5, learning_rate=0.2,
                  checkpoint=path, checkpoint_every=1, config={"t": 1}, progress=lambda s: None)
    assert design.run(problem, objective, stop_after=4, **kwargs) is None  # interrupted in the 2nd run
    resumed = design.run(problem, objective, resume=True, **kwargs)
    for a, b in zip(uninterrupted["runs"], resumed["runs"]):
        assert a["history"] == b["history"]
        for x, y in zip(jax.tree.leaves(a["design"]), jax.tree.leaves(b["design"])):
            np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=0, atol=1e-12)
    with pytest.raises(design.PdjaxInputError, match="another configuration"):
        design.run(problem, objective, resume=True, **{**kwargs, "config": {"t": 2}})


@pytest.mark.parametrize("text, needle", [
    ("steps = 0", "key 'steps' = 0 is outside the allowed range [1, 10000]"),
    ("mass_budget_fraction = 1.5", "key 'mass_budget_fraction' = 1.5 is outside the allowed range [0, 1]"),
    ("diameter_mm_max = 1.5", "key 'diameter_mm_max' = 1.5 is outside the allowed range [0.05, 1] mm"),
    ("objective = 'fast'", "key 'objective' = 'fast' is not one of"),
    ("materials = ['gold']", "key 'materials' = ['gold'] must be"),
    ("stepz = 3", "unknown key 'stepz'"),
    ("steps = 'ten'", "key 'steps' must be int, got 'ten'"),
    ("band_hz = [5000.0, 100.0]", "key 'band_hz' = [5000.0, 100.0] must be [lo, hi]"),
    ("steps = [", "malformed TOML"),
    ("modes = [1, 6]", "key 'modes' = [1, 6] must be a non-empty list of mode numbers in [1, 5]"),
    # the plate study's keys (pdjax.app.plate_study), the same checker
    ("structure = 'plate'\nsteps = 0", "key 'steps' = 0 is outside the allowed range [1, 10000]"),
    ("structure = 'plate'\nmass_budget_g = -0.5",
     "key 'mass_budget_g' = -0.5 is outside the allowed range (0, 5000] g"),
    ("structure = 'plate'\nmin_fill_length_mm = 400.0",
     "key 'min_fill_length_mm' = 400.0 is outside the allowed range [0, 299] mm"),
    ("structure = 'plate'\npoint = 5", "key 'point' = 5 is outside the allowed range [1, 4]"),
    ("structure = 'plate'\nmodes = [2, 7]", "key 'modes' = [2, 7] must be a non-empty list of mode numbers in [1, 5]"),
    ("structure = 'plate'\nholes = 3", "unknown key 'holes'"),
    ("structure = 'shell'", "key 'structure' = 'shell' is not one of ['beam', 'plate']"),
])
def test_bad_config_is_one_line_exit_2(tmp_path, capsys, text, needle):
    path = tmp_path / "bad.toml"
    path.write_text(text + "\n")
    code = main(["optimise", "--config", str(path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1, err
    assert needle in err and str(path) in err


def test_budget_below_lightest_design_is_reported(tmp_path, capsys):
    path = tmp_path / "tight.toml"
    path.write_text("mass_budget_fraction = 0.005\nmaterials = ['tungsten_carbide']\n")
    code = main(["optimise", "--config", str(path), "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "mass budget" in err and len(err.strip().splitlines()) == 1


@pytest.mark.slow
def test_lbfgs_with_a_user_objective_improves_and_resumes_exactly(problem, tmp_path):
    """A user objective (any JAX function of Outputs) under optax L-BFGS: improves, and an
    interrupted + resumed run equals the uninterrupted one."""
    user = (lambda out: jnp.mean(out.zeta[2:]) / out.particle_mass, "max")
    kwargs = dict(materials=("stainless_steel",), method="lbfgs", steps=3, num_starts=1, seed=1,
                  checkpoint_every=1, config={"u": 1}, progress=lambda s: None)
    full = design.run(problem, user, checkpoint=str(tmp_path / "a.npz"), **kwargs)
    r = full["runs"][0]
    assert r["loss"] < r["history"][0]
    path = str(tmp_path / "b.npz")
    assert design.run(problem, user, checkpoint=path, stop_after=2, **kwargs) is None
    again = design.run(problem, user, checkpoint=path, resume=True, **kwargs)["runs"][0]
    assert again["history"] == r["history"]
    for x, y in zip(jax.tree.leaves(r["design"]), jax.tree.leaves(again["design"])):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=0, atol=1e-12)


@pytest.mark.slow
def test_cli_study_writes_every_output_with_constraint_margins(tmp_path, capsys):
    """``pdjax optimise`` end to end at one step: result.json/csv carry the design, the
    objective, every constraint with its margin, ζ per mode and the paper's configurations."""
    import csv

    out, record = run_study("materials = ['tungsten_carbide']\nsteps = 1\nstarts = 1\nshear_nodes = 2\n"
                            "time_domain = false\n", tmp_path, capsys)
    best = record["optimum"]
    assert record["all_constraints_satisfied"] and all(c["margin"] >= 0 for c in best["constraints"])
    assert best["particle_mass_kg"] <= record["paper_best"]["particle_mass_kg"]  # equal or lower mass
    assert len(best["zeta_linear"]) == 5 and len(record["paper_configurations"]) == 9
    assert record["config_hash"] and record["pdjax_version"]
    rows = list(csv.reader(line for line in (out / "result.csv").read_text().splitlines()
                           if not line.startswith("#")))
    constraint_rows = [r for r in rows if r[0] == "constraint"]
    assert len(constraint_rows) == len(best["constraints"]) and all(r[6] == "True" for r in constraint_rows)
