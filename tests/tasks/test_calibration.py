"""Calibration of the bed closure against Table 4, and the accuracy it ships with."""

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pdjax.tasks import calibration
from pdjax import paper
from pdjax.paper.specimens import paper_beam
from pdjax.model.response import frf_damping
from pdjax.model.response import linear_damping
from pdjax.bed.material import TUNGSTEN_CARBIDE
from pdjax.bed.packing import ParticleBed

RECORD = calibration.record()
CLOSURE = calibration.load()
MEASURED = paper.table4("experiment")
PAPER = paper.score(paper.table4("theory"))


@pytest.fixture(scope="module")
def shipped_predictions():
    keys = sorted(MEASURED)
    zeta = np.asarray(calibration.predict(CLOSURE, keys))
    return {k: list(map(float, zeta[i])) for i, k in enumerate(keys)}


def test_unconstrained_round_trip():
    theta = calibration.to_unconstrained(CLOSURE)
    back = calibration.from_unconstrained(theta)
    for name in calibration.NAMES:
        assert float(getattr(back, name)) == pytest.approx(float(getattr(CLOSURE, name)), rel=1e-12)


def test_shipped_record_is_consistent_and_never_saw_withheld_rows():
    assert set(RECORD["closure"]) == set(calibration.NAMES)
    assert all(d != 0.3 for d, _ in RECORD["fitted_to"])  # 0.3 mm rows are withheld
    assert len(RECORD["fitted_to"]) == len(MEASURED) == 6
    for name in calibration.NAMES:
        std = RECORD["std"][name]
        assert std is not None and 0.0 < std < abs(RECORD["closure"][name])


def test_shipped_closure_reproduces_its_recorded_score(shipped_predictions):
    score = paper.score(shipped_predictions)
    assert score["overall"] == pytest.approx(RECORD["score"]["overall"], abs=2e-3)


def test_accuracy_against_the_paper(shipped_predictions):
    """Regression pin: fails if the calibrated model falls behind what it achieved.

    On the 0.1 mm rows pdjax beats the paper's own model (0.200); on the 0.5 mm rows it does
    not (paper 0.095; docs/MODEL.md §13 says why), so that size is pinned at the shipped value.
    """
    score = paper.score(shipped_predictions)["by_diameter"]
    assert score[0.1] < PAPER["by_diameter"][0.1]
    assert score[0.5] < RECORD["score"]["by_diameter"]["0.5"] + 0.01


def test_leave_one_out_is_recorded_and_out_of_sample():
    loo = RECORD["leave_one_out"]
    assert len(loo["predictions"]) == 6
    assert loo["score"]["overall"] >= RECORD["score"]["overall"] - 1e-9  # out of sample cannot fit better
    assert loo["score"]["overall"] < 0.5


def test_trends_emerge_from_the_calibrated_model(shipped_predictions):
    zeta = {k: np.array(v) for k, v in shipped_predictions.items()}
    # damping grows with particle size at every packing (modes 1-5 averaged in log)
    for p in (0.5, 0.9, 1.0):
        assert np.log(zeta[(0.5, p)]).mean() > np.log(zeta[(0.1, p)]).mean()
    # the fifth mode is damped most in every visible configuration
    assert all(np.argmax(z) == 4 for z in zeta.values())


def test_prediction_gradient_matches_finite_differences():
    key = [(0.5, 0.9)]
    beam = paper_beam()
    bands = calibration.beam_bands(beam)
    theta = calibration.to_unconstrained(CLOSURE)

    def f(t):
        return jnp.sum(jnp.log(calibration.predict(calibration.from_unconstrained(t), key, beam, bands=bands)))

    g = np.asarray(jax.jit(jax.grad(f))(theta))  # eagerly, op by op, it took minutes
    fj = jax.jit(f)
    for i in range(3):
        h = 1e-4
        e = jnp.zeros(3).at[i].set(h)
        fd = (float(fj(theta + e)) - float(fj(theta - e))) / (2 * h)
        assert g[i] == pytest.approx(fd, rel=2e-3, abs=1e-4)


def test_shipped_covariance_is_the_records_std():
    """The record's θ covariance is symmetric positive definite, and ``Fit.std`` of it (the
    delta method through ``from_unconstrained``) is the record's std of every parameter."""
    theta, cov = calibration.shipped_covariance()
    cov = np.asarray(cov)
    np.testing.assert_allclose(cov, cov.T, rtol=1e-12)
    assert np.all(np.linalg.eigvalsh(cov) > 0)
    fit = calibration.Fit(CLOSURE, theta, jnp.asarray(RECORD["loss"]), jnp.asarray(cov), 0, ())
    for name in calibration.NAMES:
        assert fit.std()[name] == pytest.approx(RECORD["std"][name], rel=1e-9), name


def test_delta_std_is_exact_for_a_linear_map_and_first_order_otherwise():
    """``delta_std``: for y = Aθ, std = √diag(AΣAᵀ) exactly; for a non-linear y, the std of a
    large Monte Carlo sample of θ ~ N(θ₀, Σ) (small Σ: the first-order regime) within 2 %."""
    rng = np.random.default_rng(0)
    a = rng.normal(size=(4, 3))
    m = rng.normal(size=(3, 3))
    cov = m @ m.T + 0.1 * np.eye(3)
    theta = jnp.asarray([0.3, -0.2, 0.5])
    value, std = calibration.delta_std(lambda t: jnp.asarray(a) @ t, theta, jnp.asarray(cov))
    np.testing.assert_allclose(np.asarray(value), a @ np.asarray(theta), rtol=1e-12)
    np.testing.assert_allclose(np.asarray(std), np.sqrt(np.diag(a @ cov @ a.T)), rtol=1e-12)

    def f(t):
        return {"y": jnp.exp(t[0]) * jnp.sin(t[1]) + t[2] ** 2}

    small = 1e-4 * cov
    _, std, aux = calibration.delta_std(lambda t: (f(t), t[0]), theta, jnp.asarray(small), has_aux=True)
    sample = rng.multivariate_normal(np.asarray(theta), small, size=200_000)
    y = np.exp(sample[:, 0]) * np.sin(sample[:, 1]) + sample[:, 2] ** 2
    assert float(aux) == 0.3 and float(std["y"]) == pytest.approx(y.std(), rel=0.02)


def test_laplace_covariance_matches_finite_differences():
    """The uncertainty the record ships: its Jacobian against central differences of the
    residuals, σ²(JᵀJ)⁻¹ recomputed from those, and ``Fit.std`` (delta method) against
    differences of ``from_unconstrained``."""
    keys = [(0.5, 0.9)]
    beam = paper_beam()
    bands = calibration.beam_bands(beam)
    theta = calibration.to_unconstrained(CLOSURE)
    r, jac, cov = (np.asarray(x) for x in calibration.laplace_covariance(theta, keys))
    data = (jnp.array([0.5e-3]), jnp.array([0.9]), jnp.array([MEASURED[keys[0]]]))
    res = jax.jit(lambda t: calibration.residuals(t, *data, beam, bands))
    h = 1e-4
    fd = np.stack([(np.asarray(res(theta + h * e)) - np.asarray(res(theta - h * e))) / (2 * h)
                   for e in np.eye(3)], axis=1)
    np.testing.assert_allclose(r, np.asarray(res(theta)), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(jac, fd, rtol=2e-3, atol=1e-4)
    np.testing.assert_allclose(cov, np.sum(r**2) / (r.size - 3) * np.linalg.inv(fd.T @ fd), rtol=2e-2)
    fit = calibration.Fit(CLOSURE, theta, jnp.mean(jnp.asarray(r) ** 2), jnp.asarray(cov), 0, tuple(keys))
    for i, name in enumerate(calibration.NAMES):
        e = h * np.eye(3)[i]
        dp = (float(getattr(calibration.from_unconstrained(theta + e), name))
              - float(getattr(calibration.from_unconstrained(theta - e), name))) / (2 * h)
        assert fit.std()[name] == pytest.approx(abs(dp) * math.sqrt(cov[i, i]), rel=1e-6), name


def test_calibrate_rejects_withheld_keys():
    with pytest.raises(ValueError, match=r"\(0\.3, 1\.0\)"):
        calibration.calibrate([(0.3, 1.0)], max_steps=1)


@pytest.mark.slow
def test_linearised_route_agrees_with_the_time_domain_simulation():
    """The prediction route against the simulation of the test at the calibration's level
    (the spheres stay seated there: docs/MODEL.md §13)."""
    beam = paper_beam()
    s = calibration.SETTINGS
    sys_ = calibration.system(CLOSURE, beam, ParticleBed(TUNGSTEN_CARBIDE, 0.5e-3, 1.0), num_modes=4)
    _, z_lin = linear_damping(sys_, modes=3, resolution_hz=1.0, force_rms=s["force_rms_n"],
                              iterations=s["iterations"])
    # a short record (one 1 s period after 0.15 s) at the calibration's 1 Hz lines
    est = frf_damping(sys_, modes=3, force_rms=s["force_rms_n"], resolution_hz=1.0, averages=1, transient=0.15)
    ratio = np.asarray(est.zeta) / np.asarray(z_lin)
    assert np.all(np.abs(np.log(ratio)) < math.log(1.15)), ratio
    ledger = {k: float(v[-1]) for k, v in est.response.ledger.items()}
    assert 0.1 < ledger["shear"] / ledger["impact"] < 10.0  # both mechanisms at work at full packing


def test_record_is_json_with_units():
    text = json.dumps(RECORD)
    assert "contact_modulus" in text and RECORD["units"]["contact_modulus"] == "Pa"
