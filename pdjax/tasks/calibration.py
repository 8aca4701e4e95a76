"""Calibration of the granular-bed closure against the paper's measured damping (Table 4).

Three global, physical parameters (docs/MODEL.md §13, "Calibration"), the same for every
particle size, packing and mode:

* ``contact_modulus`` E_c (Pa): modulus of the particle–wall Hertz contacts that carry
  each equivalent sphere (``pdjax.bed.impact.wall_contact_count``);
* ``restitution`` e of those contacts;
* ``pressure_scale``: factor on the gravity (Janssen) pressure between particle layers,
  i.e. on the Coulomb shear force.

They are fitted by L-BFGS (optax) to the visible Table-4 values through the linearised
model of ``pdjax.model.linear`` at the test level ``force_rms`` (the prediction route; the
time-domain simulation checks it, tests/tasks/test_calibration.py). The loss is the mean squared
log10 error; the uncertainty is the Laplace (Gauss–Newton) covariance of the fitted
unconstrained parameters. The shipped fit lives in ``pdjax/data/calibration.json``.
"""

import functools
import json
import math
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from pdjax import paper
from pdjax._validate import PdjaxInputError
from pdjax.bed.closure import NAMES, UNITS, Closure, load, record  # noqa: F401 (load, record: re-exported)
from pdjax.bed.impact import restitution_table
from pdjax.bed.material import TUNGSTEN_CARBIDE
from pdjax.bed.packing import ParticleBed
from pdjax.model.bands import mode_bands
from pdjax.model.excitation import TEST_BAND_HZ, TEST_FORCE_RMS
from pdjax.model.response import linear_damping
from pdjax.model.system import modal_system
from pdjax.paper.specimens import paper_beam
from pdjax.structures.base import AbstractStructure
from pdjax.structures.beam import Beam

#: The model settings every calibrated prediction uses (docs/MODEL.md §13).
SETTINGS = {
    "num_modes": 6,  # elastic modes in the model; five are reported
    "spheres_per_hole": 5,
    "force_rms_n": TEST_FORCE_RMS,  # test level: random force over 0-6.4 kHz, N RMS
    "band_hz": TEST_BAND_HZ,
    "resolution_hz": 1.0,
    "iterations": 4,  # fixed-point passes of the shear linearisation
}


def system(closure: Closure, structure: AbstractStructure, beds, **kwargs):
    """``modal_system`` of ``structure`` with ``beds`` under ``closure``, with the calibrated
    predictions' model settings (``SETTINGS``; ``kwargs`` passed on)."""
    kwargs.setdefault("num_modes", SETTINGS["num_modes"])
    kwargs.setdefault("spheres_per_hole", SETTINGS["spheres_per_hole"])
    return modal_system(structure, beds, **closure.parameters(), **kwargs)


def _e_min():
    return float(restitution_table()[1].min()) + 1e-3


def to_unconstrained(closure: Closure):
    """θ = (ln E_c, logit of e on [e_min, 1], ln pressure scale)."""
    lo = _e_min()
    u = (closure.restitution - lo) / (1.0 - lo)
    return jnp.stack([jnp.log(closure.contact_modulus), jnp.log(u / (1.0 - u)), jnp.log(closure.pressure_scale)])


#: Box on (ln E_c, ln pressure scale) that keeps a line search's trial steps physical.
_LOG_BOX = ((math.log(1e4), math.log(1e12)), (math.log(1e-4), math.log(1e3)))


def from_unconstrained(theta):
    """Inverse of ``to_unconstrained`` (trial points outside ``_LOG_BOX`` are clipped to it)."""
    lo = _e_min()
    (m_lo, m_hi), (p_lo, p_hi) = _LOG_BOX
    return Closure(jnp.exp(jnp.clip(theta[0], m_lo, m_hi)), lo + (1.0 - lo) * jax.nn.sigmoid(theta[1]),
                   jnp.exp(jnp.clip(theta[2], p_lo, p_hi)))


def _data(keys, measured=None):
    """(diameters m, packings, measured ζ) of ``keys`` from ``measured`` (default Table 4)."""
    table = paper.table4("experiment") if measured is None else measured
    return (*paper.configurations(keys), jnp.array([table[k] for k in keys]))


def beam_bands(beam):
    """Static search bands of the calibrated predictions on ``beam`` (its empty modes)."""
    return mode_bands(modal_system(beam, None, num_modes=SETTINGS["num_modes"]).elastic_frequencies_hz(5))


def predict(closure: Closure, keys, beam: Beam | None = None, material=TUNGSTEN_CARBIDE, bands=None):
    """Damping ratios of modes 1–5, shape (len(keys), 5), for configurations ``keys`` =
    [(diameter_mm, Θ), …] of ``material`` in every hole of ``beam`` (default: the paper's).

    Under ``jit``, pass a concrete ``beam`` and its ``bands`` (``mode_bands`` of its empty
    frequencies), which are static data of the FRF's search windows.
    """
    beam = paper_beam() if beam is None else beam
    bands = beam_bands(beam) if bands is None else bands
    return predict_arrays(closure, *paper.configurations(keys), beam, bands, material)


def predict_arrays(closure, diameters, packings, beam, bands, material=TUNGSTEN_CARBIDE):
    """``predict`` on arrays of diameters (m) and packings (traceable: ``bands`` static)."""
    def one(diameter, packing):
        sys = system(closure, beam, ParticleBed(material, diameter, packing))
        return linear_damping(sys, resolution_hz=SETTINGS["resolution_hz"], bands=bands,
                              iterations=SETTINGS["iterations"], force_rms=SETTINGS["force_rms_n"],
                              band_hz=SETTINGS["band_hz"])[1]

    return jax.vmap(one)(diameters, packings)


def residuals(theta, diameters, packings, measured, beam, bands):
    """log10(ζ_pred/ζ_exp) for every value, flattened (predictions clipped to [1e-5, 0.5]);
    ``diameters`` (m), ``packings`` and ``measured`` (configurations, 5) are arrays."""
    zeta = predict_arrays(from_unconstrained(theta), diameters, packings, beam, bands)
    return (jnp.log10(jnp.clip(zeta, 1e-5, 0.5)) - jnp.log10(measured)).ravel()


@functools.cache
def _paper_fit_functions():
    """Jitted L-BFGS step and residual Jacobian on the paper's beam, built once: the data
    are arguments, so refits on other subsets of the same size reuse the compilation."""
    beam = paper_beam()
    bands = beam_bands(beam)
    optimiser = optax.lbfgs()

    def loss(theta, *data):
        return jnp.mean(residuals(theta, *data, beam, bands) ** 2)

    value_and_grad = optax.value_and_grad_from_state(loss)

    @jax.jit
    def step(theta, state, data):
        value, grad = value_and_grad(theta, *data, state=state)
        updates, state = optimiser.update(grad, state, theta, value=value, grad=grad,
                                          value_fn=lambda t: loss(t, *data))
        return optax.apply_updates(theta, updates), state, value

    def jacobian(theta, data):  # eager: under jit, jacfwd's tangent and primal solves can run as
        # concurrent batched LAPACK calls and wedge XLA's thread pool (pdjax._linalg); seen here
        def res(t):
            return residuals(t, *data, beam, bands)

        return res(theta), jax.jacfwd(res)(theta)

    return optimiser, step, jacobian, jax.jit(lambda theta, data: loss(theta, *data))


def laplace_covariance(theta, keys, measured=None):
    """Residuals r, their Jacobian J = ∂r/∂θ (``jacfwd``) and the Laplace (Gauss–Newton)
    covariance σ²(JᵀJ)⁻¹ of the unconstrained parameters ``theta`` fitted to ``keys``
    (σ² = Σr²/(values − parameters)); ``measured`` as in ``calibrate``."""
    r, jac = _paper_fit_functions()[2](theta, _data(keys, measured))
    dof = max(r.size - theta.size, 1)
    return r, jac, jnp.sum(r**2) / dof * jnp.linalg.inv(jac.T @ jac)


class Fit(eqx.Module):
    """Result of ``calibrate``: the closure, its loss and Laplace uncertainty."""

    closure: Closure
    theta: jax.Array
    loss: jax.Array  # mean squared log10 error
    covariance: jax.Array  # of theta
    steps: int = eqx.field(static=True)
    keys: tuple = eqx.field(static=True)

    def std(self):
        """One-sigma uncertainty of each parameter in its own unit (delta method)."""
        s = np.sqrt(np.diag(np.asarray(self.covariance)))
        c = self.closure
        lo = _e_min()
        de = float((c.restitution - lo) * (1.0 - (c.restitution - lo) / (1.0 - lo)))
        return {"contact_modulus": float(c.contact_modulus * s[0]), "restitution": float(de * s[1]),
                "pressure_scale": float(c.pressure_scale * s[2])}


def shipped_covariance():
    """θ of the shipped closure (``to_unconstrained``) and its Laplace covariance, the record's
    ``covariance`` (3 × 3): what ``delta_std`` propagates into a prediction."""
    return to_unconstrained(load()), jnp.asarray(record()["covariance"], jnp.float64)


def delta_std(predict_theta, theta, covariance, has_aux=False):
    """``(value, std)`` of ``predict_theta(θ)`` (a pytree of real arrays) by the delta method: its
    forward-mode Jacobian J in θ, one pass per parameter, and std = √diag(J Σ Jᵀ) leaf by leaf.
    With ``has_aux``, ``predict_theta`` returns ``(value, aux)`` and this ``(value, std, aux)``."""
    basis = jnp.eye(theta.shape[0], dtype=theta.dtype)
    if has_aux:
        value, tangents, aux = jax.vmap(lambda v: jax.jvp(predict_theta, (theta,), (v,), has_aux=True),
                                        out_axes=(None, 0, None))(basis)
    else:
        value, tangents = jax.vmap(lambda v: jax.jvp(predict_theta, (theta,), (v,)), out_axes=(None, 0))(basis)

    def std(t):  # t: (parameters, ...)
        flat = t.reshape(t.shape[0], -1)
        return jnp.sqrt(jnp.maximum(jnp.einsum("ik,ij,jk->k", flat, covariance, flat), 0.0)).reshape(t.shape[1:])

    std = jax.tree.map(std, tangents)
    return (value, std, aux) if has_aux else (value, std)


def default_start():
    """Starting point: a bed 1000× softer than solid WC–steel, e = 0.5, gravity pressure."""
    return Closure(jnp.asarray(1.6e8), jnp.asarray(0.5), jnp.asarray(1.0))


def calibrate(keys=None, start: Closure | None = None, max_steps=40, tol=1e-7, progress=None, measured=None,
              uncertainty=True):
    """Fit the closure to the visible Table-4 values of ``keys`` (default: all visible).

    **Arguments:** ``start`` closure (default ``default_start()``); at most ``max_steps``
    L-BFGS steps, stopping when the loss improves by less than ``tol``; ``progress(step,
    loss, seconds)`` called after each step; ``measured`` {key: [ζ1..ζ5]} to fit instead
    of Table 4 (e.g. synthetic data); ``uncertainty`` False skips the Laplace covariance
    (``laplace_covariance``; NaN then: leave-one-out refits need none).
    **Returns** a ``Fit``.
    """
    table = paper.table4("experiment") if measured is None else measured
    keys = tuple(sorted(table) if keys is None else keys)
    missing = [k for k in keys if k not in table]
    if missing:
        raise PdjaxInputError(f"keys {missing} have no measured values (withheld or unknown); "
                              f"allowed: {sorted(table)}")
    data = _data(keys, table)
    optimiser, step, _, loss = _paper_fit_functions()
    theta = to_unconstrained(default_start() if start is None else start)
    state = optimiser.init(theta)
    clock, previous, steps = time.time(), math.inf, 0
    for steps in range(1, max_steps + 1):
        theta, state, value = step(theta, state, data)
        value = float(value)
        if progress is not None:
            progress(steps, value, time.time() - clock)
        if not math.isfinite(value):
            raise FloatingPointError(f"calibration loss became {value} at step {steps}")
        if previous - value < tol:
            break
        previous = value
    final = loss(theta, data)
    if not uncertainty:
        return Fit(from_unconstrained(theta), theta, final, jnp.full((theta.size,) * 2, jnp.nan), steps, keys)
    covariance = laplace_covariance(theta, keys, measured)[2]
    return Fit(from_unconstrained(theta), theta, final, covariance, steps, keys)


def leave_one_out(fit: Fit, max_steps=12, tol=1e-6, progress=None):
    """Refit without each configuration in turn (from ``fit``'s closure) and predict it.

    Each refit runs in a fresh process (``pdjax --no-cache calibrate --without D,THETA``):
    a second large jitted fit in the process of a first one has been seen to hang in
    XLA's CPU runtime (docs/MODEL.md §13). **Returns** {key: [ζ modes 1–5]} of
    out-of-sample predictions.
    """
    import os
    import subprocess
    import sys

    start = json.dumps({n: float(getattr(fit.closure, n)) for n in NAMES})
    out = {}
    for i, key in enumerate(fit.keys):
        command = [sys.executable, "-m", "pdjax.app.cli", "--no-cache", "calibrate", "--without", f"{key[0]},{key[1]}",
                   "--start", start, "--max-steps", str(max_steps), "--tol", str(tol)]
        proc = subprocess.run(command, env={**os.environ, "EQX_ON_ERROR": "nan"}, capture_output=True, text=True,
                              timeout=3600)
        if proc.returncode != 0:
            raise RuntimeError(f"leave-one-out refit without {key} failed: {proc.stderr.strip().splitlines()[-1:]}")
        out[key] = json.loads(proc.stdout.strip().splitlines()[-1])["prediction"]
        if progress is not None:
            progress(i + 1, len(fit.keys), key)
    return out


def to_json(fit: Fit, loo=None, seconds=None):
    """The shipped record of ``fit`` (and its leave-one-out predictions)."""
    c = fit.closure
    zeta = np.asarray(predict(c, fit.keys))
    preds = {k: [float(z) for z in zeta[i]] for i, k in enumerate(fit.keys)}
    rec = {
        "source": "pdjax.tasks.calibration.calibrate on the visible rows of Table 4 (0.3 mm rows withheld); "
                  "refit with `pdjax reproduce --recalibrate` or `python optimise/calibrate.py`",
        "settings": SETTINGS,
        "closure": {n: float(getattr(c, n)) for n in NAMES},
        "std": fit.std(),
        "covariance": np.asarray(fit.covariance).tolist(),  # of θ (``to_unconstrained``): zeta_std
        "units": UNITS,
        "loss": float(fit.loss),
        "steps": fit.steps,
        "fitted_to": [list(k) for k in fit.keys],
        "score": paper.score(preds),
    }
    if loo is not None:
        rec["leave_one_out"] = {"predictions": [[*k, v] for k, v in loo.items()], "score": paper.score(loo)}
    if seconds is not None:
        rec["seconds"] = seconds
    return rec


#: Where ``pdjax calibrate`` writes the record by default: the shipped one, in the source tree.
RECORD = "pdjax/data/calibration.json"


def run(out=RECORD, leave_one_out_refits=False, max_steps=40, tol=1e-7, without=None,
        start=None, progress=None):
    """Refit the closure and write its record to ``out`` (``pdjax calibrate``; run it with
    ``EQX_ON_ERROR=nan``, as ``optimise/calibrate.py`` and ``pdjax reproduce --recalibrate`` do).

    **Arguments:** ``leave_one_out_refits`` also refits without each configuration in turn
    and records its out-of-sample prediction (``leave_one_out``);
    at most ``max_steps`` L-BFGS steps, stopping when the loss improves by less than ``tol``;
    ``start`` {name: value} of ``NAMES``, the starting closure (default ``default_start()``);
    ``progress(text)`` receives progress lines. With ``without`` = (diameter_mm, Θ), refits
    without that configuration instead, writes nothing and **returns** {"without", "closure",
    "prediction"} (one refit of ``leave_one_out``); otherwise **returns** the written record.
    """
    from pdjax import io

    clock = time.time()
    say = progress or (lambda text: None)
    if start is not None:
        if sorted(start) != sorted(NAMES):
            raise PdjaxInputError(f"start = {start!r} must give exactly {', '.join(NAMES)}")
        start = Closure(**{n: jnp.asarray(float(start[n])) for n in NAMES})
    if without is not None:
        left = tuple(float(v) for v in without)
        keys = [k for k in sorted(paper.table4("experiment")) if k != left]
        if len(keys) == len(paper.table4("experiment")):
            raise PdjaxInputError(f"without = {left} is not one of the measured configurations "
                                  f"{sorted(paper.table4('experiment'))}")
        sub = calibrate(keys, start=start, max_steps=max_steps, tol=tol, uncertainty=False)
        beam = paper_beam()
        bands = beam_bands(beam)  # jitted with them as constants: eagerly the prediction runs op by op (minutes)
        prediction = [float(z) for z in np.asarray(jax.jit(lambda c: predict(c, [left], beam, bands=bands))(
            sub.closure))[0]]
        return {"without": list(left), "closure": {n: float(getattr(sub.closure, n)) for n in NAMES},
                "prediction": prediction}
    fit = calibrate(start=start, max_steps=max_steps, tol=tol,
                    progress=lambda s, v, t: say(f"  step {s:2d}  loss {v:.6f}  {t:.0f} s"))
    say(f"closure {to_json(fit)['closure']}  std {fit.std()}")
    loo = None
    if leave_one_out_refits:
        loo = leave_one_out(fit, progress=lambda i, n, k: say(f"  leave-one-out [{i}/{n}] without {k}"))
    rec = to_json(fit, loo, seconds=round(time.time() - clock, 1))
    io.write_json(out, rec)
    say(f"score {rec['score']}" + (f"  leave-one-out {rec['leave_one_out']['score']}" if loo else ""))
    say(f"wrote {out} in {time.time() - clock:.0f} s")
    return rec
