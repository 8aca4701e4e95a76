"""``pdjax amplitude`` (``pdjax.tasks.amplitude``): damping against force level under the granular
closure — a bed that locks at low level, a curve that moves with the level, the host's damping
without particles, and the command's files and errors."""

import json

import numpy as np
import pytest

from pdjax.app import cli
from pdjax.bed.material import Material
from pdjax.tasks import amplitude


@pytest.fixture(scope="module")
def curve():
    return amplitude.curves("beam", 0.5, 1.0, levels=(0.1, 1.0, 10.0, 30.0))


def test_low_level_does_not_exceed_the_paper_level(curve):
    """At 0.1 N the bed is seated (locked): no mode's ζ exceeds 1.5× its 10 N value (a pure
    Coulomb closure would rise as 1/amplitude)."""
    i_low, i_test = 0, curve["force_rms_n"].index(10.0)
    for m in curve["modes"]:
        assert m["zeta"][i_low] <= 1.5 * m["zeta"][i_test], m
    assert curve["lifted_fraction"][i_low] < 1e-3 < curve["lifted_fraction"][i_test]
    assert curve["gamma_rms"][i_low] < 1.0 < curve["gamma_rms"][i_test]


def test_curve_depends_on_level(curve):
    """The damping of some mode changes by more than 30 % between 0.1 and 30 N (not flat)."""
    change = max(max(m["zeta"]) / min(m["zeta"]) for m in curve["modes"])
    assert change > 1.3


def test_massless_bed_gives_host_damping(beam, monkeypatch):
    """Zero bed mass: every level gives the host's own damping (the fit's host damping of the beam)."""
    from pdjax.bed import material
    from pdjax.tasks.closure_fit import host_damping

    feather = Material(1e-6, 600e9, 0.22, name="feather")
    monkeypatch.setitem(material.PARTICLE_MATERIALS, "feather", feather)
    result = amplitude.curves("beam", 0.5, 1.0, levels=(0.1, 30.0), material="feather")
    for k, m in enumerate(result["modes"]):
        assert m["zeta"] == pytest.approx([host_damping()[k]] * 2, rel=0.03)


def test_default_levels_span_the_range_log_spaced():
    levels = np.asarray(amplitude.DEFAULT_LEVELS)
    assert len(levels) >= 8 and levels[0] == pytest.approx(0.1) and levels[-1] == pytest.approx(30.0)
    np.testing.assert_allclose(np.diff(np.log(levels)), np.log(300.0) / (len(levels) - 1), rtol=1e-12)


def test_command_writes_json_and_figure(curve, tmp_path, capsys):
    out = tmp_path / "amp"
    # the fixture's bed: its compiled level is reused
    assert cli.main(["amplitude", "--diameter-mm", "0.5", "--packing", "1", "--levels", "0.1,10",
                     "--out", str(out), "--json", "--quiet"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert set(printed) >= {"structure", "diameter_mm", "packing", "force_rms_n", "modes"}
    assert printed["force_rms_n"] == [0.1, 10.0]
    assert [m["mode"] for m in printed["modes"]] == [1, 2, 3, 4, 5]
    assert all(len(m["zeta"]) == len(m["frequency_hz"]) == 2 for m in printed["modes"])
    for m, ref in zip(printed["modes"], curve["modes"]):  # the library's values at the same levels
        assert m["zeta"] == pytest.approx([ref["zeta"][0], ref["zeta"][2]], rel=1e-9)
    assert json.loads((out / "amplitude.json").read_text()) == printed
    assert (out / "amplitude.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_merged_mode_is_null_and_drawn_as_a_gap(curve, tmp_path):
    """A mode without a peak of its own at some level (merged into the bed's resonance; NaN from the
    half-power fit) is ``null`` in the JSON, as in ``pdjax damping``, and a gap in the figure."""
    import copy

    assert amplitude._finite_or_none(np.array([0.01, np.nan, np.inf])) == [0.01, None, None]
    result = copy.deepcopy(curve)
    result["modes"][4]["zeta"][1] = result["modes"][4]["frequency_hz"][1] = None
    json.dumps(result, allow_nan=False)
    path = amplitude.plot(result, str(tmp_path / "amplitude.png"))
    assert open(path, "rb").read()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("argv, words", [
    (["--levels", "0.1,abc"], ["--levels", "'0.1,abc'", "N RMS"]),
    (["--levels", "0.1,5000"], ["force level", "5000", "N"]),
    (["--levels", "1"], ["levels", "at least 2"]),
    (["--structure", "disc"], ["structure", "'disc'", "'beam'", "'plate'"]),
    (["--packing", "1.5"], ["packing", "1.5"]),
])
def test_bad_input_one_line_and_nothing_written(tmp_path, capsys, argv, words):
    out = tmp_path / "amp"
    assert cli.main(["amplitude", "--out", str(out), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and all(w in err for w in words), err
    assert not out.exists()


@pytest.mark.parametrize("argv, words", [
    (["--force-rms", "3"], ["--force-rms", "3 N", "--refit"]),
    (["--refit", "--force-rms", "0"], ["--force-rms", "0", "N RMS"]),
    (["--refit", "--steps", "0"], ["--steps", "0", "[1, 100]"]),
])
def test_closure_bad_input_one_line_before_any_fit(tmp_path, capsys, argv, words):
    out = tmp_path / "granular.json"
    assert cli.main(["closure", "--out", str(out), "--quiet", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and all(w in err for w in words), err
    assert not out.exists()


def test_closure_command_contract(capsys):
    """``pdjax closure --json``: every fitted parameter with value, 1σ, the pre-fixed range (the
    value inside it), unit, meaning and source; at most 4 of them; the score of the shipped fit."""
    assert cli.main(["closure", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert 1 <= len(out["parameters"]) <= 4
    for name, p in out["parameters"].items():
        assert set(p) >= {"value", "std", "lower", "upper", "unit", "meaning", "source"}, name
        assert p["lower"] <= p["value"] <= p["upper"] and p["std"] >= 0.0 and p["source"]
    assert set(out["score"]["by_diameter"]) == {"0.1", "0.5"}
    assert out["force_rms_n"] == 10.0


def test_saturated_fit_step_stays_inside_every_range():
    """A Levenberg–Marquardt trial step far past a bound maps to a value just inside it (the
    closure's range check would reject one rounded onto the bound) and back to a finite θ."""
    import jax.numpy as jnp

    from pdjax.bed.closure import GRANULAR, GRANULAR_NAMES
    from pdjax.tasks import closure_fit

    for sign in (1.0, -1.0):
        closure = closure_fit.to_closure(sign * jnp.array([60.0, -60.0, 60.0, -60.0]))
        for name in GRANULAR_NAMES:
            value = float(getattr(closure, name))
            assert GRANULAR[name]["lower"] < value < GRANULAR[name]["upper"], (name, value)
        assert np.all(np.isfinite(np.asarray(closure_fit.to_theta(closure))))


def test_shipped_closure_record_reproduces():
    """The shipped record's predictions follow from its parameters (same settings, same code)
    and its score from those predictions and Table 4."""
    from pdjax import paper
    from pdjax.bed.closure import granular_record, load_granular
    from pdjax.tasks.closure_fit import predict

    rec = granular_record()
    keys = [(p[0], p[1]) for p in rec["predictions"]]
    zeta = predict(load_granular(), keys, rec["force_rms_n"])
    np.testing.assert_allclose(zeta, [p[2] for p in rec["predictions"]], rtol=1e-6)
    score = paper.score({k: list(z) for k, z in zip(keys, zeta)})
    assert score["overall"] == pytest.approx(rec["score"]["overall"], rel=1e-6)


@pytest.mark.parametrize("argv, words", [
    (["--closure", "granular", "--uncalibrated"], ["--uncalibrated", "--closure contact"]),
])
def test_damping_granular_bad_combinations(capsys, argv, words):
    assert cli.main(["damping", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and all(w in err for w in words), err


@pytest.mark.slow
def test_damping_granular_carries_the_fits_uncertainty(capsys):
    """``damping --closure granular``: ζ is the fit's own prediction of the paper's beam (0.5 mm,
    Θ = 1) and ``zeta_std`` the record's covariance (in θ) propagated by the delta method, equal
    to central differences of the fit's prediction in θ pushed through the same covariance; the
    record's 1σ per parameter follows from that covariance."""
    import json

    import jax.numpy as jnp

    from pdjax.bed.closure import granular_record, load_granular
    from pdjax.tasks import closure_fit

    assert cli.main(["damping", "--closure", "granular", "--diameter-mm", "0.5", "--packing", "1.0", "--json"]) == 0
    modes = json.loads(capsys.readouterr().out)["modes"]
    theta, covariance = closure_fit.shipped_covariance()
    zeta = closure_fit.predict(load_granular(), [(0.5, 1.0)])[0]
    # (the command places its search bands on this system's resonances, the fit on the empty beam's: mode 5 moves 5e-4)
    np.testing.assert_allclose([m["zeta"] for m in modes], zeta, rtol=1e-3)
    step = 1e-3
    jac = np.stack([(closure_fit.predict(closure_fit.to_closure(theta + step * e), [(0.5, 1.0)])[0]
                     - closure_fit.predict(closure_fit.to_closure(theta - step * e), [(0.5, 1.0)])[0]) / (2 * step)
                    for e in jnp.eye(theta.shape[0])])
    expected = np.sqrt(np.einsum("ik,ij,jk->k", jac, np.asarray(covariance), jac))
    std = np.array([m["zeta_std"] for m in modes])
    assert np.all(std > 0) and np.all(std < 2 * zeta)
    np.testing.assert_allclose(std, expected, rtol=2e-2)
    record = closure_fit.parameters_record(load_granular(), theta, np.asarray(covariance))
    for name, p in granular_record()["parameters"].items():
        assert p["std"] == pytest.approx(record[name]["std"], rel=1e-6), name
