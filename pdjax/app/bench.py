"""``pdjax bench``: timings of the calibrated prediction route, its gradient, the time-domain
route and batched scale-out, against plain NumPy/SciPy ports of the same model run in the
same process (docs/MODEL.md §16). It asserts nothing; it reports.

Every figure comes from running; each section records the load average when it ran
(``os.getloadavg``: 1, 5, 15 min), because on a shared machine wall times move with it.

JSON fields (``--json OUT``; a Markdown table goes to OUT with ``.md``):

* ``schema`` "pdjax-bench/1", ``quick`` (bool), ``machine`` {cpu_model, cores, cpu_affinity,
  platform, python, jax, pdjax, jaxlib, equinox, diffrax, numpy, scipy, devices}, ``settings``
  (the calibrated route's SETTINGS, lines, grid of the quick mode);
* ``results`` {section: {…, "load_average": [1, 5, 15 min]}} with sections
  ``single`` (compile_s, run_s: one design's ζ modes 1–5 at points #1–#3),
  ``sweep`` (configurations, predictions, compile_s, run_s: the Table-4 sweep),
  ``gradient`` (forward_s, gradient_s, medians of 7 alternated calls, ratio: reverse-mode
  ∂/∂(d, Θ, closure) of Σ log ζ on the design route; forward_block_s, gradient_block_s,
  ratio_blocks: the same, each timed in a block of its own; ``lu_route``: the same on the LU route),
  ``memory`` (peak temporary bytes of the sweep's gradient with and without
  ``jax.checkpoint`` per configuration, from XLA's ``memory_analysis``, and run times),
  ``numpy`` (per port: s_per_design, speed ratios, max differences; ``best_straightforward``,
  the fastest of the loop/vectorised/condensed_loop ports, which the target uses),
  ``time_domain`` (steps_per_s, sim_s_per_wall_s, reference ratio, agreement),
  ``granular`` (full mode: the granular closure's Table-4 sweep_run_s and its gradient's
  ratio_blocks, see ``bench_granular``), ``cli`` (bare_jax_s, and per command ``damping``
  — full mode also ``damping_granular`` — cold_s, warm_s, warm_over_bare_jax: fresh
  processes, an empty then a populated cache) and
  ``scaling`` (rows of designs, chunk, run_s, s_per_design);
* ``targets`` {name: {target, value, met}}.
"""

import functools
import importlib.util
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from pdjax import io, paper
from pdjax.bed.material import TUNGSTEN_CARBIDE
from pdjax.bed.packing import ParticleBed
from pdjax.tasks import calibration, scale

SCHEMA = "pdjax-bench/1"
#: One design for the single-prediction and gradient figures: 0.5 mm, Θ = 0.9.
DESIGN = (0.5e-3, 0.9)
#: Quick mode: lines up to 1.5 kHz (modes 1–2), a few designs, short simulations.
QUICK_TOP_HZ = 1500.0


def load_average():
    return [round(x, 2) for x in os.getloadavg()]


def machine():
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    from pdjax.io import version

    versions = {"pdjax": version()}  # pyproject.toml's, as the installed distribution reports it
    for name in ("jaxlib", "equinox", "diffrax", "numpy", "scipy"):
        try:
            versions[name] = __import__(name).__version__
        except ImportError:
            versions[name] = None
    affinity = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return {"cpu_model": cpu, "cores": os.cpu_count(), "cpu_affinity": affinity, "platform": platform.platform(),
            "python": platform.python_version(), "jax": jax.__version__, **versions,
            "devices": [str(d) for d in jax.devices()]}


def _timed(fn, *args, repeat=7, warmup=3):
    """Median wall time of ``repeat`` calls of an already-compiled ``fn`` (and its last result),
    after ``warmup`` untimed calls (XLA's first calls of a computation allocate its buffers:
    one design's first few calls ran ×1.5 slower than the steady state)."""
    for _ in range(warmup):
        jax.block_until_ready(fn(*args))
    times, out = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        out = jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - start)
    return statistics.median(times), out


def _compile(fn, *args):
    """(seconds to lower and compile, compiled executable)."""
    start = time.perf_counter()
    compiled = jax.jit(fn).lower(*args).compile()
    return time.perf_counter() - start, compiled


# ---------------------------------------------------------------- NumPy/SciPy references


def numpy_system(system):
    return {name: np.asarray(getattr(system, name)) for name in (
        "omega", "zeta", "phi_force", "phi_measure", "phi_spheres", "psi_shear", "shear_weight", "layer_spacing",
        "sphere_mass", "sphere_stiffness", "sphere_alpha", "gravity")}


#: The NumPy ports (``numpy_linear_frf``'s ``method``); the target is against the fastest of
#: the first three, the straightforward ones.
PORTS = ("loop", "vectorised", "condensed_loop", "condensed_vectorised", "spectral")


def numpy_linear_frf(s, freqs, force_rms, band_hz, iterations, method="loop"):
    """``pdjax.model.linear.linear_frf`` ported to NumPy, with the same fixed point (slip-rate
    variance from the modal Gram matrix, as pdjax). ``method`` solves the lines: "loop", the
    full (modes + spheres) system with ``numpy.linalg.solve`` line by line (the straightforward
    port); "vectorised", one batched call over the lines; "condensed_loop" and
    "condensed_vectorised", pdjax's condensed (modes × modes) systems, the latter as pdjax does
    (one batched LU per pass, pdjax's gradient route); "spectral", pdjax's prediction route
    (``scale.predict_one``, docs/MODEL.md §16):
    the rigid motions split off, then one eigen-decomposition of the uncondensed system per
    pass and the lines as partial fractions. Accelerance (points, lines)."""
    n, j = s["omega"].size, s["sphere_mass"].size
    m, k, alpha, g = s["sphere_mass"], s["sphere_stiffness"], s["sphere_alpha"], float(s["gravity"])
    delta = (m * g / k) ** (2.0 / 3.0)
    k_lin, c_lin = 1.5 * k * np.sqrt(delta), alpha * np.sqrt(m * k) * delta**0.25
    phi = s["phi_spheres"]

    def coupling(v):
        return np.block([[(phi * v) @ phi.T, -phi * v], [-(phi * v).T, np.diag(v)]])

    stiffness = coupling(k_lin)
    stiffness[:n, :n] += np.diag(s["omega"] ** 2)
    damping = coupling(c_lin)
    damping[:n, :n] += np.diag(2.0 * s["zeta"] * s["omega"])
    mass = np.diag(np.concatenate([np.ones(n), m]))
    force = np.concatenate([s["phi_force"], np.zeros(j)]).astype(complex)
    psi = np.concatenate([s["psi_shear"], np.zeros((j, s["psi_shear"].shape[1]))])
    w = 2.0 * math.pi * np.asarray(freqs)
    df = freqs[1] - freqs[0]
    psd = force_rms**2 / band_hz

    g = k_lin[None] + 1j * w[:, None] * c_lin[None]
    apparent = -(w[:, None] ** 2) * m[None] * g / (g - w[:, None] ** 2 * m[None])
    modal_k = np.diag(s["omega"] ** 2)
    modal_c = np.diag(2.0 * s["zeta"] * s["omega"])
    if method == "spectral":  # the rigid motions N split off on the M-orthogonal complement Q,
        # whose parts that do not depend on the pass's damping are formed once
        rigid = int(np.sum(s["omega"] == 0.0))
        null = np.concatenate([np.eye(n)[:, :rigid], phi[:rigid].T])
        keep = np.eye(n + j)[:, rigid:]
        mn = mass @ null
        q = keep - null @ np.linalg.solve(null.T @ mn, mn.T @ keep)
        size = n + j - rigid
        minv = np.linalg.inv(q.T @ mass @ q)
        rigid_part = -np.linalg.solve(null.T @ mn, null.T @ force) / w[:, None] ** 2 @ null.T
        load = np.concatenate([np.zeros(size), minv @ q.T @ force])

    def spectral(c):  # one eigen-expansion of the complement for every line
        state = np.block([[np.zeros((size, size)), np.eye(size)],
                          [-minv @ keep.T @ stiffness @ keep, -minv @ keep.T @ c @ keep]])
        lam, v = np.linalg.eig(state)
        beta = (np.linalg.solve(v, load)[None] / (1j * w[:, None] - lam[None])) @ v[:size].T
        return rigid_part + beta @ q.T

    def solve(c):
        if method == "spectral":
            return spectral(c)
        if method.startswith("condensed"):  # c's modal block minus the spheres' contact damping (in `apparent`)
            c_modal = modal_c + (c - damping)[:n, :n]
            if method == "condensed_vectorised":
                a = (modal_k[None] - w[:, None, None] ** 2 * np.eye(n) + np.einsum("kj,lj,mj->lkm", phi, apparent, phi)
                     + 1j * w[:, None, None] * c_modal[None])
                x = np.linalg.solve(a, np.broadcast_to(force[:n], (w.size, n))[..., None])[..., 0]
                return np.concatenate([x, np.zeros((w.size, j))], axis=1)
            x = np.empty((w.size, n), complex)
            for i, wi in enumerate(w):
                a = modal_k - wi**2 * np.eye(n) + (phi * apparent[i]) @ phi.T + 1j * wi * c_modal
                x[i] = np.linalg.solve(a, force[:n])
            return np.concatenate([x, np.zeros((w.size, j))], axis=1)
        if method == "vectorised":
            a = stiffness[None] - w[:, None, None] ** 2 * mass[None] + 1j * w[:, None, None] * c[None]
            return np.linalg.solve(a, np.broadcast_to(force, (w.size, n + j))[..., None])[..., 0]
        x = np.empty((w.size, n + j), complex)
        for i, wi in enumerate(w):
            x[i] = np.linalg.solve(stiffness - wi**2 * mass + 1j * wi * c, force)
        return x

    shear = np.zeros_like(damping)
    for _ in range(iterations if psi.shape[1] else 0):
        v = w[:, None] * solve(damping + shear)  # velocity per unit force, up to the factor i
        gram = (v.real.T @ v.real + v.imag.T @ v.imag)  # Re Σ_l v̄_l v_lᵀ, as pdjax.model.linear
        sigma = s["layer_spacing"] * np.sqrt(psd * df * np.maximum(np.einsum("kn,km,mn->n", psi, gram, psi), 0.0))
        coefficient = s["shear_weight"] * s["layer_spacing"] * math.sqrt(2.0 / math.pi) / (sigma + 1e-300)
        shear = (psi * coefficient) @ psi.T
    x = solve(damping + shear)
    return -(w**2) * (x[:, :n] @ s["phi_measure"]).T


def numpy_half_power_fit(freqs, frf, f_lo, f_hi, level=0.5):
    """``pdjax.model.frf.half_power_fit`` (accelerance) in NumPy: the same smooth line weights
    (soft peak, sigmoid thresholds) and weighted quadratic fit."""
    from pdjax.model.frf import LEVEL_WIDTH, NEAR_LINES, NEAR_WIDTH, PEAK_TEMPERATURE

    def sigmoid(x):
        return 0.5 * (1.0 + np.tanh(0.5 * x))

    w = 2.0 * math.pi * freqs
    receptance = np.abs(frf) / np.where(w > 0, w, 1.0) ** 2
    band = (freqs >= f_lo) & (freqs <= f_hi)
    r = receptance[band]
    logit = np.log(r) / PEAK_TEMPERATURE
    share = np.exp(logit - logit.max())
    share /= share.sum()
    peak, centre = share @ r, share @ np.arange(r.size)
    relative = r / peak
    distance = np.sqrt((np.arange(r.size) - centre) ** 2 + NEAR_WIDTH**2)
    above, near = sigmoid((relative - level) / LEVEL_WIDTH), sigmoid((NEAR_LINES - distance) / NEAR_WIDTH)
    use = 1.0 - (1.0 - above) * (1.0 - near)
    top = freqs[band].max()
    x = (freqs[band] / top) ** 2
    root_weight = use * relative**2
    basis = np.stack([x**2, x, np.ones_like(x)], axis=-1) * root_weight[:, None]
    a, b, c = np.linalg.lstsq(basis, use, rcond=None)[0]  # y·√w with y = 1/relative², √w = use·relative²
    if not (a > 0 and c > 0):
        return math.nan, math.nan
    zeta2, f_n = 0.5 * (1.0 + b / (2.0 * math.sqrt(a * c))), top * (c / a) ** 0.25
    return (f_n, math.sqrt(zeta2)) if 0 < zeta2 < 1 and f_lo <= f_n <= f_hi else (math.nan, math.nan)


def numpy_predict(arrays, problem, method="loop"):
    """ζ (3 points, 5 modes) of one design through the NumPy port, from its system's arrays
    (``numpy_system``: assembled by pdjax, as data, outside the timing)."""
    st = calibration.SETTINGS
    freqs = np.asarray(problem.freqs)
    frf = numpy_linear_frf(arrays, freqs, st["force_rms_n"], st["band_hz"], st["iterations"], method)
    return np.array([[numpy_half_power_fit(freqs, frf[m], a, b)[1] for a, b in zip(*problem.bands)]
                     for m in range(frf.shape[0])])


# ---------------------------------------------------------------- sections


def bench_single(closure, problem):
    d, p = (jnp.asarray(x) for x in DESIGN)
    compile_s, fn = _compile(lambda c, d, p: scale.predict_one(c, problem, d, p), closure, d, p)
    run_s, z = _timed(fn, closure, d, p)
    return {"design": {"diameter_m": DESIGN[0], "packing": DESIGN[1]}, "compile_s": compile_s, "run_s": run_s,
            "zeta_point1": np.asarray(z)[0].tolist(), "load_average": load_average()}


def bench_sweep(closure, problem):
    d, p = paper.configurations(scale.TABLE4_KEYS)
    compile_s, fn = _compile(lambda c, d, p: scale.batched(c, problem, d, p), closure, d, p)
    run_s, z = _timed(fn, closure, d, p, repeat=5)
    return {"definition": "9 (diameter, packing) configurations of Table 4 x 3 measurement points = 27 "
                          "predictions of zeta modes 1-5 (one linearised solve per configuration gives all 3 "
                          "points), one jit(lax.map)",
            "configurations": len(scale.TABLE4_KEYS), "predictions": 3 * len(scale.TABLE4_KEYS),
            "compile_s": compile_s, "run_s": run_s, "zeta": np.asarray(z).tolist(), "load_average": load_average()}


def _objective(problem, spectral=True):
    """Design objective: Σ over modes of log ζ at point #1, of (diameter, Θ, closure), on the
    eigen-expansion route that design optimisation differentiates (``pdjax.tasks.design``), or with
    ``spectral=False`` on the LU route (the calibration's)."""

    def f(x, closure):
        return jnp.sum(jnp.log(scale.predict_one(closure, problem, x[0], x[1], spectral=spectral)[0]))

    return f


def bench_gradient(closure, problem, repeat=7):
    """Median of ``repeat`` forward and gradient calls, alternated (so load changes hit both),
    on the design route and, for reference, on the LU route."""
    x = jnp.asarray(DESIGN)
    out = {"objective": "sum over modes 1-5 of log zeta at point #1, d/d(diameter, packing, closure), on the "
                        "eigen-expansion route design optimisation uses ('lu_route': the same on the LU route)"}
    for spectral in (True, False):
        f = _objective(problem, spectral)
        _, fwd = _compile(f, x, closure)
        compile_s, grad = _compile(jax.value_and_grad(f, argnums=(0, 1)), x, closure)
        for fn in (fwd, grad):  # their warm-up calls
            _timed(fn, x, closure, repeat=1)
        fwd_times, grad_times = [], []
        for _ in range(repeat):
            t, value = _timed(fwd, x, closure, repeat=1, warmup=0)
            fwd_times.append(t)
            t, (_, (gx, gc)) = _timed(grad, x, closure, repeat=1, warmup=0)
            grad_times.append(t)
        fwd_s, grad_s = statistics.median(fwd_times), statistics.median(grad_times)
        block_fwd, _ = _timed(fwd, x, closure, repeat=repeat, warmup=0)  # each in a block of its own
        block_grad, _ = _timed(grad, x, closure, repeat=repeat, warmup=0)
        figures = {"forward_s": fwd_s, "gradient_compile_s": compile_s, "gradient_s": grad_s, "ratio": grad_s / fwd_s,
                   "forward_block_s": block_fwd, "gradient_block_s": block_grad, "ratio_blocks": block_grad / block_fwd,
                   "value": float(value), "d_diameter": float(gx[0]), "d_packing": float(gx[1]),
                   "d_closure": {n: float(getattr(gc, n)) for n in calibration.NAMES}}
        if spectral:
            out.update(figures)
        else:
            out["lu_route"] = figures
    out["load_average"] = load_average()
    return out


def bench_memory(closure, problem, quick):
    """Gradient of Σ log ζ over the sweep's configurations, evaluated one configuration at a
    time (``lax.map``), with and without ``jax.checkpoint`` around the per-configuration
    function: XLA's peak temporary bytes and the run time of each."""
    keys = scale.TABLE4_KEYS[:3] if quick else scale.TABLE4_KEYS
    d, p = paper.configurations(keys)

    def total(closure, checkpoint):
        one = functools.partial(scale.predict_one, closure, problem)  # the design route

        def per_config(dp):
            return jnp.sum(jnp.log(one(dp[0], dp[1])))

        per_config = jax.checkpoint(per_config) if checkpoint else per_config
        return jnp.sum(jax.lax.map(per_config, jnp.stack([d, p], axis=1)))

    out = {"configurations": len(keys)}
    for label, flag in (("plain", False), ("checkpoint", True)):
        compile_s, fn = _compile(jax.grad(lambda c, flag=flag: total(c, flag)), closure)
        stats = fn.memory_analysis()
        run_s, _ = _timed(fn, closure, repeat=1, warmup=0)
        out[label] = {"temp_bytes": int(stats.temp_size_in_bytes), "compile_s": compile_s, "run_s": run_s}
    forward = jax.jit(lambda c: total(c, False)).lower(closure).compile()
    out["forward_temp_bytes"] = int(forward.memory_analysis().temp_size_in_bytes)
    out["memory_ratio_plain_over_checkpoint"] = out["plain"]["temp_bytes"] / out["checkpoint"]["temp_bytes"]
    out["load_average"] = load_average()
    return out


def bench_numpy(closure, problem, sweep, single, quick):
    keys = scale.TABLE4_KEYS[-1:] if quick else scale.TABLE4_KEYS[::4]  # 3 designs in full mode
    ours = {k: np.asarray(sweep["zeta"])[scale.TABLE4_KEYS.index(k)] for k in keys}
    out = {"designs": [list(k) for k in keys]}
    arrays = {k: numpy_system(calibration.system(closure, problem.beam,
                                                 ParticleBed(TUNGSTEN_CARBIDE, k[0] * 1e-3, k[1])))
              for k in keys}
    for label in PORTS:
        start = time.perf_counter()
        ref = {k: numpy_predict(arrays[k], problem, label) for k in keys}
        per = (time.perf_counter() - start) / len(keys)
        diff = max(float(np.max(np.abs(ref[k] - ours[k]))) for k in keys)
        rel = max(float(np.max(np.abs(ref[k] - ours[k]) / np.maximum(np.abs(ref[k]), 1e-300))) for k in keys)
        out[label] = {"s_per_design": per, "max_abs_diff_zeta": diff, "max_rel_diff_zeta": rel,
                      "ratio_vs_pdjax_single": per / single["run_s"],
                      "ratio_vs_pdjax_sweep": per / (sweep["run_s"] / sweep["configurations"])}
    out["best_straightforward"] = min(PORTS[:3], key=lambda k: out[k]["s_per_design"])
    out["note"] = ("NumPy ports: 'loop' solves the full (modes+spheres) system line by line with numpy.linalg.solve "
                   "(the straightforward port); 'vectorised' makes one batched numpy.linalg.solve call per pass; "
                   "'condensed_loop' loops over lines on the condensed (modes x modes) system. The target ratio "
                   "is against the fastest of these three ('best_straightforward'). 'condensed_vectorised' (pdjax's "
                   "LU route, the calibration's: one batched numpy.linalg.solve of the condensed 8x8 systems per "
                   "pass) and 'spectral' (pdjax's prediction and design route: one eigen-decomposition per "
                   "pass, docs/MODEL.md sec. 16) are reported, not targets. All include the half-power fits, not "
                   "the system assembly (done by pdjax beforehand, as data); pdjax's times include its assembly.")
    out["load_average"] = load_average()
    return out


def _bench_simulate_module():
    """benchmarks/bench_simulate.py of the source tree (its solve_ivp reference), or None."""
    path = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_simulate.py"  # pdjax/app/ → the tree
    if not path.exists():
        return None
    spec = importlib.util.spec_from_file_location("pdjax_bench_simulate", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def bench_time_domain(closure, quick):
    try:
        bs = _bench_simulate_module()
    except ImportError as exc:  # scipy missing
        return {"skipped": f"benchmarks/bench_simulate.py unavailable: {exc}", "load_average": load_average()}
    if bs is None:
        return {"skipped": "benchmarks/bench_simulate.py not found (installed without the source tree)",
                "load_average": load_average()}
    from pdjax.model.excitation import BandLimitedRandom
    from pdjax.paper.specimens import paper_beam

    duration, ref_duration = (0.02, 0.005) if quick else (0.2, 0.02)
    system = calibration.system(closure, paper_beam(), ParticleBed(TUNGSTEN_CARBIDE, 0.5e-3, 1.0),
                                num_modes=bs.NUM_MODES)
    force = BandLimitedRandom(10.0, 6400.0, duration=1.0, seed=0)
    _, long = bs.run_pdjax(system, force, duration)
    short, short_t = bs.run_pdjax(system, force, ref_duration)
    model = bs.NumpyModel(system, force)
    sol, ref = bs.run_reference(model, ref_duration, np.asarray(short.ts))
    agree = bs.particle_agreement(short, sol, model)
    return {"case": "paper's beam, 0.5 mm WC, packing 1.0 (non-chaotic), 10 N RMS random force, calibrated closure",
            "duration_s": duration, "compile_s": long["compile_s"], "run_s": long["run_s"], "steps": long["steps"],
            "steps_per_s": long["steps_per_wall_s"], "sim_s_per_wall_s": long["sim_s_per_wall_s"],
            "reference_duration_s": ref_duration, "reference_wall_s": ref["wall_s"],
            "pdjax_wall_s_same_duration": short_t["run_s"],
            "ratio_reference_over_pdjax": ref["wall_s_per_sim_s"] / short_t["wall_s_per_sim_s"],
            "agreement_max_rel_diff": max(agree["rel_diff"].values()), "load_average": load_average()}


def bench_granular(quick):
    """The amplitude-dependent linear route (granular closure at the paper's 10 N, the fitted
    parameters, ``closure_fit``'s settings): the Table-4 sweep (9 configurations, ζ modes 1–5
    at point #1, one vmapped call) after compile, and one design's ∂(Σ log ζ)/∂θ by reverse
    mode through the fixed point's implicit derivative against its forward, each timed in a
    block of its own. Full mode only (minutes)."""
    if quick:
        return {"skipped": "full mode only (one forward solve takes seconds)", "load_average": load_average()}
    from pdjax.bed.closure import load_granular
    from pdjax.tasks import closure_fit

    predict, level = closure_fit.predict_arrays, closure_fit.TEST_LEVEL_N
    d, p = paper.configurations(scale.TABLE4_KEYS)
    closure = load_granular()
    start = time.perf_counter()
    jax.block_until_ready(predict(closure, d, p, level))
    compile_s = time.perf_counter() - start
    run_s, _ = _timed(predict, closure, d, p, level, repeat=1, warmup=0)
    theta = closure_fit.to_theta(closure)
    one_d, one_p = d[-1:], p[-1:]  # 0.5 mm, Θ = 1

    def objective(t):
        return jnp.sum(jnp.log(predict(closure_fit.to_closure(t), one_d, one_p, level)))

    fwd, grad = jax.jit(objective), jax.jit(jax.value_and_grad(objective))
    for fn in (fwd, grad):
        jax.block_until_ready(fn(theta))
    forward_s, _ = _timed(fwd, theta, repeat=2, warmup=0)
    gradient_s, _ = _timed(grad, theta, repeat=2, warmup=0)
    return {"definition": "granular closure at 10 N RMS: Table-4 sweep = 9 configurations x zeta modes 1-5 at point "
                          "#1 (vmap); gradient: reverse-mode d(sum log zeta)/d theta of (0.5 mm, 1.0), forward and "
                          "gradient each timed in a block of its own",
            "configurations": len(scale.TABLE4_KEYS), "sweep_compile_s": compile_s, "sweep_run_s": run_s,
            "forward_block_s": forward_s, "gradient_block_s": gradient_s, "ratio_blocks": gradient_s / forward_s,
            "load_average": load_average()}


#: The bare-JAX baseline of the command line's figures: import JAX and run one tiny computation.
BARE_JAX = "import jax, jax.numpy as jnp; jnp.ones(3).sum().block_until_ready()"


def _wall(argv, env):
    start = time.perf_counter()
    run = subprocess.run(argv, capture_output=True, text=True, env=env, timeout=900)
    if run.returncode:
        raise RuntimeError(f"{' '.join(argv[1:])} failed: {run.stderr.strip()[-500:]}")
    return time.perf_counter() - start


def bench_cli(quick):
    """Wall time of ``pdjax damping --json`` (``python -m pdjax.app.cli``) in fresh processes:
    cold (an empty cache folder: tracing, export and compilation) and warm (the same folder
    again: the ahead-of-time entry and its stored executable), beside the bare-JAX baseline
    ``BARE_JAX``, all in this run; medians of ``repeat`` warm and bare runs. Full mode adds
    ``--closure granular``."""
    repeat = 1 if quick else 3
    commands = {"damping": ["damping", "--json"]}
    if not quick:
        commands["damping_granular"] = ["damping", "--closure", "granular", "--json"]
    out = {"command": "python -m pdjax.app.cli damping --json (the pdjax console script runs the same main)",
           "bare_jax": BARE_JAX, "repeat": repeat}
    out["bare_jax_s"] = statistics.median(_wall([sys.executable, "-c", BARE_JAX], dict(os.environ))
                                          for _ in range(repeat))
    with tempfile.TemporaryDirectory() as folder:
        for name, args in commands.items():
            env = {k: v for k, v in os.environ.items() if k != "PDJAX_NO_CACHE"}
            env["PDJAX_CACHE_DIR"] = os.path.join(folder, name)
            argv = [sys.executable, "-m", "pdjax.app.cli", *args]
            cold = _wall(argv, env)
            warm = statistics.median(_wall(argv, env) for _ in range(repeat))
            out[name] = {"cold_s": cold, "warm_s": warm, "warm_over_bare_jax": warm / out["bare_jax_s"]}
    out["load_average"] = load_average()
    return out


def bench_scaling(closure, problem, sizes, chunk):
    rng = np.random.default_rng(0)
    rows = []
    scale.evaluate(np.full(chunk, 3e-4), np.full(chunk, 0.9), closure, problem, chunk=chunk)  # compile once
    for n in sizes:
        d = rng.uniform(0.1e-3, 0.5e-3, n)
        p = rng.uniform(0.5, 1.0, n)
        start = time.perf_counter()
        z = scale.evaluate(d, p, closure, problem, chunk=chunk)
        run = time.perf_counter() - start
        rows.append({"designs": n, "chunk": chunk, "run_s": run, "s_per_design": run / n,
                     "finite": bool(np.all(np.isfinite(z))), "load_average": load_average()})
    return {"rows": rows, "devices": len(jax.devices()), "lines": int(problem.freqs.size),
            "note": "chunked, sharded scale.evaluate; compile excluded (one warm-up call); every chunk has the same "
                    "shape (the last is padded), so nothing recompiles and a batch below the chunk costs a chunk"}


def run(quick=False, say=None):
    """Run every section; **returns** the result dict (see the module docstring)."""
    say = say or (lambda text: None)
    closure = calibration.load()
    problem = scale.Problem.paper(top_hz=QUICK_TOP_HZ) if quick else scale.Problem.paper()
    full_problem = problem
    results = {}
    say("single design ...")
    results["single"] = bench_single(closure, problem)
    say("Table-4 sweep ...")
    results["sweep"] = bench_sweep(closure, problem)
    say("gradient ...")
    results["gradient"] = bench_gradient(closure, problem)
    say("gradient memory with and without checkpointing ...")
    results["memory"] = bench_memory(closure, problem, quick)
    say("NumPy reference ...")
    results["numpy"] = bench_numpy(closure, full_problem, results["sweep"], results["single"], quick)
    say("time-domain route and its solve_ivp reference ...")
    results["time_domain"] = bench_time_domain(closure, quick)
    say("granular closure: Table-4 sweep and gradient ...")
    results["granular"] = bench_granular(quick)
    say("command line: cold and warm pdjax damping against bare JAX ...")
    results["cli"] = bench_cli(quick)
    sizes = (1, 8) if quick else (1, 8, 64, 512)
    say(f"batched scaling over {sizes} designs ...")
    results["scaling"] = bench_scaling(closure, problem, sizes, chunk=8)
    record = {"schema": SCHEMA, "quick": quick, "machine": machine(),
              "settings": {**calibration.SETTINGS, "lines": int(problem.freqs.size), "top_hz": problem.top_hz},
              "results": results}
    record["targets"] = targets(results)
    return record


def targets(results):
    best = results["numpy"][results["numpy"]["best_straightforward"]]
    t = {"sweep_after_compile_s": {"target": "< 60", "value": results["sweep"]["run_s"]},
         "gradient_over_forward": {"target": "<= 4", "value": results["gradient"]["ratio"]},
         "numpy_port_over_pdjax_single": {"target": ">= 20", "value": best["ratio_vs_pdjax_single"]},
         "numpy_port_over_pdjax_sweep": {"target": ">= 20", "value": best["ratio_vs_pdjax_sweep"]},
         "gradient_over_forward_blocks": {"target": "<= 3", "value": results["gradient"]["ratio_blocks"]},
         "cli_warm_over_bare_jax": {"target": "<= 3", "value": results["cli"]["damping"]["warm_over_bare_jax"]},
         "cli_cold_s": {"target": "< 15", "value": results["cli"]["damping"]["cold_s"]}}
    if "skipped" not in results["granular"]:
        t["granular_sweep_after_compile_s"] = {"target": "<= 1", "value": results["granular"]["sweep_run_s"]}
        t["granular_gradient_over_forward_blocks"] = {"target": "<= 3", "value": results["granular"]["ratio_blocks"]}
    for v in t.values():
        op, bound = v["target"].split()
        v["met"] = bool({"<": v["value"] < float(bound), "<=": v["value"] <= float(bound),
                         ">=": v["value"] >= float(bound)}[op])
    return t


def markdown(record):
    r = record["results"]
    la = lambda sec: "/".join(f"{x:.1f}" for x in r[sec]["load_average"])  # noqa: E731
    lines = [f"pdjax bench ({'quick' if record['quick'] else 'full'}), {record['machine']['cpu_model']}, "
             f"{record['machine']['cores']} cores, jax {record['machine']['jax']}, "
             f"{record['settings']['lines']} lines", "", "| figure | value | load avg (1/5/15 min) |", "|---|---|---|"]

    def row(name, value, sec):
        lines.append(f"| {name} | {value} | {la(sec)} |")

    s, w, g, m, n = r["single"], r["sweep"], r["gradient"], r["memory"], r["numpy"]
    row("one design: compile / run", f"{s['compile_s']:.2f} s / {s['run_s'] * 1e3:.1f} ms", "single")
    row(f"Table-4 sweep ({w['predictions']} predictions): compile / run",
        f"{w['compile_s']:.2f} s / {w['run_s']:.3f} s", "sweep")
    for name, v in (("", g), (", LU route", g["lu_route"])):
        row(f"gradient / forward (one design{name})", f"{v['gradient_s'] * 1e3:.1f} / {v['forward_s'] * 1e3:.1f} ms = "
            f"{v['ratio']:.2f}x alternated, {v['ratio_blocks']:.2f}x in blocks", "gradient")
    row(f"sweep gradient peak temp memory, plain / checkpoint ({m['configurations']} configs)",
        f"{m['plain']['temp_bytes'] / 2**20:.1f} / {m['checkpoint']['temp_bytes'] / 2**20:.1f} MiB "
        f"(run {m['plain']['run_s']:.2f} / {m['checkpoint']['run_s']:.2f} s)", "memory")
    for label in PORTS:
        v = n[label]
        row(f"NumPy {label}: s per design, ratio vs pdjax single / sweep",
            f"{v['s_per_design']:.3f} s, {v['ratio_vs_pdjax_single']:.1f}x / {v['ratio_vs_pdjax_sweep']:.1f}x "
            f"(max |dζ| {v['max_abs_diff_zeta']:.1e})", "numpy")
    td = r["time_domain"]
    if "steps_per_s" in td:
        row("time domain: steps/s, simulated s per wall s",
            f"{td['steps_per_s']:.3g}, {td['sim_s_per_wall_s']:.3g}", "time_domain")
        row("time domain: solve_ivp / pdjax", f"{td['ratio_reference_over_pdjax']:.1f}x "
            f"(agreement {td['agreement_max_rel_diff']:.1e})", "time_domain")
    else:
        lines.append(f"| time domain | {td['skipped']} | |")
    gr = r["granular"]
    if "skipped" not in gr:
        row("granular closure, 10 N: Table-4 sweep (9 configurations): compile / run",
            f"{gr['sweep_compile_s']:.1f} s / {gr['sweep_run_s']:.1f} s", "granular")
        row("granular closure: gradient / forward in blocks (one design)",
            f"{gr['gradient_block_s']:.2f} / {gr['forward_block_s']:.2f} s = {gr['ratio_blocks']:.2f}x", "granular")
    c = r["cli"]
    for name in ("damping", "damping_granular"):
        if name in c:
            flag = " --closure granular" if name.endswith("granular") else ""
            row(f"pdjax damping{flag}: cold / warm (bare JAX {c['bare_jax_s']:.2f} s)",
                f"{c[name]['cold_s']:.1f} s / {c[name]['warm_s']:.2f} s = {c[name]['warm_over_bare_jax']:.1f}x bare",
                "cli")
    for x in r["scaling"]["rows"]:
        lines.append(f"| {x['designs']} designs (chunk {x['chunk']}, {r['scaling']['devices']} device(s)) | "
                     f"{x['run_s']:.3f} s ({x['s_per_design'] * 1e3:.1f} ms/design) | "
                     f"{'/'.join(f'{y:.1f}' for y in x['load_average'])} |")
    lines += ["", "| target | value | met |", "|---|---|---|"]
    for name, v in record["targets"].items():
        lines.append(f"| {name} {v['target']} | {v['value']:.3g} | {'yes' if v['met'] else 'NO'} |")
    return "\n".join(lines) + "\n"


def main(quick=False, json_path=None, say=None):
    record = run(quick, say)
    table = markdown(record)
    sys.stdout.write(table)
    if json_path:
        io.write_json(json_path, record)
        md = os.path.splitext(json_path)[0] + ".md"
        io.write_text(md, table)
        sys.stdout.write(f"wrote {json_path} and {md}\n")
    return record


if __name__ == "__main__":
    main("--quick" in sys.argv, next((a for a in sys.argv[1:] if a.endswith(".json")), None),
         say=lambda t: print(t, file=sys.stderr))
