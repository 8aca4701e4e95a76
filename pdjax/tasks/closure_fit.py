"""Fit of the granular closure (``pdjax.bed.closure.GranularClosure``) to the visible Table-4 rows
at the paper's test level (docs/MODEL.md §18; ``pdjax closure``).

* **Level.** The paper's "excitation force amplitude of 10 N" for a broadband random force is
  read as 10 N RMS over 0–6.4 kHz (``TEST_LEVEL_N``): the RMS is what an analyser sets and
  reports for random excitation, and a Gaussian signal has no finite peak.
* **Host damping.** The filled beam's structure damps as the empty drilled beam (Table 3) except
  where a filled measurement lies below that value (mode 2: 0.00133 at 0.1 mm, Θ = 50 %,
  against 0.00250 empty): the filled beam cannot damp less than its host, so the host's share of
  that mode is at most the smallest visible filled value (``host_damping``).
* **Weights.** A half-power bandwidth 2ζf read from spectral lines Δf apart (``LINE_SPACING_HZ``)
  is uncertain by about Δf/√6 (two edges, each uniform within ±Δf/2), i.e. σ = Δf/(√6·2ζf·ln 10)
  in log10 ζ; each residual is divided by √(σ² + ``MODEL_SIGMA``²), so peaks 1–4 lines wide
  (modes 1–2) count less than the broad ones.
* **Fit.** Levenberg–Marquardt (Gauss–Newton with ``jacfwd``) on parameters mapped into their
  pre-fixed ranges log-uniformly by a logistic function; 1σ from the Laplace covariance; a
  parameter within 2 % (of its log-range) of a bound is reported as at its bound.
"""

import functools
import math
import time

import jax
import jax.numpy as jnp
import numpy as np

from pdjax import paper
from pdjax._validate import PdjaxInputError
from pdjax.bed.closure import GRANULAR, GRANULAR_NAMES, GranularClosure, granular_record, load_granular
from pdjax.bed.granular import LIFT_COEFFICIENT
from pdjax.bed.material import TUNGSTEN_CARBIDE
from pdjax.bed.packing import ParticleBed
from pdjax.model.excitation import PAPER_FORCE_RMS
from pdjax.model.response import linear_damping
from pdjax.model.system import modal_system
from pdjax.paper.specimens import SOLID_BEAM_FREQUENCIES_HZ, paper_beam
from pdjax.tasks.calibration import beam_bands

#: The paper's test level (§7.1), read as the random force's RMS over 0–6.4 kHz, N.
TEST_LEVEL_N = PAPER_FORCE_RMS
#: Spectral line spacing assumed for the paper's analyser: 6.4 kHz over 3200 lines, Hz.
LINE_SPACING_HZ = 2.0
#: Model error assumed in log10 ζ when weighting the residuals (the accuracy aimed at).
MODEL_SIGMA = 0.1
#: Model settings of the fit and of every granular prediction.
SETTINGS = {"num_modes": 6, "spheres_per_hole": 5, "resolution_hz": 1.0, "iterations": 1024,
            "band_hz": 6400.0}


def host_damping():
    """Structural damping of the filled beam's modes 1–6: the empty drilled beam's (Table 3), capped
    at the smallest visible filled measurement of each mode (module docstring)."""
    measured = np.array(list(paper.table4("experiment").values()))
    with jax.ensure_compile_time_eval():  # constants, also when asked for inside a traced function
        empty = np.asarray(paper_beam().structural_damping(SETTINGS["num_modes"]), float)
    host = np.minimum(empty[:5], measured.min(axis=0))
    return np.concatenate([host, empty[5:]])


def specimen_kwargs(structure, num_modes, closure):
    """``modal_system`` keywords of a granular prediction on the paper's ``structure`` with
    ``num_modes`` modes: the closure, the fit's spheres per hole and, on the beam, the fit's
    host damping (for as many modes as it gives)."""
    kwargs = {"granular": closure, "spheres_per_hole": SETTINGS["spheres_per_hole"]}
    if structure == "beam" and num_modes <= SETTINGS["num_modes"]:
        kwargs["zeta"] = host_damping()[:num_modes]
    return kwargs


def log_sigma(zeta, frequency_hz=SOLID_BEAM_FREQUENCIES_HZ[:5]):
    """Uncertainty (log10) of measured ζ (…, modes) at their resonances ``frequency_hz`` from
    the line spacing, with the model error."""
    frequency_hz = np.asarray(frequency_hz, float)
    lines = LINE_SPACING_HZ / math.sqrt(6.0) / (2.0 * np.asarray(zeta) * frequency_hz * math.log(10.0))
    return np.sqrt(lines**2 + MODEL_SIGMA**2)


def _bounds(name):
    return math.log(GRANULAR[name]["lower"]), math.log(GRANULAR[name]["upper"])


def to_closure(theta):
    """θ → closure: each parameter log-uniformly inside its pre-fixed range, by a logistic map."""
    values = []
    for t, n in zip(theta, GRANULAR_NAMES):
        lo, hi = _bounds(n)
        # kept 1e-9 inside the range: a saturated logistic would round onto the bound, which the
        # closure's own range check rejects (an LM trial step that far is then simply worse)
        values.append(jnp.exp(lo + (hi - lo) * jnp.clip(jax.nn.sigmoid(t), 1e-9, 1.0 - 1e-9)))
    return GranularClosure(*values)


def to_theta(closure):
    out = []
    for n in GRANULAR_NAMES:
        lo, hi = _bounds(n)
        u = min(max((math.log(float(getattr(closure, n))) - lo) / (hi - lo), 1e-6), 1.0 - 1e-6)  # a bound: just inside
        out.append(math.log(u / (1.0 - u)))
    return jnp.asarray(out)


def system(closure: GranularClosure, structure, beds, **kwargs):
    """``modal_system`` of ``structure`` with ``beds`` under the granular ``closure`` and the
    fit's settings (``SETTINGS``; ``kwargs`` passed on)."""
    kwargs.setdefault("num_modes", SETTINGS["num_modes"])
    kwargs.setdefault("spheres_per_hole", SETTINGS["spheres_per_hole"])
    return modal_system(structure, beds, granular=closure, **kwargs)


@functools.cache
def _functions():
    """Jitted predictions and residual Jacobian on the paper's beam, built once (constants, also
    when first asked for inside a traced function)."""
    with jax.ensure_compile_time_eval():
        beam = paper_beam()
        bands = beam_bands(beam)
        zeta = jnp.asarray(host_damping())

    def predict(closure, diameters, packings, force_rms):
        def one(d, p):
            sys = system(closure, beam, ParticleBed(TUNGSTEN_CARBIDE, d, p), zeta=zeta)
            return linear_damping(sys, bands=bands, resolution_hz=SETTINGS["resolution_hz"],
                                  iterations=SETTINGS["iterations"], force_rms=force_rms,
                                  band_hz=SETTINGS["band_hz"]).zeta

        return jax.vmap(one)(diameters, packings)

    def residuals(theta, diameters, packings, measured, sigma, force_rms):
        z = predict(to_closure(theta), diameters, packings, force_rms)
        return ((jnp.log10(jnp.clip(z, 1e-5, 0.5)) - jnp.log10(measured)) / sigma).ravel()

    jac = jax.jit(lambda theta, *data: (residuals(theta, *data), jax.jacfwd(residuals)(theta, *data)))
    return jax.jit(predict), jac


def predict_arrays(closure: GranularClosure, diameters, packings, force_rms=TEST_LEVEL_N):
    """``predict`` on arrays of diameters (m) and Θ: ζ (n, 5), compiled once per shape and
    traceable (``jit``, ``grad`` through the fixed point's implicit derivative)."""
    return _functions()[0](closure, diameters, packings, jnp.asarray(force_rms, jnp.float64))


def predict(closure: GranularClosure, keys, force_rms=TEST_LEVEL_N):
    """ζ of modes 1–5, (len(keys), 5), of the paper's beam with WC beds ``keys`` =
    [(diameter_mm, Θ), …] under ``closure`` at ``force_rms`` N (the fit's host damping)."""
    return np.asarray(predict_arrays(closure, *paper.configurations(keys), force_rms))


def default_start():
    """Start of the fit: each parameter at the log-centre of its range."""
    return GranularClosure(*(math.sqrt(GRANULAR[n]["lower"] * GRANULAR[n]["upper"]) for n in GRANULAR_NAMES))


def fit(keys=None, start=None, steps=8, force_rms=TEST_LEVEL_N, progress=None):
    """Levenberg–Marquardt fit of the granular closure to the visible Table-4 rows ``keys``
    (default all). **Returns** ``(closure, theta, covariance, loss)``; ``progress(step, loss,
    seconds)`` after each step."""
    table = paper.table4("experiment")
    keys = sorted(table) if keys is None else list(keys)
    missing = [k for k in keys if k not in table]
    if missing:
        raise PdjaxInputError(f"keys {missing} have no visible measurement; allowed: {sorted(table)}")
    measured = np.array([table[k] for k in keys])
    data = (*paper.configurations(keys), jnp.asarray(measured),
            jnp.asarray(log_sigma(measured)), jnp.asarray(force_rms, jnp.float64))
    jac = _functions()[1]
    theta = to_theta(default_start() if start is None else start)
    clock, damp = time.time(), 1e-2
    r, j = jac(theta, *data)
    loss = float(jnp.mean(r**2))
    for step in range(1, steps + 1):
        a, g = j.T @ j, j.T @ r
        trial = theta - jnp.linalg.solve(a + damp * jnp.diag(jnp.diag(a) + 1e-12), g)
        r_t, j_t = jac(trial, *data)
        loss_t = float(jnp.mean(r_t**2))
        if math.isfinite(loss_t) and loss_t < loss:
            improved = loss - loss_t
            theta, r, j, loss, damp = trial, r_t, j_t, loss_t, damp / 3.0
        else:
            improved, damp = math.inf, damp * 10.0
        if progress is not None:
            progress(step, loss, time.time() - clock)
        if improved < 1e-6:
            break
    dof = max(r.size - theta.size, 1)
    covariance = float(jnp.sum(r**2)) / dof * np.linalg.pinv(np.asarray(j.T @ j))
    return to_closure(theta), theta, covariance, loss


def leave_one_out(closure, steps=6, force_rms=TEST_LEVEL_N, progress=None):
    """Refit without each visible configuration in turn (from ``closure``) and predict it.
    **Returns** {key: [ζ modes 1–5]} of out-of-sample predictions."""
    keys = sorted(paper.table4("experiment"))
    out = {}
    for i, left in enumerate(keys):
        sub = fit([k for k in keys if k != left], start=closure, steps=steps, force_rms=force_rms)[0]
        out[left] = [float(z) for z in predict(sub, [left], force_rms)[0]]
        if progress is not None:
            progress(i + 1, len(keys), left)
    return out


def shipped_covariance():
    """θ of the shipped granular closure (``to_theta``) and its Laplace covariance in θ, the
    record's ``covariance`` (4 × 4): what ``calibration.delta_std`` propagates into a prediction."""
    return to_theta(load_granular()), jnp.asarray(granular_record()["covariance"], jnp.float64)


def parameters_record(closure, theta, covariance):
    """``{NAME: {"value", "std", "lower", "upper", "unit", "meaning", "source", "at_bound"}}``."""
    out = {}
    for i, n in enumerate(GRANULAR_NAMES):
        spec = GRANULAR[n]
        lo, hi = spec["lower"], spec["upper"]
        s = float(jax.nn.sigmoid(theta[i]))
        value = float(getattr(closure, n))
        log_lo, log_hi = _bounds(n)  # delta method through value = exp(lo + (hi - lo) s(θ))
        std = value * (log_hi - log_lo) * s * (1.0 - s) * math.sqrt(max(covariance[i, i], 0.0))
        out[n] = {"value": value, "std": std, "lower": lo, "upper": hi, "unit": spec["unit"],
                  "meaning": spec["meaning"], "source": spec["source"],
                  "at_bound": bool(min(s, 1.0 - s) < 0.02)}
    return out


def run(out="pdjax/data/granular.json", steps=8, force_rms=TEST_LEVEL_N, progress=None, loo_steps=3, start=None):
    """Fit (from ``start``, default ``default_start()``), score and write the granular closure's
    record (``pdjax closure --refit``); then, with ``loo_steps`` > 0, refit without each
    configuration in turn and write the record again with the leave-one-out predictions and score."""
    from pdjax import io

    say = progress or (lambda text: None)
    clock = time.time()
    closure, theta, covariance, loss = fit(start=start, steps=steps, force_rms=force_rms,
                                           progress=lambda s, v, t: say(f"  step {s}  loss {v:.4f}  {t:.0f} s"))
    keys = sorted(paper.table4("experiment"))
    zeta = predict(closure, keys, force_rms)
    withheld = [k for k in paper.KEYS if k not in keys]
    rec = {
        "source": "pdjax.tasks.closure_fit.fit on the visible rows of Table 4 (0.3 mm rows withheld)",
        "force_rms_n": force_rms,
        "settings": SETTINGS,
        "host_damping": [float(z) for z in host_damping()],
        "line_spacing_hz": LINE_SPACING_HZ,
        "model_sigma": MODEL_SIGMA,
        "lift_coefficient": LIFT_COEFFICIENT,
        "parameters": parameters_record(closure, theta, covariance),
        "covariance": np.asarray(covariance).tolist(),  # in θ (``to_theta``), for ``shipped_covariance``
        "loss": loss,
        "score": paper.score({k: [float(z) for z in zeta[i]] for i, k in enumerate(keys)}),
        "predictions": [[*k, [float(z) for z in zeta[i]]] for i, k in enumerate(keys)],
        "withheld_predictions": [[*k, [float(z) for z in row]]
                                 for k, row in zip(withheld, predict(closure, withheld, force_rms))],
        "seconds": round(time.time() - clock, 1),
    }
    io.write_json(out, rec)
    say(f"score {rec['score']}  wrote {out}")
    if loo_steps:
        loo = leave_one_out(closure, loo_steps, force_rms,
                            lambda i, n, k: say(f"  leave-one-out [{i}/{n}] without {k}"))
        rec["leave_one_out"] = {"predictions": [[*k, v] for k, v in loo.items()], "score": paper.score(loo),
                                "steps": loo_steps}
        rec["seconds"] = round(time.time() - clock, 1)
        io.write_json(out, rec)
        say(f"leave-one-out {rec['leave_one_out']['score']}  wrote {out}")
    return rec
