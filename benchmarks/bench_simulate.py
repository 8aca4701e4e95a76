"""Benchmark of ``pdjax.model.simulate`` on the paper's beam, against a plain NumPy/SciPy reference.

    python benchmarks/bench_simulate.py [--json OUT] [--duration S] [--ref-duration S]

1. Paper's beam, ``ParticleBed(TUNGSTEN_CARBIDE, 0.5 mm, Θ=0.9)`` in every hole, 6 elastic
   modes, band-limited random force: compile and run time of ``simulate`` (rtol 1e-6) over
   ``--duration`` s, steps, throughput, final energy ledger and its closure.
2. The same equations as ``pdjax.model.simulate._rhs`` written in NumPy and integrated by
   ``scipy.integrate.solve_ivp`` (RK45) over the shorter ``--ref-duration``; pdjax is run
   over that duration too, giving the speed ratio and a physical agreement check (final
   work and dissipation; Θ=1.0 if Θ=0.9 has already diverged chaotically), plus an empty
   beam under a harmonic force where the two must agree to integration accuracy.
3. Machine info, a Markdown table of every figure, and optionally a JSON file of them.

A benchmark, not a test: it asserts nothing, it reports.
"""

import argparse
import json
import math
import os
import platform
import statistics
import sys
import tempfile
import time

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import scipy
from scipy.integrate import solve_ivp

jax.config.update("jax_enable_x64", True)  # pdjax computes in float64: before importing its modules

from pdjax import TUNGSTEN_CARBIDE, ParticleBed  # noqa: E402
from pdjax.model.excitation import BandLimitedRandom, Harmonic  # noqa: E402
from pdjax.model.simulate import LEDGER, default_max_steps, initial_state, simulate  # noqa: E402
from pdjax.model.system import modal_system  # noqa: E402
from pdjax.paper.specimens import paper_beam  # noqa: E402

NUM_MODES = 6
RTOL, ATOL = 1e-6, 1e-15
#: simulate()'s default output rate; it also sets simulate()'s first step (0.1/rate) and
#: largest step (0.25/rate), which the reference mirrors.
SAMPLE_RATE = 16384.0
#: "A few percent": above this the Θ=0.9 totals are taken to have diverged chaotically.
AGREEMENT_TOL = 0.05
DISSIPATION = ("structural", "shear", "impact")


@eqx.filter_jit
def _simulate(system, force, duration, max_steps):
    # Python floats/ints are static under filter_jit: one compilation per (duration, max_steps).
    return simulate(system, force, duration, sample_rate=SAMPLE_RATE, rtol=RTOL, atol=ATOL, max_steps=max_steps)


def run_pdjax(system, force, duration, repeat=3):
    """Compile+run once, then the median of ``repeat`` timed runs (a run of a short duration
    lasts ~0.1 s, so one run is at the mercy of a shared machine's momentary load).
    Returns (Response, timings dict)."""
    max_steps = default_max_steps(system, duration)
    start = time.perf_counter()
    jax.block_until_ready(_simulate(system, force, duration, max_steps))
    first = time.perf_counter() - start
    runs = []
    for _ in range(repeat):
        start = time.perf_counter()
        resp = jax.block_until_ready(_simulate(system, force, duration, max_steps))
        runs.append(time.perf_counter() - start)
    run = statistics.median(runs)
    steps = int(resp.num_steps)
    return resp, {
        "duration_s": duration, "max_steps": max_steps, "first_call_s": first, "compile_s": first - run,
        "run_s": run, "steps": steps, "steps_per_wall_s": steps / run, "sim_s_per_wall_s": duration / run,
        "wall_s_per_sim_s": run / duration,
    }


def ledger_figures(resp):
    """Final cumulative energies (J) and the ledger closure max|residual|."""
    out = {name: float(resp.ledger[name][-1]) for name in LEDGER[:4]}
    out["dissipated"] = sum(out[name] for name in DISSIPATION)
    out["closure_max_abs_residual"] = float(jnp.max(jnp.abs(resp.ledger_residual())))
    return out


def numpy_force(force):
    """The same excitation as a plain Python/NumPy callable t ↦ N."""
    if isinstance(force, Harmonic):
        amplitude, frequency = float(force.amplitude), float(force.frequency)
        return lambda t: amplitude * math.sin(2.0 * math.pi * frequency * t)
    if isinstance(force, BandLimitedRandom):
        values, slopes = np.asarray(force.values), np.asarray(force.slopes)
        rate = float(force.sample_rate)
        n = values.shape[0] - 1
        period, h = n / rate, 1.0 / rate

        def hermite(t):  # C¹ cubic Hermite between the samples, as BandLimitedRandom.__call__
            x = (t % period) * rate
            i = min(max(math.floor(x), 0), n - 1)
            s = x - i
            y0, y1 = values[i], values[i + 1]
            m0, m1 = slopes[i] * h, slopes[i + 1] * h
            s2, s3 = s * s, s * s * s
            return ((2 * s3 - 3 * s2 + 1) * y0 + (s3 - 2 * s2 + s) * m0 + (-2 * s3 + 3 * s2) * y1
                    + (s3 - s2) * m1)

        return hermite
    raise TypeError(f"no NumPy version of {type(force).__name__}")


class NumpyModel:
    """``pdjax.model.simulate._rhs`` in NumPy, on the ModalSystem's arrays converted once."""

    def __init__(self, system, force):
        for name in ("omega", "zeta", "phi_force", "phi_spheres", "psi_shear", "shear_weight", "layer_spacing",
                     "slip_rate_smoothing", "sphere_mass", "sphere_gap", "sphere_stiffness", "sphere_alpha",
                     "contact_smoothing", "gravity"):
            setattr(self, name, np.asarray(getattr(system, name)))
        self.n, self.j = system.num_modes, system.num_spheres
        self.force = numpy_force(force)
        self.y0 = np.asarray(initial_state(system))
        # Loop invariants, in _rhs's evaluation order.
        self.two_zeta_omega = 2.0 * self.zeta * self.omega
        self.omega2 = self.omega**2
        self.k2 = np.concatenate([self.sphere_stiffness] * 2)
        self.c2 = np.concatenate([self.sphere_alpha * np.sqrt(self.sphere_mass * self.sphere_stiffness)] * 2)
        self.weight = self.sphere_mass * self.gravity

    def contact_law(self, pen, rate):
        """pdjax.bed.impact.contact_law: softplus penetration, Hertz + gated Tsuji damping."""
        w = self.contact_smoothing
        d = w * np.logaddexp(pen / w, 0.0)
        root = np.sqrt(np.sqrt(d))
        elastic = self.k2 * d * root * root
        total = np.maximum(elastic + self.c2 * d / (d + w) * root * rate, 0.0)
        return total, elastic

    def rhs(self, t, y):
        n, j = self.n, self.j
        q, qd, z, zd = y[:n], y[n:2 * n], y[2 * n:2 * n + j], y[2 * n + j:2 * n + 2 * j]
        f = self.force(t)
        damp = self.two_zeta_omega * qd
        acc = -damp - self.omega2 * q + self.phi_force * f
        gamma_dot = qd @ self.psi_shear
        traction = self.shear_weight * np.tanh(self.layer_spacing * gamma_dot / self.slip_rate_smoothing)
        acc = acc - self.psi_shear @ traction
        u = z - q @ self.phi_spheres
        v = zd - qd @ self.phi_spheres
        total, elastic = self.contact_law(np.concatenate([-u, u - self.sphere_gap]), np.concatenate([-v, v]))
        fb, eb, ft, et = total[:j], elastic[:j], total[j:], elastic[j:]
        wall = fb - ft
        acc = acc - self.phi_spheres @ (wall - self.weight)  # support reaction balances the weight
        zdd = wall / self.sphere_mass - self.gravity
        ledger = [f * (self.phi_force @ qd), qd @ damp, gamma_dot @ traction, (fb - eb) @ (-v) + (ft - et) @ v,
                  eb @ (-v) + et @ v]
        return np.concatenate([qd, acc, zd, zdd, ledger])


def run_reference(model, duration, ts):
    """RK45 from the same initial state, with simulate()'s first and largest step, sampled at ``ts``."""
    start = time.perf_counter()
    sol = solve_ivp(model.rhs, (0.0, duration), model.y0, method="RK45", t_eval=ts, rtol=RTOL, atol=ATOL,
                    first_step=0.1 / SAMPLE_RATE, max_step=0.25 / SAMPLE_RATE)
    wall = time.perf_counter() - start
    if not sol.success:
        raise RuntimeError(f"reference integration failed: {sol.message}")
    return sol, {"duration_s": duration, "wall_s": wall, "rhs_evaluations": int(sol.nfev),
                 "wall_s_per_sim_s": wall / duration, "sim_s_per_wall_s": duration / wall}


def rel_diff(a, b):
    return abs(a - b) / abs(b)


def particle_agreement(resp, sol, model):
    """Relative differences of the final work and dissipation totals (reference = denominator)."""
    n, j = model.n, model.j
    ref = dict(zip(LEDGER, sol.y[2 * n + 2 * j:, -1]))
    ref["dissipated"] = sum(ref[name] for name in DISSIPATION)
    ours = {name: float(resp.ledger[name][-1]) for name in LEDGER[:4]}
    ours["dissipated"] = sum(ours[name] for name in DISSIPATION)
    names = ("work", *DISSIPATION, "dissipated")
    return {
        "pdjax_J": {k: ours[k] for k in names},
        "reference_J": {k: float(ref[k]) for k in names},
        "rel_diff": {k: rel_diff(ours[k], float(ref[k])) for k in names},
    }


def machine_info():
    dev = jax.devices()[0]
    return {
        "platform": platform.platform(), "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(), "python": platform.python_version(), "jax": jax.__version__,
        "diffrax": diffrax.__version__, "equinox": eqx.__version__, "numpy": np.__version__,
        "scipy": scipy.__version__, "device": f"{dev.platform}:{dev.device_kind} ({dev})",
    }


def flatten(d, prefix=""):
    for key, value in d.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            yield from flatten(value, name + ".")
        else:
            yield name, value


def fmt(value):
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, list):
        return "[" + ", ".join(fmt(v) for v in value) + "]"
    return str(value)


def write_json(path, results):
    """Atomic write: a temporary file in the same directory, then os.replace."""
    directory = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=".bench_simulate.", suffix=".json")
    try:
        os.fchmod(fd, 0o644)  # mkstemp creates 0600
        with os.fdopen(fd, "w") as fh:
            json.dump(results, fh, indent=2)
            fh.write("\n")
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", metavar="OUT", help="also write every figure to this JSON file")
    parser.add_argument("--duration", type=float, default=1.0, help="pdjax simulated time, s (default 1.0)")
    parser.add_argument("--ref-duration", type=float, default=0.05,
                        help="simulated time of the NumPy/SciPy comparison, s (default 0.05)")
    args = parser.parse_args(argv)

    results = {"machine": machine_info(), "settings": {
        "num_modes": NUM_MODES, "rtol": RTOL, "atol": ATOL, "sample_rate_hz": SAMPLE_RATE,
        "duration_s": args.duration, "ref_duration_s": args.ref_duration}}
    print("# Machine")
    for key, value in results["machine"].items():
        print(f"  {key}: {value}")

    beam = paper_beam()
    force = BandLimitedRandom(10.0, 6400.0, duration=1.0, seed=0)
    system = modal_system(beam, ParticleBed(TUNGSTEN_CARBIDE, 0.5e-3, 0.9), num_modes=NUM_MODES)

    # 1. pdjax over the long duration.
    resp, timing = run_pdjax(system, force, args.duration)
    ledger = ledger_figures(resp)
    results["pdjax_long"] = {**timing, "ledger_J": ledger}
    print(f"\n# 1. pdjax, Θ=0.9 bed, band-limited random 10 N rms, {args.duration:g} s simulated")
    print(f"  compile {timing['compile_s']:.3f} s (first call {timing['first_call_s']:.3f} s), "
          f"run {timing['run_s']:.3f} s, {timing['steps']} steps (max_steps {timing['max_steps']})")
    print(f"  {timing['steps_per_wall_s']:.4g} steps/wall s, {timing['sim_s_per_wall_s']:.4g} sim s/wall s")
    print("  ledger (J): " + ", ".join(f"{k} {ledger[k]:.6e}" for k in (*LEDGER[:4], "dissipated")))
    print(f"  ledger closure max|residual| {ledger['closure_max_abs_residual']:.3e}")

    # 2. NumPy/SciPy reference and pdjax over the short duration, same process.
    print(f"\n# 2. NumPy/SciPy RK45 reference vs pdjax, {args.ref_duration:g} s simulated")
    short, short_timing = run_pdjax(system, force, args.ref_duration)
    model = NumpyModel(system, force)
    sol, ref_timing = run_reference(model, args.ref_duration, np.asarray(short.ts))
    ratio = ref_timing["wall_s_per_sim_s"] / short_timing["wall_s_per_sim_s"]
    results["pdjax_short"] = short_timing
    results["reference_short"] = ref_timing
    results["speed_ratio_reference_over_pdjax"] = ratio
    print(f"  pdjax: compile {short_timing['compile_s']:.3f} s, run {short_timing['run_s']:.4f} s, "
          f"{short_timing['steps']} steps, {short_timing['wall_s_per_sim_s']:.4g} wall s/sim s")
    print(f"  reference: {ref_timing['wall_s']:.3f} s, {ref_timing['rhs_evaluations']} RHS evaluations, "
          f"{ref_timing['wall_s_per_sim_s']:.4g} wall s/sim s")
    print(f"  speed ratio (reference / pdjax, wall time per simulated second): {ratio:.1f}x")

    agreement = {"theta_0.9": particle_agreement(short, sol, model)}
    worst = max(agreement["theta_0.9"]["rel_diff"].values())
    if worst > AGREEMENT_TOL:  # Θ=0.9 already chaotic: check the equations on the non-chaotic Θ=1.0
        full = modal_system(beam, ParticleBed(TUNGSTEN_CARBIDE, 0.5e-3, 1.0), num_modes=NUM_MODES)
        full_resp = run_pdjax(full, force, args.ref_duration)[0]
        full_model = NumpyModel(full, force)
        full_sol = run_reference(full_model, args.ref_duration, np.asarray(full_resp.ts))[0]
        agreement["theta_1.0"] = particle_agreement(full_resp, full_sol, full_model)
    for case, figures in agreement.items():
        print(f"  agreement {case}: " + ", ".join(
            f"{k} {figures['pdjax_J'][k]:.6e} vs {figures['reference_J'][k]:.6e} (rel {figures['rel_diff'][k]:.2e})"
            for k in figures["rel_diff"]))

    # Empty beam, harmonic force: linear, so both must agree to integration accuracy. With
    # phi_measure = identity the Response's "displacement" is the modal coordinates q.
    empty = modal_system(beam, None, num_modes=NUM_MODES)
    empty = eqx.tree_at(lambda s: s.phi_measure, empty, jnp.eye(empty.num_modes))
    harmonic = Harmonic(10.0, 500.0)
    e_resp, e_timing = run_pdjax(empty, harmonic, args.ref_duration)
    e_sol, e_ref = run_reference(NumpyModel(empty, harmonic), args.ref_duration, np.asarray(e_resp.ts))
    q_pd, q_ref = np.asarray(e_resp.displacement), e_sol.y[:empty.num_modes]
    scale = np.max(np.abs(q_ref), axis=1)
    per_mode = np.abs(q_pd[:, -1] - q_ref[:, -1]) / scale
    agreement["empty_harmonic"] = {
        "final_q_pdjax_m_sqrt_kg": q_pd[:, -1].tolist(), "final_q_reference_m_sqrt_kg": q_ref[:, -1].tolist(),
        "final_q_rel_diff_norm": float(np.linalg.norm(q_pd[:, -1] - q_ref[:, -1]) / np.linalg.norm(q_ref[:, -1])),
        "final_q_rel_diff_per_mode": per_mode.tolist(),
        "history_q_max_rel_diff": float(np.max(np.abs(q_pd - q_ref).max(axis=1) / scale)),
        "pdjax_steps": e_timing["steps"], "reference_rhs_evaluations": e_ref["rhs_evaluations"],
    }
    results["agreement"] = agreement
    ea = agreement["empty_harmonic"]
    print(f"  agreement empty beam, Harmonic(10 N, 500 Hz): final q rel diff (norm) {ea['final_q_rel_diff_norm']:.2e}, "
          f"worst mode |Δq_k(T)|/max|q_k| {per_mode.max():.2e}, whole history {ea['history_q_max_rel_diff']:.2e}")

    # 3. Table of every figure (the same dict as the JSON).
    print("\n# Summary\n\n| figure | value |\n|---|---|")
    for name, value in flatten(results):
        print(f"| {name} | {fmt(value)} |")
    if args.json:
        write_json(args.json, results)
        print(f"\nwrote {args.json}")


if __name__ == "__main__":
    sys.exit(main())
