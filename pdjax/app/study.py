"""The beam design study behind ``pdjax optimise`` and ``optimise/beam_study.py``.

Configuration: a flat TOML table (``optimise/beam.toml`` lists every key with its default,
``DEFAULTS`` here); a bad key or value is one line naming the key, the value and the allowed
range. Outputs in ``--out``: ``result.json`` and ``result.csv`` (design, objective, every
constraint with its margin, per-mode damping on both routes, the paper's configurations),
``convergence.png``, ``design.png``, and ``checkpoint.npz`` (``--resume`` continues from it).
"""

import dataclasses
import math
import os
import time

import numpy as np

from pdjax import io

#: Every configuration key, its default and how it is checked: (default, type, lo, hi, unit).
DEFAULTS = {
    "holes": (3, int, 1, 6, ""),
    "hole_diameter_mm": (6.0, float, 1.0, 13.0, "mm"),
    "materials": (["tungsten_carbide", "stainless_steel", "aluminium"], list, None, None, ""),
    "mass_budget_fraction": (0.15, float, 0.0, 1.0, ""),
    "diameter_mm_min": (0.1, float, 0.05, 1.0, "mm"),
    "diameter_mm_max": (0.5, float, 0.05, 1.0, "mm"),
    "packing_min": (0.5, float, 0.05, 0.99, ""),
    "min_fill_length_mm": (50.0, float, 1.0, 500.0, "mm"),
    "max_offset_mm": (-1.0, float, -1.0, 7.0, "mm"),  # -1: as far as the walls allow
    "objective": ("min_damping", str, None, None, ""),
    "modes": ([1, 2, 3, 4, 5], list, 1, 5, ""),
    "tau": (0.05, float, 1e-4, 1.0, ""),
    "band_hz": ([250.0, 5000.0], list, 0.0, 6400.0, "Hz"),
    "method": ("adam", str, None, None, ""),
    "steps": (30, int, 1, 10000, ""),
    "starts": (2, int, 1, 100, ""),
    "seed": (0, int, 0, 2**31 - 1, ""),
    "learning_rate": (0.3, float, 1e-6, 10.0, ""),
    "start_scale": (1.0, float, 0.0, 10.0, ""),
    "checkpoint_every": (5, int, 1, 10000, ""),
    "shear_nodes": (24, int, 2, 64, ""),
    "time_domain": (True, bool, None, None, ""),
    "match_paper_mass": (True, bool, None, None, ""),
}
CHOICES = {"objective": ("min_damping", "damping_per_mass", "peak_accelerance", "rms_accelerance"),
           "method": ("adam", "lbfgs")}


def _range(lo, hi, unit):
    return f"[{lo:g}, {hi:g}]" + (f" {unit}" if unit else "")


def read_config(path, overrides, defaults, choices):
    """``defaults`` ({key: (default, type, lo, hi, unit)}) updated by the TOML file at ``path``
    and ``overrides``, every value checked (``choices`` {key: allowed values}; ``materials``,
    ``modes`` and ``band_hz`` by their meaning; ``band_hz`` may be [] where its default is).
    **Returns** ``(config, where)``. **Raises** ``ValueError``: one line naming the file, the
    key, the value, the allowed range and the unit."""
    from pdjax.bed.material import PARTICLE_MATERIALS

    where = f"config {path}" if path else "config"
    table = io.read_toml(path) if path is not None else {}
    table.update(overrides or {})
    config = {k: v[0] for k, v in defaults.items()}
    for key, value in table.items():
        if key not in defaults:
            raise ValueError(f"{where}: unknown key {key!r} (allowed: {', '.join(sorted(defaults))})")
        default, kind, lo, hi, unit = defaults[key]
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, kind) or (kind is not bool and isinstance(value, bool)):
            raise ValueError(f"{where}: key {key!r} must be {kind.__name__}, got {value!r}")
        if kind in (int, float) and not (lo <= value <= hi):
            raise ValueError(f"{where}: key {key!r} = {value!r} is outside the allowed range {_range(lo, hi, unit)}")
        if key in choices and value not in choices[key]:
            raise ValueError(f"{where}: key {key!r} = {value!r} is not one of {list(choices[key])}")
        if key == "materials" and (not value or any(m not in PARTICLE_MATERIALS for m in value)):
            raise ValueError(f"{where}: key 'materials' = {value!r} must be a non-empty list of "
                             f"{sorted(PARTICLE_MATERIALS)}")
        if key in ("modes", "band_hz") and not (key == "band_hz" and value == [] == default):
            number = int if key == "modes" else int | float
            bad = [x for x in value if isinstance(x, bool) or not isinstance(x, number) or not lo <= x <= hi]
            if bad or not value or (key == "band_hz" and (len(value) != 2 or value[0] >= value[1])):
                shape = "[lo, hi] with lo < hi" if key == "band_hz" else "a non-empty list of mode numbers"
                raise ValueError(f"{where}: key {key!r} = {value!r} must be {shape} in {_range(lo, hi, unit)}")
        config[key] = value
    if config["diameter_mm_min"] >= config["diameter_mm_max"]:
        raise ValueError(f"{where}: key 'diameter_mm_min' = {config['diameter_mm_min']!r} must be below "
                         f"'diameter_mm_max' = {config['diameter_mm_max']!r}")
    return config, where


def load_config(path=None, overrides=None):
    """``DEFAULTS`` updated by the TOML file at ``path`` and ``overrides``; every value checked.

    **Raises** ``ValueError`` with one line naming the file, the key, the value and the range.
    """
    defaults = {**DEFAULTS, "structure": ("beam", str, None, None, "")}
    config, where = read_config(path, overrides, defaults, {**CHOICES, "structure": ("beam", "plate")})
    if config.pop("structure") != "beam":  # not part of the beam's configuration (its hash is unchanged)
        raise ValueError(f"{where}: a plate configuration is run by pdjax.app.plate_study")
    if config["diameter_mm_max"] > config["hole_diameter_mm"] / 5.0:
        raise ValueError(f"{where}: key 'diameter_mm_max' = {config['diameter_mm_max']!r} is outside the allowed "
                         f"range (0, {config['hole_diameter_mm'] / 5.0:g}] mm (a fifth of the hole diameter)")
    return config


def make_problem(config):
    from pdjax.tasks.design import beam_problem

    return beam_problem(holes=config["holes"], hole_diameter=config["hole_diameter_mm"] * 1e-3,
                        mass_budget_fraction=config["mass_budget_fraction"],
                        diameter_range=(config["diameter_mm_min"] * 1e-3, config["diameter_mm_max"] * 1e-3),
                        packing_min=config["packing_min"], min_fill_length=config["min_fill_length_mm"] * 1e-3,
                        max_offset=None if config["max_offset_mm"] < 0 else config["max_offset_mm"] * 1e-3,
                        shear_nodes=config["shear_nodes"])


def make_objective(config):
    from pdjax.tasks import design

    name = config["objective"]
    if name in ("min_damping", "damping_per_mass"):
        return design.OBJECTIVES[name](modes=tuple(config["modes"]), tau=config["tau"])
    if name == "peak_accelerance":
        return design.peak_accelerance(band=tuple(config["band_hz"]))
    return design.rms_accelerance(band=tuple(config["band_hz"]))


#: The paper's tested beam configurations (Table 4): particle sizes (mm) × packing ratios,
#: every hole filled over its full length, holes at lateral −12.5, 0, 12.5 mm on the mid-plane.
PAPER_SIZES_MM = (0.1, 0.3, 0.5)
PAPER_PACKINGS = (0.5, 0.9, 1.0)


def paper_physical(problem, diameter_mm, packing):
    import jax.numpy as jnp

    from pdjax.tasks.design import Physical

    n = problem.holes
    lateral = (jnp.arange(n) - 0.5 * (n - 1)) * 12.5e-3
    return Physical(jnp.asarray(diameter_mm * 1e-3), jnp.full(n, packing), jnp.zeros(n), jnp.full(n, problem.length),
                    jnp.zeros(n), lateral, jnp.asarray(1.0))


def _time_domain(problem, physical, material, value_fn):
    """ζ of modes 1–5 by the time-domain simulation + H1 + fitted half-power at the
    calibration's force level, and the objective's value on that FRF."""
    import jax.numpy as jnp

    from pdjax.tasks import design
    from pdjax.tasks.calibration import SETTINGS
    from pdjax.model.response import frf_damping

    sys = design.system(physical, problem, material)
    est = frf_damping(sys, modes=5, force_rms=SETTINGS["force_rms_n"], band_hz=SETTINGS["band_hz"],
                      resolution_hz=SETTINGS["resolution_hz"], measurement=problem.measurement)
    out = design.Outputs(est.zeta, est.frequency_hz, jnp.asarray(est.freqs), jnp.asarray(est.frf)[None],
                         design.particle_mass(physical, problem, material), jnp.asarray(problem.structure_mass),
                         physical)
    return np.asarray(est.zeta), np.asarray(est.frequency_hz), float(value_fn(out))


def structure_of(config_path=None, overrides=None):
    """The ``structure`` key of a study configuration ("beam" when absent)."""
    table = io.read_toml(config_path) if config_path is not None else {}
    table.update(overrides or {})
    return table.get("structure", "beam")


def run_study(out_dir, config_path=None, resume=False, overrides=None, progress=print, stop_after=None):
    """Run the configured study and write its outputs to ``out_dir``. **Returns** the result dict
    (``None`` when ``stop_after`` interrupted it). A configuration with ``structure = "plate"``
    runs the plate study (``pdjax.app.plate_study``)."""
    import equinox as eqx

    from pdjax.tasks import design

    if structure_of(config_path, overrides) == "plate":
        from pdjax.app import plate_study

        return plate_study.run_study(out_dir, config_path, resume, overrides, progress, stop_after)
    clock = time.time()
    config = load_config(config_path, overrides)
    problem = make_problem(config)
    objective = make_objective(config)
    value_fn, sense = objective
    budget_from_fraction = problem.mass_budget
    # (the model does not depend on the budget, so one compiled evaluation serves both problems)
    evaluate = eqx.filter_jit(lambda p, m, _problem=problem: design.evaluate_physical(p, _problem, m))

    def summary(physical, name):
        material = design.as_material(name)
        out = evaluate(physical, material)
        return {"material": name, "physical": physical.as_dict(), "objective": float(value_fn(out)),
                "particle_mass_kg": float(out.particle_mass),
                "mass_fraction": float(out.particle_mass) / problem.structure_mass,
                "zeta_linear": np.asarray(out.zeta).tolist(),
                "frequency_hz_linear": np.asarray(out.frequency_hz).tolist(),
                "constraints": design.constraints(physical, problem, material)}

    # The paper's nine beam configurations (WC, full-length fills) on the same model and
    # objective; the best within the budget sets the optimisation's budget (equal or lower mass).
    paper = []
    for d_mm in PAPER_SIZES_MM:
        for packing in PAPER_PACKINGS:
            s = summary(paper_physical(problem, d_mm, packing), "tungsten_carbide")
            s.update(diameter_mm=d_mm, packing=packing, within_budget=s["particle_mass_kg"] <= problem.mass_budget)
            paper.append(s)
    eligible = [p for p in paper if p["within_budget"]]
    sign = -1.0 if sense == "max" else 1.0
    if not eligible:
        raise ValueError(f"no configuration of the paper is within the mass budget {problem.mass_budget:g} kg "
                         "(raise mass_budget_fraction)")
    paper_best = min(eligible, key=lambda s: sign * s["objective"])
    progress(f"paper's best within the budget: {paper_best['diameter_mm']} mm, Theta {paper_best['packing']}, "
             f"objective {paper_best['objective']:.6g}, mass {paper_best['particle_mass_kg']:.4f} kg")
    if config["match_paper_mass"]:
        problem = dataclasses.replace(problem, mass_budget=min(problem.mass_budget, paper_best["particle_mass_kg"]))
        progress(f"mass budget set to the paper's best configuration's mass: {problem.mass_budget:.6g} kg")
    optimised = run_starts(out_dir, problem, objective, config, resume, progress, stop_after, design.to_physical,
                           summary)
    if optimised is None:
        return None
    runs, result = optimised
    t_opt = time.time() - clock
    best_run = result["runs"][runs.index(min(runs, key=lambda s: sign * s["objective"]))]
    best_material = design.as_material(best_run["material"])
    best_physical = design.to_physical(best_run["design"], problem, best_material)
    best = summary(best_physical, best_run["material"])
    progress(f"optimum: {best['material']}, objective {best['objective']:.6g}, mass {best['particle_mass_kg']:.4f} kg")
    improvement = (best["objective"] / paper_best["objective"]) ** (-sign)
    if config["time_domain"]:
        progress("time-domain check of the optimum and of the paper's best (frf_damping) ...")
        for s, physical, material in ((best, best_physical, best_material),
                                      (paper_best, paper_physical(problem, paper_best["diameter_mm"],
                                                                  paper_best["packing"]),
                                       design.as_material("tungsten_carbide"))):
            z, f, v = _time_domain(problem, physical, material, value_fn)
            s.update(zeta_time_domain=z.tolist(), frequency_hz_time_domain=f.tolist(), objective_time_domain=v)
    improvement_td = None
    if config["time_domain"]:
        improvement_td = (best["objective_time_domain"] / paper_best["objective_time_domain"]) ** (-sign)
    record = {
        **io.provenance(config),
        "objective": {"name": config["objective"], "sense": sense, "modes": config["modes"], "tau": config["tau"],
                      "band_hz": config["band_hz"]},
        "route": "calibrated linearised model (pdjax.model.linear, calibration.SETTINGS); check: frf_damping",
        "problem": {"mass_budget_kg": problem.mass_budget, "mass_budget_from_fraction_kg": budget_from_fraction,
                    "structure_mass_kg": problem.structure_mass,
                    "diameter_range_m": list(problem.diameter_range), "packing_min": problem.packing_min,
                    "min_fill_length_m": problem.min_fill_length, "max_offset_m": problem.max_offset,
                    "hole_diameter_m": problem.hole_diameter, "holes": problem.holes},
        "optimum": best,
        "all_constraints_satisfied": all(c["satisfied"] for c in best["constraints"]),
        "paper_best": paper_best,
        "improvement_factor": improvement,
        "improvement_factor_time_domain": improvement_td,
        "paper_configurations": [{k: v for k, v in p.items() if k not in ("constraints", "physical")} for p in paper],
        "runs": [{k: v for k, v in r.items() if k != "constraints"} for r in runs],
        "seconds": {"optimisation": t_opt, "total": time.time() - clock},
    }
    return write_outputs(out_dir, record, problem, _write_csv, _plots, clock, progress)


def run_starts(out_dir, problem, objective, config, resume, progress, stop_after, to_physical, summary):
    """``design.run`` of ``problem`` under the study's ``config``, checkpointing to
    ``out_dir``/checkpoint.npz (a stale one is removed unless ``resume``). **Returns**
    ``(runs, result)``: each run's ``summary(physical, material_name)`` with its start and
    history, and ``design.run``'s result; ``None`` when ``stop_after`` interrupted it."""
    from pdjax.tasks import design

    os.makedirs(out_dir, exist_ok=True)
    checkpoint = os.path.join(out_dir, "checkpoint.npz")
    if not resume and os.path.exists(checkpoint):
        os.remove(checkpoint)
    result = design.run(problem, objective, materials=tuple(config["materials"]), method=config["method"],
                        steps=config["steps"], num_starts=config["starts"], seed=config["seed"],
                        learning_rate=config["learning_rate"], start_scale=config["start_scale"],
                        checkpoint=checkpoint, checkpoint_every=config["checkpoint_every"], resume=resume,
                        config=config, progress=progress, stop_after=stop_after)
    if result is None:
        return None
    runs = [{**summary(to_physical(r["design"], problem, design.as_material(r["material"])), r["material"]),
             "start": r["start"], "history": r["history"]} for r in result["runs"]]
    return runs, result


def write_outputs(out_dir, record, problem, write_csv, plots, clock, progress):
    """Write a study's ``result.json``, ``result.csv`` (``write_csv(path, record)``) and
    figures (``plots(out_dir, record, problem)``), the JSON again with the total time since
    ``clock``. **Returns** ``record``."""
    io.write_json(os.path.join(out_dir, "result.json"), record)
    write_csv(os.path.join(out_dir, "result.csv"), record)
    plots(out_dir, record, problem)
    record["seconds"]["total"] = time.time() - clock
    io.write_json(os.path.join(out_dir, "result.json"), record)
    progress(f"wrote result.json, result.csv, convergence.png, design.png to {out_dir} "
             f"({record['seconds']['total']:.0f} s)")
    return record


def result_csv(record):
    """A study's ``result.csv`` begun: **returns** ``(buffer, writer)`` after the provenance
    line, the header and the optimum's material row."""
    import csv
    import io as _io
    import json

    buf = _io.StringIO()
    buf.write("# " + json.dumps(io.provenance(record["config"]), sort_keys=True) + "\n")
    w = csv.writer(buf)
    w.writerow(["section", "name", "value", "bound", "margin", "unit", "satisfied"])
    w.writerow(["design", "material", record["optimum"]["material"], "", "", "", ""])
    return buf, w


def budget_rows(w, record):
    """The optimum's particle mass against the budget and one row per constraint."""
    best, budget = record["optimum"], record["problem"]["mass_budget_kg"]
    w.writerow(["mass", "particle mass", f"{best['particle_mass_kg']:.10g}", f"{budget:.10g}",
                f"{budget - best['particle_mass_kg']:.6g}", "kg", ""])
    for c in best["constraints"]:
        w.writerow(["constraint", f"{c['name']} {c['kind']}", f"{c['value']:.10g}", f"{c['bound']:.10g}",
                    f"{c['margin']:.6g}", c["unit"], c["satisfied"]])


def convergence_figure(out_dir, record, title, references=()):
    """``convergence.png``: the loss of every run against iteration, with horizontal
    ``references`` ((value, colour, label), in loss units)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for r in record["runs"]:
        ax.plot(range(1, len(r["history"]) + 1), r["history"], lw=1, label=f"{r['material']} start {r['start'] + 1}")
    for value, colour, label in references:
        ax.axhline(value, ls="--", lw=0.8, color=colour, label=label)
    ax.set_xlabel("iteration")
    ax.set_ylabel("loss (" + ("−ln" if record["objective"]["sense"] == "max" else "ln") + " objective)")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    io.save_figure(fig, os.path.join(out_dir, "convergence.png"))
    plt.close(fig)


def _write_csv(path, record):
    buf, w = result_csv(record)
    best = record["optimum"]
    name = record["objective"]["name"]
    for key, unit in (("diameter", "m"), ("packing", ""), ("fill_start", "m"), ("fill_end", "m"), ("offset", "m"),
                      ("lateral", "m"), ("mass_scale", "")):
        values = best["physical"][key]
        for i, v in enumerate(values if isinstance(values, list) else [values]):
            w.writerow(["design", key if not isinstance(values, list) else f"{key}[{i}]", f"{v:.10g}", "", "", unit,
                        ""])
    w.writerow(["objective", record["objective"]["name"], f"{best['objective']:.10g}", "", "", "", ""])
    if "objective_time_domain" in best:
        w.writerow(["objective", name + " (time domain)", f"{best['objective_time_domain']:.10g}", "", "", "", ""])
    w.writerow(["objective", "paper best " + name, f"{record['paper_best']['objective']:.10g}", "", "", "", ""])
    w.writerow(["objective", "improvement factor", f"{record['improvement_factor']:.6g}", "", "", "", ""])
    if record["improvement_factor_time_domain"] is not None:
        w.writerow(["objective", "paper best " + name + " (time domain)",
                    f"{record['paper_best']['objective_time_domain']:.10g}", "", "", "", ""])
        w.writerow(["objective", "improvement factor (time domain)", f"{record['improvement_factor_time_domain']:.6g}",
                    "", "", "", ""])
    budget_rows(w, record)
    for k in range(5):
        w.writerow(["zeta_linear", f"mode {k + 1}", f"{best['zeta_linear'][k]:.6g}", "", "", "", ""])
        if "zeta_time_domain" in best:
            w.writerow(["zeta_time_domain", f"mode {k + 1}", f"{best['zeta_time_domain'][k]:.6g}", "", "", "", ""])
    io.write_text(path, buf.getvalue())


def _plots(out_dir, record, problem):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Polygon, Rectangle

    from pdjax.bed.packing import fill_height

    convergence_figure(out_dir, record, f"convergence, objective {record['objective']['name']}")

    best = record["optimum"]
    p = best["physical"]
    mm = 1e3
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6.5), gridspec_kw={"height_ratios": [1.3, 1]})
    a1.add_patch(Rectangle((-problem.width / 2 * mm, -problem.height / 2 * mm), problem.width * mm,
                           problem.height * mm, fc="0.85", ec="k"))
    for i in range(problem.holes):
        a1.add_patch(Circle((p["lateral"][i] * mm, p["offset"][i] * mm), problem.radius * mm, fc="w", ec="k"))
        # the bed: the circular segment of height H(Θ) from the hole's bottom
        height = float(fill_height(p["packing"][i], problem.radius))
        half = np.arccos(np.clip(1.0 - height / problem.radius, -1.0, 1.0))  # from the bottom point
        t = -math.pi / 2 + np.linspace(-half, half, 60)
        a1.add_patch(Polygon(np.stack([p["lateral"][i] + problem.radius * np.cos(t),
                                       p["offset"][i] + problem.radius * np.sin(t)], axis=1) * mm,
                             closed=True, fc="tab:orange", ec="none", alpha=0.7))
        a1.text(p["lateral"][i] * mm, p["offset"][i] * mm, f"Θ={p['packing'][i]:.2f}", ha="center", va="center",
                fontsize=8)
    a1.set_xlim(-problem.width / 2 * mm - 2, problem.width / 2 * mm + 2)
    a1.set_ylim(-problem.height / 2 * mm - 2, problem.height / 2 * mm + 2)
    a1.set_aspect("equal")
    a1.set_xlabel("lateral (mm)")
    a1.set_ylabel("height (mm)")
    a1.set_title(f"optimised section: {best['material']}, d = {p['diameter'] * mm:.3f} mm, "
                 f"{best['particle_mass_kg'] * 1e3:.1f} g (bed: filled segment at Θ)")
    for i in range(problem.holes):
        a2.barh(i, (p["fill_end"][i] - p["fill_start"][i]) * mm, left=p["fill_start"][i] * mm, color="tab:orange")
        a2.barh(i, problem.length * mm, left=0, fill=False, ec="k")
    a2.set_yticks(range(problem.holes), [f"hole {i}" for i in range(problem.holes)])
    a2.set_xlabel("position along the beam (mm)")
    a2.set_title("fill extents")
    fig.tight_layout()
    io.save_figure(fig, os.path.join(out_dir, "design.png"))
    plt.close(fig)


def describe(record):
    """A few lines summarising a result record (beam or plate)."""
    if record.get("structure") == "plate":
        from pdjax.app.plate_study import describe as plate_describe

        return plate_describe(record)
    b, pb = record["optimum"], record["paper_best"]
    lines = [f"optimum ({b['material']}): {record['objective']['name']} = {b['objective']:.5g} (linear)"
             + (f", {b['objective_time_domain']:.5g} (time domain)" if "objective_time_domain" in b else ""),
             f"  particle mass {b['particle_mass_kg'] * 1e3:.1f} g of budget "
             f"{record['problem']['mass_budget_kg'] * 1e3:.1f} g;"
             f" constraints all satisfied: {record['all_constraints_satisfied']} (min margin "
             f"{min(c['margin'] for c in b['constraints']):.3g})",
             f"paper's best within budget: {pb['diameter_mm']} mm, Θ = {pb['packing']}: {pb['objective']:.5g}"
             + (f" (time domain {pb['objective_time_domain']:.5g})" if "objective_time_domain" in pb else "")
             + f", {pb['particle_mass_kg'] * 1e3:.1f} g",
             f"improvement factor {record['improvement_factor']:.3f} (linear)"
             + (f", {record['improvement_factor_time_domain']:.3f} (time domain)"
                if record.get("improvement_factor_time_domain") is not None else "")]
    return "\n".join(lines)


__all__ = ["DEFAULTS", "describe", "load_config", "run_study"]
