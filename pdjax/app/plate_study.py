"""The plate design study behind ``pdjax optimise --config optimise/plate.toml`` (``structure = "plate"``).

Designs the paper's plate (``plate_design``): particle diameter, material (enumerated),
packing ratio Θ and fill extent per hole for the eight holes, under a particle-mass budget
(default: the mass of the paper's arrangement 2, 401.6 g). The paper's two arrangements
(WC 0.5 mm, Θ = 1; arrangement 1 "full", 667.8 g; arrangement 2 "partial", 401.6 g) are
evaluated on the same route and objective. Outputs in ``--out``: ``result.json``,
``result.csv`` (design, objective, every constraint with its margin, ζ per mode, the
paper's arrangements), ``convergence.png``, ``design.png`` (the plate with the optimised
per-hole fill extents beside arrangement 2), ``checkpoint.npz`` (``--resume``).
"""

import math
import os
import time

import numpy as np

from pdjax import io
from pdjax.app.study import budget_rows, convergence_figure, read_config, result_csv, run_starts, write_outputs

#: Every configuration key: (default, type, lo, hi, unit).
DEFAULTS = {
    "structure": ("plate", str, None, None, ""),
    "materials": (["tungsten_carbide", "stainless_steel", "aluminium"], list, None, None, ""),
    "mass_budget_g": (-1.0, float, -1.0, 5000.0, "g"),  # -1: the paper's arrangement 2 (401.6 g)
    "diameter_mm_min": (0.1, float, 0.05, 1.0, "mm"),
    "diameter_mm_max": (0.5, float, 0.05, 1.0, "mm"),
    "packing_min": (0.5, float, 0.05, 1.0, ""),
    "min_fill_length_mm": (0.0, float, 0.0, 299.0, "mm"),
    "objective": ("rms_accelerance", str, None, None, ""),
    "modes": ([2, 3, 4], list, 1, 5, ""),
    "tau": (0.05, float, 1e-4, 1.0, ""),
    "band_hz": ([], list, 0.0, 6400.0, "Hz"),  # []: modes 2-8 (from mode 2's band to the lines' top)
    "point": (2, int, 1, 4, ""),
    "method": ("adam", str, None, None, ""),
    "steps": (80, int, 1, 10000, ""),
    "starts": (2, int, 1, 100, ""),
    "seed": (0, int, 0, 2**31 - 1, ""),
    "learning_rate": (0.3, float, 1e-6, 10.0, ""),
    "start_scale": (1.0, float, 0.0, 10.0, ""),
    "checkpoint_every": (5, int, 1, 10000, ""),
    "basis_size": (12, int, 6, 14, ""),
    "num_modes": (12, int, 8, 40, ""),
    "spheres_per_hole": (5, int, 1, 20, ""),
    "shear_nodes": (24, int, 2, 64, ""),
    "resolution_hz": (1.0, float, 0.25, 5.0, "Hz"),
    "time_domain": (True, bool, None, None, ""),
}
CHOICES = {"objective": ("min_damping", "damping_per_mass", "peak_accelerance", "rms_accelerance"),
           "method": ("adam", "lbfgs"), "structure": ("plate",)}
ARRANGEMENT_NAMES = {"full": "arrangement 1 (full)", "partial": "arrangement 2 (partial)"}


def load_config(path=None, overrides=None):
    """``DEFAULTS`` updated by the TOML at ``path`` and ``overrides``, every value checked.
    **Raises** ``ValueError``: one line naming the file, the key, the value, the range, the unit."""
    config, where = read_config(path, overrides, DEFAULTS, CHOICES)
    budget = config["mass_budget_g"]
    if budget != -1.0 and budget <= 0.0:
        raise ValueError(f"{where}: key 'mass_budget_g' = {budget!r} is outside the allowed range (0, 5000] g "
                         "(or -1: the paper's arrangement 2)")
    return config


def make_problem(config):
    from pdjax.tasks.plate_design import plate_problem

    budget = None if config["mass_budget_g"] == -1.0 else config["mass_budget_g"] * 1e-3
    return plate_problem(basis_size=config["basis_size"], num_modes=config["num_modes"],
                         spheres_per_hole=config["spheres_per_hole"], shear_nodes=config["shear_nodes"],
                         resolution_hz=config["resolution_hz"], measurement=config["point"] - 1,
                         diameter_range=(config["diameter_mm_min"] * 1e-3, config["diameter_mm_max"] * 1e-3),
                         packing_min=config["packing_min"], min_fill_length=config["min_fill_length_mm"] * 1e-3,
                         mass_budget=budget)


def objective_band(config, problem):
    """The accelerance objectives' band, Hz: ``band_hz``, or modes 2–8 (mode 2's band's lower
    edge to the lines' top, past the empty plate's mode 8)."""
    if config["band_hz"]:
        return tuple(float(x) for x in config["band_hz"])
    return float(problem.bands[0][1]), float(problem.freqs[-1])


def make_objective(config, problem):
    from pdjax.tasks import design

    name = config["objective"]
    point = config["point"] - 1
    if name in ("min_damping", "damping_per_mass"):
        return design.OBJECTIVES[name](modes=tuple(config["modes"]), tau=config["tau"])
    band = objective_band(config, problem)
    if name == "peak_accelerance":
        return design.peak_accelerance(band=band, point=point)
    return design.rms_accelerance(band=band, point=point)


def _time_domain(problem, physical, material, value_fn):
    """ζ of modes 1–5, their frequencies, the objective's value and the ``design.Outputs`` on
    the time-domain route: the simulated test (diffrax, ``frf_damping``: random force at the
    calibration's level, H1 at the measurement point, fitted half-power) of the same traced
    system."""
    import jax.numpy as jnp

    from pdjax.tasks import design
    from pdjax.tasks import plate_design as pd
    from pdjax.model.response import frf_damping

    sys = pd.system(physical, problem, material)
    est = frf_damping(sys, modes=5, force_rms=problem.force_rms, band_hz=problem.band_hz,
                      resolution_hz=problem.resolution_hz, measurement=problem.measurement)
    points = problem.modes.phi_measure.shape[1]
    frf = jnp.full((points, est.freqs.shape[0]), jnp.nan + 0j).at[problem.measurement].set(est.frf)
    out = design.Outputs(est.zeta, est.frequency_hz, jnp.asarray(est.freqs), frf,
                         pd.particle_mass(physical, problem, material), jnp.asarray(problem.structure_mass), physical)
    return _finite(est.zeta), [float(x) for x in est.frequency_hz], float(value_fn(out)), out


def _finite(values):
    return [float(v) if math.isfinite(float(v)) else None for v in values]


def run_study(out_dir, config_path=None, resume=False, overrides=None, progress=print, stop_after=None):
    """Run the configured plate study and write its outputs to ``out_dir``. **Returns** the
    result dict (``None`` when ``stop_after`` interrupted it)."""
    import equinox as eqx

    from pdjax.tasks import design
    from pdjax.tasks import plate_design as pd

    clock = time.time()
    config = load_config(config_path, overrides)
    progress("plate problem: modes of the empty drilled plate, bands from the full arrangement ...")
    problem = make_problem(config)
    objective = make_objective(config, problem)
    value_fn, sense = objective
    sign = -1.0 if sense == "max" else 1.0
    evaluate = eqx.filter_jit(lambda p, m, _problem=problem: pd.evaluate_physical(p, _problem, m))

    def summary(physical, name):
        material = design.as_material(name)
        out = evaluate(physical, material)
        f8, z8 = pd.report_damping(physical, problem, material, out.accelerance)
        return {"material": name, "physical": physical.as_dict(), "objective": float(value_fn(out)),
                "particle_mass_kg": float(out.particle_mass),
                "mass_fraction": float(out.particle_mass) / problem.structure_mass,
                "zeta": _finite(z8), "frequency_hz": [float(x) for x in f8],
                "zeta_traced_modes_1_5": _finite(out.zeta),
                "constraints": pd.constraints(physical, problem, material)}

    paper = {}
    for arrangement in ("full", "partial"):
        s = summary(pd.paper_physical(problem, arrangement), "tungsten_carbide")
        s.update(arrangement=arrangement, name=ARRANGEMENT_NAMES[arrangement], diameter_mm=pd.PAPER_DIAMETER * 1e3,
                 packing=pd.PAPER_PACKING, within_budget=s["particle_mass_kg"] <= problem.mass_budget)
        paper[arrangement] = s
        progress(f"paper's {s['name']}: objective {s['objective']:.6g}, mass {s['particle_mass_kg'] * 1e3:.1f} g")
    progress(f"mass budget {problem.mass_budget * 1e3:.2f} g")
    optimised = run_starts(out_dir, problem, objective, config, resume, progress, stop_after, pd.to_physical, summary)
    if optimised is None:
        return None
    runs, _ = optimised
    t_opt = time.time() - clock
    best = min(runs, key=lambda s: sign * s["objective"] if math.isfinite(s["objective"]) else math.inf)
    progress(f"optimum: {best['material']}, objective {best['objective']:.6g}, "
             f"mass {best['particle_mass_kg'] * 1e3:.2f} g")
    improvement = {k: (best["objective"] / p["objective"]) ** (-sign) for k, p in paper.items()}
    improvement_td = None
    if config["time_domain"]:  # the optimiser's linearised route, checked by the simulated test
        for s in (best, *paper.values()):
            progress(f"time-domain check of {s.get('name', 'the optimum')} (simulated test, ~20 s) ...")
            physical, material = pd.PlatePhysical.from_dict(s["physical"]), design.as_material(s["material"])
            z, f, v, _ = _time_domain(problem, physical, material, value_fn)
            s.update(zeta_time_domain=z, frequency_hz_time_domain=f, objective_time_domain=v)
        improvement_td = {k: (best["objective_time_domain"] / p["objective_time_domain"]) ** (-sign)
                          for k, p in paper.items()}
    band = objective_band(config, problem) if "accelerance" in config["objective"] else None
    record = {
        **io.provenance(config),
        "structure": "plate",
        "objective": {"name": config["objective"], "sense": sense, "modes": config["modes"], "tau": config["tau"],
                      "band_hz": list(band) if band else None, "point": config["point"]},
        "route": "calibrated linearised model on the traceable plate system (pdjax.tasks.plate_design)",
        "problem": {"mass_budget_kg": problem.mass_budget, "structure_mass_kg": problem.structure_mass,
                    "diameter_range_m": list(problem.diameter_range), "packing_min": problem.packing_min,
                    "min_fill_length_m": problem.min_fill_length, "hole_diameter_m": problem.hole_diameter,
                    "hole_length_m": problem.length, "laterals_m": list(problem.laterals),
                    "bands_hz": [list(problem.bands[0]), list(problem.bands[1])],
                    "lines_hz": [float(problem.freqs[0]), float(problem.freqs[-1]), problem.resolution_hz],
                    "spheres_per_hole": problem.spheres_per_hole, "num_modes": problem.num_modes,
                    "basis_size": problem.basis_size},
        "optimum": best,
        "all_constraints_satisfied": all(c["satisfied"] for c in best["constraints"]),
        "paper_arrangements": paper,
        "improvement_factor": improvement,
        "improvement_factor_time_domain": improvement_td,
        "runs": [{k: v for k, v in r.items() if k != "constraints"} for r in runs],
        "seconds": {"optimisation": t_opt, "total": time.time() - clock},
    }
    return write_outputs(out_dir, record, problem, _write_csv, _plots, clock, progress)


def _write_csv(path, record):
    buf, w = result_csv(record)
    best = record["optimum"]
    name = record["objective"]["name"]
    labels = [f"x{i}" for i in range(4)] + [f"y{i}" for i in range(4)]
    for key, unit in (("diameter", "m"), ("packing", ""), ("fill_start", "m"), ("fill_end", "m"),
                      ("mass_scale", "")):
        values = best["physical"][key]
        if isinstance(values, list):
            for label, v in zip(labels, values):
                w.writerow(["design", f"{key}[{label}]", f"{v:.10g}", "", "", unit, ""])
        else:
            w.writerow(["design", key, f"{values:.10g}", "", "", unit, ""])
    w.writerow(["objective", name, f"{best['objective']:.10g}", "", "", "", ""])
    for k, p in record["paper_arrangements"].items():
        w.writerow(["objective", f"{p['name']} {name} ({p['particle_mass_kg'] * 1e3:.1f} g)",
                    f"{p['objective']:.10g}", "", "", "", ""])
        w.writerow(["objective", f"improvement factor over {p['name']}", f"{record['improvement_factor'][k]:.6g}",
                    "", "", "", ""])
        if record["improvement_factor_time_domain"] is not None:
            w.writerow(["objective", f"{p['name']} {name} (time domain)", f"{p['objective_time_domain']:.10g}",
                        "", "", "", ""])
            w.writerow(["objective", f"improvement factor over {p['name']} (time domain)",
                        f"{record['improvement_factor_time_domain'][k]:.6g}", "", "", "", ""])
    if "objective_time_domain" in best:
        w.writerow(["objective", name + " (time domain)", f"{best['objective_time_domain']:.10g}", "", "", "", ""])
        for k, z in enumerate(best["zeta_time_domain"]):
            w.writerow(["zeta_time_domain", f"mode {k + 1}", "unresolved" if z is None else f"{z:.6g}", "", "", "",
                        ""])
    budget_rows(w, record)
    for k, (z, f) in enumerate(zip(best["zeta"], best["frequency_hz"])):
        w.writerow(["zeta", f"mode {k + 1} ({f:.1f} Hz)", "unresolved" if z is None else f"{z:.6g}", "", "", "", ""])
    for p in record["paper_arrangements"].values():
        for k, z in enumerate(p["zeta"]):
            w.writerow([f"zeta {p['name']}", f"mode {k + 1}", "unresolved" if z is None else f"{z:.6g}", "", "", "",
                        ""])
    io.write_text(path, buf.getvalue())


def _plots(out_dir, record, problem):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import Normalize

    from pdjax.model.plate_system import EXCITATION_XY, MEASUREMENT_XY

    sign = -1 if record["objective"]["sense"] == "max" else 1
    convergence_figure(out_dir, record, f"plate, convergence, objective {record['objective']['name']}",
                       [(sign * math.log(p["objective"]), "k" if k == "partial" else "0.5", f"paper {p['name']}")
                        for k, p in record["paper_arrangements"].items()])

    mm, side = 1e3, problem.length
    norm = Normalize(problem.packing_min if problem.packing_min < 1 else 0.0, 1.0)
    cmap = plt.get_cmap("viridis")
    panels = [("optimum", record["optimum"]), ("paper", record["paper_arrangements"]["partial"])]
    fig, axes = plt.subplots(1, 2, figsize=(11, 5.6))
    for a, (kind, s) in zip(axes, panels):
        p = s["physical"]
        a.add_patch(plt.Rectangle((0, 0), side * mm, side * mm, fc="0.92", ec="k"))
        n = problem.holes_per_direction
        for i, lateral in enumerate(problem.laterals):
            c = (0.5 * side + lateral) * mm
            lo, hi = p["fill_start"][i] * mm, p["fill_end"][i] * mm
            line = dict(color="0.6", lw=1)
            if i < n:  # along x
                a.plot([0, side * mm], [c, c], **line)
                if hi > lo:
                    a.plot([lo, hi], [c, c], color=cmap(norm(p["packing"][i])), lw=6, solid_capstyle="butt")
                    a.text(0.5 * (lo + hi), c + 5, f"Θ {p['packing'][i]:.2f}", ha="center", fontsize=7)
            else:
                a.plot([c, c], [0, side * mm], **line)
                if hi > lo:
                    a.plot([c, c], [lo, hi], color=cmap(norm(p["packing"][i])), lw=6, solid_capstyle="butt")
                    a.text(c + 4, 0.5 * (lo + hi), f"Θ {p['packing'][i]:.2f}", rotation=90, va="center", fontsize=7)
        a.plot(*(np.asarray(EXCITATION_XY) * mm), "r*", ms=12, label="excitation")
        for k, (x, y) in enumerate(MEASUREMENT_XY):
            a.plot(x * mm, y * mm, "ks" if k == problem.measurement else "k.", ms=6)
            a.text(x * mm + 4, y * mm + 4, f"#{k + 1}", fontsize=8)
        a.set_xlim(-5, side * mm + 5)
        a.set_ylim(-5, side * mm + 5)
        a.set_aspect("equal")
        a.set_xlabel("x (mm)")
        a.set_ylabel("y (mm)")
        title = (f"optimum: {s['material']}, d = {p['diameter'] * mm:.3f} mm" if kind == "optimum"
                 else f"paper's {s['name']}: WC, d = 0.5 mm")
        a.set_title(f"{title}\n{s['particle_mass_kg'] * 1e3:.1f} g, {record['objective']['name']} = "
                    f"{s['objective']:.4g}", fontsize=9)
    fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=cmap), ax=axes, shrink=0.7, label="packing ratio Θ")
    fig.suptitle("fill extents per hole (bars; holes start at x = 0 / y = 0)")
    io.save_figure(fig, os.path.join(out_dir, "design.png"))
    plt.close(fig)


def describe(record):
    """A few lines summarising a plate result record."""
    b = record["optimum"]
    name = record["objective"]["name"]
    lines = [f"plate optimum ({b['material']}, d = {b['physical']['diameter'] * 1e3:.3f} mm): {name} = "
             f"{b['objective']:.5g}",
             f"  particle mass {b['particle_mass_kg'] * 1e3:.1f} g of budget "
             f"{record['problem']['mass_budget_kg'] * 1e3:.1f} g; constraints all satisfied: "
             f"{record['all_constraints_satisfied']} (min margin {min(c['margin'] for c in b['constraints']):.3g})"]
    td = record.get("improvement_factor_time_domain")
    if td is not None:
        lines[0] += f", {b['objective_time_domain']:.5g} (time domain)"
    for k, p in record["paper_arrangements"].items():
        lines.append(f"paper's {p['name']}, {p['particle_mass_kg'] * 1e3:.1f} g: {p['objective']:.5g}; "
                     f"improvement factor {record['improvement_factor'][k]:.3f}"
                     + (f", {td[k]:.3f} (time domain)" if td is not None else ""))
    return "\n".join(lines)


__all__ = ["DEFAULTS", "describe", "load_config", "run_study"]
