"""The solid-element reference (validation/fe): its pieces against analytic results, and the
shipped results files (provenance, mesh convergence)."""

import importlib.util
import json
import math
import pathlib

import numpy as np
import pytest

skfem = pytest.importorskip("skfem")

FE_DIR = pathlib.Path(__file__).resolve().parents[2] / "validation" / "fe"
RESULTS = FE_DIR / "results"


def _load(name, path):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


solid = _load("fe_solid", FE_DIR / "solid.py")

E, NU, RHO = 2.0e11, 0.3, 7800.0
#: A slender steel cantilever: length 20 × its height (the bending direction z), width 2 ×
#: its height so lateral bending lies far above.
L, B, H = 0.4, 0.04, 0.02
BETA_L = (1.8751041, 4.6940911)


def _cantilever_mesh(nx=20, ny=2, nz=2):
    return skfem.MeshTet.init_tensor(np.linspace(0.0, L, nx + 1), np.linspace(-B / 2, B / 2, ny + 1),
                                     np.linspace(-H / 2, H / 2, nz + 1))


def _timoshenko_estimate():
    """Euler–Bernoulli cantilever frequencies (Hz) and the Timoshenko estimate of them:
    f_T = f_EB / √(1 + (β r)²(1 + E/(κG))), r² = I/A, κ = 10(1+ν)/(12+11ν) (Cowper)."""
    inertia, area = B * H**3 / 12.0, B * H
    kappa, shear = 10 * (1 + NU) / (12 + 11 * NU), E / (2 * (1 + NU))
    eb = np.array([bl**2 / (2 * math.pi * L**2) * math.sqrt(E * inertia / (RHO * area)) for bl in BETA_L])
    beta_r2 = (np.array(BETA_L) / L) ** 2 * inertia / area
    return eb, eb / np.sqrt(1 + beta_r2 * (1 + E / (kappa * shear)))


def test_coarse_solid_cantilever_matches_beam_theory():
    """Quadratic tetrahedra on a 20 × 2 × 2 grid (3,075 dofs) of a clamped–free bar, L/h = 20.

    Tolerances: mode 1 within 1 %, mode 2 within 2 % of the Timoshenko estimate. The coarse
    mesh is 0.74 % and 0.41 % above it; 80 × 4 × 4 (39,123 dofs) is 0.43 % and 0.05 % above, so
    the coarse mesh's discretisation error is ≈ 0.3 % (slow convergence at the clamped edges'
    stress singularity) and the rest, ≈ 0.4 % on mode 1, is the 3-D clamp (the root's Poisson
    contraction held) that beam theory leaves out. The estimate's own error is at most the size
    of its correction to Euler–Bernoulli (0.15 % and 0.9 %). The tolerances hold these with
    about a factor 1.3–4 to spare; mode 2 lies below Euler–Bernoulli (the slender limit).
    """
    basis, stiffness, mass = solid.assemble(_cantilever_mesh(), solid.Material(E, NU, RHO))
    assert basis.N == 3075
    fixed = solid.dofs_on_plane(basis, "x", 0.0, "xyz")
    assert len(fixed) == 3 * 5 * 5  # the clamped face's 25 nodes (P2), three components each
    freqs, modes = solid.eigenmodes(stiffness, mass, 6, fixed)
    labels, shares = solid.beam_families(basis, modes, L, B, H)
    vertical = freqs[[lab == "vertical bending" for lab in labels]]
    assert labels[0] == "vertical bending" and shares[0, 0] > 0.99
    assert "lateral bending" in labels  # the 40 mm direction, about twice as high
    eb, timoshenko = _timoshenko_estimate()
    assert abs(vertical[0] / timoshenko[0] - 1) < 0.01, (vertical[:2], timoshenko)
    assert abs(vertical[1] / timoshenko[1] - 1) < 0.02, (vertical[:2], timoshenko)
    assert vertical[1] < eb[1]  # shear and rotary inertia lower the second mode below the slender limit
    energy = solid.component_energy(basis, mass, modes)
    np.testing.assert_allclose(energy.sum(axis=1), 1.0)
    assert energy[0, 2] > 0.98  # vertical bending: almost all its kinetic energy is in z


def test_a_symmetry_class_gives_the_full_model_s_modes():
    """Half the bar's height (z ≥ 0) with the mid-plane antisymmetric (u_x = u_y = 0 there) has
    the full bar's vertical bending modes and none of the others."""
    full = _cantilever_mesh(10, 2, 2)
    half = skfem.MeshTet.init_tensor(np.linspace(0.0, L, 11), np.linspace(-B / 2, B / 2, 3), np.linspace(0, H / 2, 2))
    material = solid.Material(E, NU, RHO)
    bf, kf, mf = solid.assemble(full, material)
    ff, vf = solid.eigenmodes(kf, mf, 6, solid.dofs_on_plane(bf, "x", 0.0, "xyz"))
    labels, _ = solid.beam_families(bf, vf, L, B, H)
    vertical = ff[[lab == "vertical bending" for lab in labels]][:2]
    bh, kh, mh = solid.assemble(half, material)
    fixed = np.union1d(solid.dofs_on_plane(bh, "x", 0.0, "xyz"), solid.symmetry_dofs(bh, "z", 0.0, "antisymmetric"))
    fh, _ = solid.eigenmodes(kh, mh, 2, fixed)
    np.testing.assert_allclose(fh, vertical, rtol=5e-3)


def test_richardson_recovers_a_known_limit():
    sizes = np.array([4.0, 2.0, 1.0])
    fit = solid.richardson(sizes, 100.0 + 0.3 * sizes**4)
    assert fit["observed_order"] == pytest.approx(4.0, abs=1e-6)
    assert fit["extrapolated"] == pytest.approx(100.0, abs=1e-9)
    assert fit["error"] == pytest.approx(0.3, rel=1e-6) and fit["gci"] == pytest.approx(1.25 * 0.3, rel=1e-6)
    oscillating = solid.richardson(sizes, [100.0, 101.0, 100.5])
    assert not oscillating["monotone"] and oscillating["order"] == 2.0 and oscillating["gci"] == 3 * oscillating[
        "error"]


def test_gmsh_mesh_is_curved_on_the_hole_walls():
    """A short bar with a 6 mm hole meshed by gmsh: the isoparametric (curved) tetrahedra hold
    its volume to 1e-4; straight-sided ones would miss the hole's area by ≈ 10 % (8 chords)."""
    try:
        import gmsh  # noqa: F401
    except (ImportError, OSError) as exc:  # the wheel needs the system's GL/X11 libraries
        pytest.skip(f"gmsh unavailable: {exc}")
    length, width, height, d = 0.03, 0.05, 0.015, 6e-3
    mesh = solid.beam_mesh(length, width, height, [solid.Hole(d, 5e-3, 1e-3)], size=6e-3, hole_size=3e-3,
                           layer_length=10e-3)
    exact = length * (width * height - math.pi * d**2 / 4)
    assert solid.mesh_volume(mesh) == pytest.approx(exact, rel=1e-4)
    assert mesh.p[0].min() == pytest.approx(0.0) and mesh.p[0].max() == pytest.approx(length)
    assert mesh.p[1].max() == pytest.approx(width / 2) and mesh.p[2].max() == pytest.approx(height / 2)


CASES = ("beam", "beam_solid", "plate", "plate_solid", "cantilever", "cantilever_solid")
#: The README's statement: every reported mode's estimated discretisation error (finest
#: mesh against the Richardson limit) is below this share of its frequency, and the finest
#: two meshes agree to within STEP_TOLERANCE.
ERROR_TOLERANCE = {"beam": 2e-3, "plate": 2e-3, "cantilever": 5e-3}
STEP_TOLERANCE = {"beam": 2e-3, "plate": 2e-3, "cantilever": 5e-3}


@pytest.mark.parametrize("case", CASES)
def test_shipped_results_carry_provenance_and_converge(case):
    path = RESULTS / f"{case}.json"
    assert path.exists(), f"{path} is missing: python validation/fe/run_fe.py --out validation/fe/results"
    result = json.loads(path.read_text())
    prov = result["provenance"]
    for key in ("pdjax_version", "config", "config_hash", "gmsh", "scikit-fem", "command"):
        assert prov[key], key
    levels = result["levels"]
    assert len(levels) == 3
    assert [lv["size_m"] for lv in levels] == sorted((lv["size_m"] for lv in levels), reverse=True)
    assert all(lv["dofs"] > 0 and lv["elements"] > 0 and sum(lv["wall_s"].values()) > 0 for lv in levels)
    assert levels[0]["dofs"] < levels[1]["dofs"] < levels[2]["dofs"]
    group = case.split("_")[0]
    reported = [c for c in result["convergence"] if c.get("family", "flexural") in ("vertical bending", "flexural")]
    expected = 8 if group == "plate" else 6
    assert len(reported) >= expected
    for c in reported[:expected]:
        f = c["frequencies_hz"]
        assert abs(f[2] - f[1]) <= STEP_TOLERANCE[group] * f[2], (case, c)
        assert c["error"] <= ERROR_TOLERANCE[group] * c["extrapolated"], (case, c)
        assert abs(c["extrapolated"] - f[2]) == pytest.approx(c["error"])
    key = "elastic_hz" if group == "plate" else "bending_hz"
    assert len(result[key]) == expected and np.all(np.diff(result[key]) >= 0)


def test_shipped_pdjax_reference_carries_provenance():
    ref = json.loads((RESULTS / "pdjax.json").read_text())
    assert ref["provenance"]["pdjax_version"]
    assert len(ref["beam"]["nominal"]) == 6 and len(ref["plate"]["nominal"]) == 8
