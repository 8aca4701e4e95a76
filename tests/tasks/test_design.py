"""Design optimisation over both design spaces (pdjax.tasks.design, pdjax.app.study, ``pdjax optimise``):
gradients against finite differences and finite at the box's edges, feasibility by construction,
the budget's scale, exact resume, improvement, the plate's traced system against ``paper.arrangement_system``,
the time-domain check, config errors, the CLI study end to end.

Small models only: beam with two holes, five modes, one sphere per hole, four shear nodes, 2 Hz
lines; plate with Ritz basis 6, eight modes, one sphere per hole, two shear nodes, 4 Hz lines,
one pass of the shear linearisation. Each space's optimiser step is compiled once
(``design.make_step`` with a key) and shared by the gradient, improvement and resume tests.
"""

import dataclasses
import json
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import run_study
from helpers import read_tidy_csv
from jax.flatten_util import ravel_pytree

from pdjax.app.cli import main
from pdjax.bed.material import TUNGSTEN_CARBIDE
from pdjax.bed.packing import ParticleBed
from pdjax.model.system import modal_system
from pdjax.paper.specimens import BEAM_SETUP, paper_beam
from pdjax.tasks import design

WC = design.as_material("tungsten_carbide")
LR = 0.2
#: The plate's small model (also the CLI study's keys, but ``iterations``).
PLATE_SMALL = {"basis_size": 6, "num_modes": 8, "spheres_per_hole": 1, "shear_nodes": 2, "resolution_hz": 4.0,
               "iterations": 1}
KINDS = ["beam", "plate"]


@pytest.fixture(scope="module")
def spaces():
    return {"beam": design.beam_space(holes=2, num_modes=5, spheres_per_hole=1, shear_nodes=4, resolution_hz=2.0),
            "plate": design.plate_space(**PLATE_SMALL)}


def objective_of(kind, space):
    """The beam's default objective (smooth min of ζ) and the plate's (band-RMS accelerance at #2)."""
    if kind == "beam":
        return design.min_damping(modes=(1, 2, 3, 4, 5), tau=0.05)
    return design.rms_accelerance(band=(space.bands[0][1], float(space.freqs[-1])), point=1)


@pytest.fixture(scope="module")
def objectives(spaces):
    return {kind: objective_of(kind, space) for kind, space in spaces.items()}


def step_of(space, objective):
    """The optimiser's compiled step (the key makes ``design.run`` reuse it: one compilation)."""
    return design.make_step(space, design.loss_from(*objective), "adam", LR, key=objective)


def value_and_grad(step, d):
    """Loss and the gradient the optimiser sees: Adam's first moment after one step from
    its zero state is (1 − β1)·g = 0.1·g (zero if the gradient was not finite)."""
    optimiser, run_step, _ = step
    _, state, value = run_step(d, optimiser.init(d), WC)
    return float(value), ravel_pytree(state.inner_state[0].mu)[0] / 0.1


def edge_designs(kind, n):
    """Designs at the box's edges: Θ → 1, fills reaching both hole ends (and, on the plate,
    empty holes: σ underflows to an extent of exactly 0), the diameter at both ends."""
    if kind == "beam":
        return [design.BeamDesign(jnp.asarray(diameter), jnp.full(n, 40.0), jnp.full(n, 40.0), jnp.full(n, position),
                                  jnp.full(n, 40.0), jnp.full(n + 1, 0.0))
                for position, diameter in ((40.0, 40.0), (-40.0, -40.0))]
    return [design.PlateDesign(jnp.asarray(40.0), jnp.full(n, packing), jnp.full(n, length).at[0].set(2.0),
                               jnp.full(n, position))
            for packing, length, position in ((40.0, 40.0, 40.0), (40.0, -800.0, -40.0), (-40.0, 40.0, 0.0))]


def test_one_bed_per_hole_equals_shared_bed():
    beam = paper_beam()
    bed = ParticleBed(TUNGSTEN_CARBIDE, 0.3e-3, 0.9)
    a = modal_system(beam, bed, num_modes=3, spheres_per_hole=1, shear_nodes=4)
    b = modal_system(beam, (bed,) * 3, num_modes=3, spheres_per_hole=1, shear_nodes=4)
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    with pytest.raises(ValueError, match="2 beds given for 3 holes"):
        modal_system(beam, (bed, bed), num_modes=3)


@pytest.mark.parametrize("kind, name", [("beam", "tungsten_carbide"), ("beam", "stainless_steel"),
                                        ("beam", "aluminium"), ("plate", "tungsten_carbide")])
def test_constraints_hold_for_random_unconstrained_designs(spaces, kind, name):
    """Property: any unconstrained point (extreme ones included) maps to a feasible design:
    every reported constraint satisfied, mass ≤ budget, extents inside the holes, Θ in
    [Θ_min, 1]; the beam's structure and beds build eagerly (their own range checks pass);
    the plate's bisected scale meets a binding budget."""
    space = spaces[kind]
    if kind == "beam":
        space = dataclasses.replace(space, holes=3)  # walls between three holes
    else:
        space = dataclasses.replace(space, mass_budget=0.2)  # binds for about half the draws
    material = design.as_material(name)
    to_phys = jax.jit(lambda d: space.to_physical(d, material))
    mass = jax.jit(lambda p: space.particle_mass(p, material))
    rng = np.random.default_rng(123)
    binding = 0
    trials = 60 if kind == "beam" else 24
    for trial in range(trials):
        d = space.design_class.random(space.holes, [7, trial], [0.1, 1.0, 5.0, 40.0][trial % 4])
        if trial % 6 == 0:  # every leaf saturated at a corner of the box
            d = jax.tree.map(lambda x: jnp.sign(jnp.asarray(rng.standard_normal(x.shape))) * 60.0, d)
        p = to_phys(d)
        rows = space.constraints(p, material)
        bad = [r for r in rows if not r["satisfied"]]
        assert not bad, bad
        m = float(mass(p))
        assert m <= space.mass_budget
        assert np.all(np.asarray(p.fill_start) >= 0.0) and np.all(np.asarray(p.fill_end) <= space.length)
        assert np.all(np.asarray(p.fill_end - p.fill_start) >= 0.0)
        assert np.all(np.asarray(p.packing) >= space.packing_min) and np.all(np.asarray(p.packing) <= 1.0)
        lo, hi = space.diameter_range
        assert lo <= float(p.diameter) <= hi
        if kind == "beam":
            space.build(p, material)  # Section/Hole/ParticleBed checks, eagerly
        else:
            binding += float(p.mass_scale) < 1.0
            assert 0.999 * space.mass_budget < m or float(p.mass_scale) == 1.0
    assert kind == "beam" or binding >= 3


@pytest.mark.parametrize("kind", KINDS)
def test_budget_scale_is_exact_and_binds(spaces, kind):
    """A binding budget is met from below to 1e-8 relative by the scale s < 1, at the centre
    of the box and (beam) at the fullest design."""
    tight = dataclasses.replace(spaces[kind], mass_budget=0.1)
    n = tight.holes
    designs = [tight.design_class.zeros(n)]
    if kind == "beam":
        designs.append(design.BeamDesign(jnp.zeros(()), jnp.full(n, 30.0), jnp.full(n, 30.0), jnp.zeros(n),
                                         jnp.zeros(n), jnp.zeros(n + 1)))
    for d in designs:
        p = tight.to_physical(d, WC)
        m = float(tight.particle_mass(p, WC))
        assert 0.1 * (1 - 1e-8) < m <= 0.1 and 0 < float(p.mass_scale) < 1


def test_beam_budget_binds_at_full_fill():
    space = design.beam_space(holes=3)  # 15 % of 2.594 kg = 389 g < 432 g of a full WC fill
    full = design.BeamDesign(jnp.zeros(()), jnp.full(3, 30.0), jnp.full(3, 30.0), jnp.zeros(3), jnp.zeros(3),
                             jnp.zeros(4))
    physical = space.to_physical(full, WC)
    mass = float(space.particle_mass(physical, WC))
    assert 0.98 * space.mass_budget < mass <= space.mass_budget
    assert float(physical.mass_scale) < 1.0


@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
def test_gradient_matches_central_differences_and_is_finite_at_edges(spaces, objectives, kind):
    """The gradient the optimiser sees (through to_physical, the budget's scale, the model's
    system, the linearised FRF and the half-power fits) against central differences along
    random directions; and finite, non-zero gradients at the box's edges."""
    space = spaces[kind]
    step = step_of(space, objectives[kind])
    directions, rtol = (2, 1e-4) if kind == "beam" else (1, 1e-5)
    d0 = space.design_class.random(space.holes, [3], 0.5 if kind == "beam" else 1.0)
    value, g = value_and_grad(step, d0)
    assert math.isfinite(value)
    flat, unravel = ravel_pytree(d0)
    rng = np.random.default_rng(0)
    h = 1e-5
    for _ in range(directions):
        v = rng.standard_normal(flat.shape)
        v /= np.linalg.norm(v)
        fd = (value_and_grad(step, unravel(flat + h * v))[0] - value_and_grad(step, unravel(flat - h * v))[0]) / (2 * h)
        assert abs(float(g @ v) - fd) <= rtol * max(abs(fd), 1e-2), (float(g @ v), fd)
    for edge in edge_designs(kind, space.holes):
        value, g = value_and_grad(step, edge)
        assert math.isfinite(value) and np.all(np.isfinite(g)) and np.any(g != 0), (edge, g)
    # the edge designs really are at the edges
    if kind == "beam":
        p = space.to_physical(edge, WC)  # the last one: fills from the hole's start, Θ → 1
        assert float(p.fill_start[0]) < 1e-9 and float(p.packing[0]) > 1 - 1e-8
    else:
        n = space.holes
        p = space.to_physical(design.PlateDesign(jnp.asarray(40.0), jnp.full(n, 40.0), jnp.full(n, -800.0),
                                                 jnp.zeros(n)), WC)
        assert np.all(np.asarray(p.fill_end - p.fill_start) == 0.0) and float(p.packing[0]) > 1 - 1e-8


def run_kwargs(kind, path):
    return dict(materials=("tungsten_carbide",), steps=3 if kind == "beam" else 2, num_starts=2, seed=5,
                learning_rate=LR, checkpoint=path, checkpoint_every=1, config={"t": kind}, progress=lambda s: None)


@pytest.fixture(scope="module")
def uninterrupted(spaces, objectives, tmp_path_factory):
    out = {}
    for kind in KINDS:
        path = str(tmp_path_factory.mktemp(f"opt_{kind}") / "ckpt.npz")
        step_of(spaces[kind], objectives[kind])  # compiled once, reused by design.run
        out[kind] = design.run(spaces[kind], objectives[kind], **run_kwargs(kind, path))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
def test_tiny_optimisation_improves_the_objective(uninterrupted, kind):
    result = uninterrupted[kind]
    for r in result["runs"]:
        assert r["loss"] < r["history"][0] - 1e-4, r["history"]
    assert result["best"]["loss"] == min(r["loss"] for r in result["runs"])


@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
def test_resume_equals_uninterrupted(spaces, objectives, uninterrupted, tmp_path, kind):
    space, objective = spaces[kind], objectives[kind]
    kwargs = run_kwargs(kind, str(tmp_path / "ckpt.npz"))
    stop = kwargs["steps"] + 1  # interrupted in the 2nd run
    assert design.run(space, objective, stop_after=stop, **kwargs) is None
    resumed = design.run(space, objective, resume=True, **kwargs)
    for a, b in zip(uninterrupted[kind]["runs"], resumed["runs"]):
        assert a["history"] == b["history"]
        for x, y in zip(jax.tree.leaves(a["design"]), jax.tree.leaves(b["design"])):
            np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=0, atol=1e-12)
    with pytest.raises(design.PdjaxInputError, match="another configuration"):
        design.run(space, objective, resume=True, **{**kwargs, "config": {"t": "other"}})


@pytest.mark.slow
def test_lbfgs_with_a_user_objective_improves_and_resumes_exactly(spaces, tmp_path):
    """A user objective (any JAX function of Outputs) under optax L-BFGS: improves, and an
    interrupted + resumed run equals the uninterrupted one."""
    space = spaces["beam"]
    user = (lambda out: jnp.mean(out.zeta[2:]) / out.particle_mass, "max")
    kwargs = dict(materials=("stainless_steel",), method="lbfgs", steps=3, num_starts=1, seed=1,
                  checkpoint_every=1, config={"u": 1}, progress=lambda s: None)
    full = design.run(space, user, checkpoint=str(tmp_path / "a.npz"), **kwargs)
    r = full["runs"][0]
    assert r["loss"] < r["history"][0]
    path = str(tmp_path / "b.npz")
    assert design.run(space, user, checkpoint=path, stop_after=2, **kwargs) is None
    again = design.run(space, user, checkpoint=path, resume=True, **kwargs)["runs"][0]
    assert again["history"] == r["history"]
    for x, y in zip(jax.tree.leaves(r["design"]), jax.tree.leaves(again["design"])):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=0, atol=1e-12)


@pytest.mark.parametrize("arrangement", ["full", "partial"])
def test_traced_plate_system_equals_plate_system_at_the_papers_arrangements(spaces, arrangement):
    """Masses equal to rounding; every sphere and shear array of the filled holes equal to
    1e-9 (the 1 µm extent floor changes a real fill by (1 µm/ℓ)²/2); the empty holes of
    the partial arrangement carry spheres of ≤ 0.3 mg in total."""
    from pdjax.paper import arrangement_system

    space = spaces["plate"]
    physical = space.paper_physical(arrangement)
    sys = eqx.filter_jit(lambda p: space.system(p, WC))(physical)
    ref = arrangement_system(space.modes.plate, ParticleBed(TUNGSTEN_CARBIDE, 0.5e-3, 1.0), arrangement,
                       num_modes=space.num_modes, spheres_per_hole=space.spheres_per_hole,
                       shear_nodes=space.shear_nodes)
    if arrangement == "partial":  # arrangement_system gives a 4/5 fill round(0.8 × spheres) spheres: 1 here too
        assert ref.num_spheres == 6
    mass = float(space.particle_mass(physical, WC))
    assert mass == pytest.approx(float(ref.particle_mass), rel=1e-13)
    assert mass == pytest.approx(0.6678 if arrangement == "full" else 0.4016, abs=1e-4)
    filled = np.flatnonzero(np.asarray(physical.fill_end - physical.fill_start) > 0)
    c = space.spheres_per_hole
    spheres = np.concatenate([np.arange(i * c, (i + 1) * c) for i in filled])
    nodes = np.concatenate([np.arange(i * space.shear_nodes, (i + 1) * space.shear_nodes) for i in filled])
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
    empty = np.setdiff1d(np.arange(space.holes), filled)
    assert float(np.sum(np.asarray(sys.sphere_mass)[empty])) <= 3e-7 * len(empty)


@pytest.mark.slow
def test_time_domain_check_agrees_with_the_linearised_route(spaces, objectives):
    """The study's time-domain re-evaluation (simulated test of the same traced system, H1 at
    point #2) against the optimiser's linearised route on the same lines, the plate's
    arrangement 2 at the test level: the band-RMS accelerance within 5 % (docs/MODEL.md
    §15.1: 1–2 % at the default size)."""
    from pdjax.app.study import time_domain
    from pdjax.model.linear import linear_frf

    space = spaces["plate"]
    value_fn, _ = objectives["plate"]
    physical = space.paper_physical("partial")
    zeta, freqs, simulated, out = time_domain(space, physical, WC, value_fn)
    lines = out.freqs[1:]  # not 0 Hz
    frf = linear_frf(space.system(physical, WC), lines, force_rms=space.force_rms, band_hz=space.band_hz,
                     iterations=6)  # converged (the small space uses 1 pass)
    linear = float(value_fn(dataclasses.replace(out, freqs=lines, accelerance=frf)))
    assert len(zeta) == len(freqs) == 5
    assert abs(simulated / linear - 1) < 0.05, (simulated, linear)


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
    ("modes = [1, 6]", "key 'modes' = [1, 6] must be a non-empty list of distinct mode numbers in [1, 5]"),
    ("modes = [2, 2]", "key 'modes' = [2, 2] must be a non-empty list of distinct mode numbers in [1, 5]"),
    ("modes = [" + "1, " * 200000 + "1]", "must be a non-empty list of distinct mode numbers in [1, 5]"),
    # the plate study's keys, the same checker
    ("structure = 'plate'\nsteps = 0", "key 'steps' = 0 is outside the allowed range [1, 10000]"),
    ("structure = 'plate'\nmass_budget_g = -0.5",
     "key 'mass_budget_g' = -0.5 is outside the allowed range (0, 5000] g"),
    ("structure = 'plate'\nmin_fill_length_mm = 400.0",
     "key 'min_fill_length_mm' = 400.0 is outside the allowed range [0, 299] mm"),
    ("structure = 'plate'\npoint = 5", "key 'point' = 5 is outside the allowed range [1, 4]"),
    ("structure = 'plate'\nmodes = [2, 7]", "key 'modes' = [2, 7] must be a non-empty list of distinct mode numbers in [1, 5]"),
    ("structure = 'plate'\nholes = 3", "unknown key 'holes'"),
    ("structure = 'shell'", "key 'structure' = 'shell' is not one of ['beam', 'plate']"),
    ("closure = 'foam'", "key 'closure' = 'foam' is not one of ['contact', 'granular']"),
    ("force_rms_n = 0.0", "key 'force_rms_n' = 0.0 is outside the allowed range (0, 100] N"),
    ("structure = 'plate'\nforce_rms_n = 200.0", "key 'force_rms_n' = 200.0 is outside the allowed range [-1, 100] N"),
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
@pytest.mark.parametrize("kind", KINDS)
def test_cli_study_writes_every_output_with_constraint_margins(tmp_path, capsys, kind):
    """``pdjax optimise`` end to end at one step (tiny model): result.json/csv carry the
    design, the objective, every constraint satisfied with its margin, ζ per mode and the
    paper's configurations."""
    text = "materials = ['tungsten_carbide']\nsteps = 1\nstarts = 1\ntime_domain = false\n"
    if kind == "beam":
        text += "shear_nodes = 2\n"
    else:
        text = 'structure = "plate"\n' + text + "".join(f"{k} = {v}\n" for k, v in PLATE_SMALL.items()
                                                        if k != "iterations")  # not a key
    out, record = run_study(text, tmp_path, capsys)
    best = record["optimum"]
    assert record["all_constraints_satisfied"] and all(c["margin"] >= 0 for c in best["constraints"])
    assert best["particle_mass_kg"] <= record["problem"]["mass_budget_kg"]
    assert record["config_hash"] and record["pdjax_version"]
    if kind == "beam":
        assert best["particle_mass_kg"] <= record["paper_best"]["particle_mass_kg"]  # equal or lower mass
        assert len(best["zeta_linear"]) == 5 and len(record["paper_configurations"]) == 9
    else:
        assert record["structure"] == "plate" and len(best["zeta"]) == 8
        assert set(record["paper_arrangements"]) == {"full", "partial"}
        assert record["improvement_factor_time_domain"] is None
    table = read_tidy_csv(out / "result.csv")  # one type per column, units in their own column
    assert list(table) == ["section", "name", "value", "bound", "margin", "unit", "satisfied", "text"]
    constraint = [i for i, s in enumerate(table["section"]) if s == "constraint"]
    assert len(constraint) == len(best["constraints"]) and all(table["satisfied"][i] == 1.0 for i in constraint)
    assert table["text"][table["name"].index("material")] == "tungsten_carbide"
    assert json.loads((out / "provenance.json").read_text())["config_hash"] == record["config_hash"]


@pytest.mark.parametrize("kind", KINDS)
def test_granular_space_builds_the_granular_system_at_the_papers_level(kind):
    """``closure = "granular"``: the space's system is ``modal_system`` with the shipped granular
    closure (every leaf equal), at the paper's 10 N by default and at ``force_rms`` when given,
    with the fixed point's passes; its evaluation is finite."""
    from pdjax.bed.closure import load_granular
    from pdjax.tasks.closure_fit import SETTINGS, TEST_LEVEL_N

    if kind == "beam":
        space = design.beam_space(holes=2, num_modes=5, spheres_per_hole=1, shear_nodes=4, resolution_hz=2.0,
                                  closure="granular")
        physical = space.paper_physical(0.5, 1.0)
        structure, beds = space.build(physical, WC)
        ref = modal_system(structure, beds, num_modes=5, setup=BEAM_SETUP, spheres_per_hole=1, shear_nodes=4,
                           granular=load_granular())
    else:
        space = design.plate_space(**{**PLATE_SMALL, "iterations": None}, closure="granular")
        physical = space.paper_physical("full")
        ref = None
    assert space.force_rms == TEST_LEVEL_N and space.iterations == SETTINGS["iterations"]
    sys = space.system(physical, WC)
    assert sys.granular
    if ref is not None:
        for a, b in zip(jax.tree.leaves(sys), jax.tree.leaves(ref)):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-12)
    assert np.all(np.isfinite(np.asarray(space.evaluate_physical(physical, WC).zeta)))
    louder = design.beam_space(holes=2, num_modes=5, closure="granular", force_rms=3.0) if kind == "beam" else None
    assert louder is None or louder.force_rms == 3.0
