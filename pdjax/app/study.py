"""The design study behind ``pdjax optimise``: one runner for the beam and the plate.

A study is a flat TOML table (``optimise/beam.toml``, ``optimise/plate.toml``: every key with
its default); ``structure = "beam" | "plate"`` (default "beam") picks the design space, once
(``STUDIES``); ``structure_file`` (a ``pdjax.tasks.structure_file`` TOML, relative to the
study's file) designs that beam or plate instead of the paper's; everything else is
common: the checked configuration (one line naming the key, the value and the allowed range
on a bad one), the paper's configurations evaluated on
the same route and objective, the optimiser driver (``pdjax.tasks.design.run``: seeded starts
per material, checkpoints, ``--resume``), the time-domain check of the optimum, and the
outputs in ``--out``: ``result.json`` and ``result.csv`` (design, objective, every constraint
with its margin, per-mode damping, the paper's configurations), ``convergence.png``,
``design.png``, and ``checkpoint.eqx``.

* beam: the paper's steel beam, holes placed (offset, lateral) and filled (diameter,
  material, Θ and fill extent per hole) under a particle-mass budget (a fraction of the
  beam's mass, and with ``match_paper_mass`` at most the mass of the paper's best tested
  configuration within it); the paper's nine configurations (Table 4) for comparison.
* plate: the paper's plate, its eight holes filled (diameter, material, Θ and fill extent
  per hole) under a particle-mass budget (default: the paper's arrangement 2, 401.6 g); the
  paper's two arrangements (WC 0.5 mm, Θ = 1) for comparison; a plate of your own: its holes
  (one diameter, each running its side), budget default half of every hole filled (WC 0.5 mm,
  Θ = 1), which is its reference.
"""

import dataclasses
import math
import os
import time

import numpy as np

from pdjax import io, paper
from pdjax._validate import PdjaxInputError
from pdjax.app.config import read_config

#: The objectives a configuration may name, and the optimisers.
CHOICES = {"objective": ("min_damping", "damping_per_mass", "peak_accelerance", "rms_accelerance"),
           "method": ("adam", "lbfgs"), "closure": ("contact", "granular")}
#: Keys of every study: (default, type, lo, hi, unit); each structure adds its own.
COMMON = {
    "materials": (["tungsten_carbide", "stainless_steel", "aluminium"], list, None, None, ""),
    "diameter_mm_min": (0.1, float, 0.05, 1.0, "mm"),
    "diameter_mm_max": (0.5, float, 0.05, 1.0, "mm"),
    "tau": (0.05, float, 1e-4, 1.0, ""),
    "method": ("adam", str, None, None, ""),
    "starts": (2, int, 1, 100, ""),
    "seed": (0, int, 0, 2**31 - 1, ""),
    "learning_rate": (0.3, float, 1e-6, 10.0, ""),
    "start_scale": (1.0, float, 0.0, 10.0, ""),
    "checkpoint_every": (5, int, 1, 10000, ""),
    "shear_nodes": (24, int, 2, 64, ""),
    "time_domain": (True, bool, None, None, ""),
    # the bed's closure and the test level (random force RMS over 0-6.4 kHz); -1: the closure's
    # own level, 0.5 N for "contact" (its calibration), the paper's 10 N for "granular"
    "closure": ("contact", str, None, None, ""),
    "force_rms_n": (-1.0, float, -1.0, 100.0, "N"),
}


def _level(config, where):
    """The study's test level, N RMS (None: the closure's own); one line naming the key if it is
    neither -1 nor positive."""
    level = config["force_rms_n"]
    if level == -1.0:
        return None
    if not level > 0.0:
        raise PdjaxInputError(f"{where}: key 'force_rms_n' = {level!r} is outside the allowed range (0, 100] N "
                              "(or -1: the closure's own level)")
    return level


def _finite(values):
    return [float(v) if math.isfinite(float(v)) else None for v in values]


def make_objective(config, band, point):
    """The configured objective ``(value_fn, sense)``: ``modes`` and ``tau`` for the damping
    objectives, ``band`` (Hz) and ``point`` (index) for the accelerance ones."""
    from pdjax.tasks import design

    name = config["objective"]
    if name in ("min_damping", "damping_per_mass"):
        return design.OBJECTIVES[name](modes=tuple(config["modes"]), tau=config["tau"])
    if name == "peak_accelerance":
        return design.peak_accelerance(band=band, point=point)
    return design.rms_accelerance(band=band, point=point)


def time_domain(space, physical, material, value_fn):
    """ζ of modes 1–5 (None where unresolved), their frequencies, the objective's value and
    the ``Outputs`` on the time-domain route: the simulated test (diffrax, ``frf_damping``:
    random force at the space's level, H1 at its measurement point, fitted half-power) of the
    same system the optimiser differentiates (``space.system``)."""
    import jax.numpy as jnp

    from pdjax.model.response import frf_damping
    from pdjax.tasks.design import Outputs

    sys = space.system(physical, material)
    est = frf_damping(sys, modes=5, force_rms=space.force_rms, band_hz=space.band_hz,
                      resolution_hz=space.resolution_hz, measurement=space.measurement)
    points = sys.phi_measure.shape[1]
    frf = jnp.full((points, est.freqs.shape[0]), jnp.nan + 0j).at[space.measurement].set(est.frf)
    out = Outputs(est.zeta, est.frequency_hz, jnp.asarray(est.freqs), frf, space.particle_mass(physical, material),
                  jnp.asarray(space.structure_mass), physical)
    return _finite(est.zeta), [float(x) for x in est.frequency_hz], float(value_fn(out)), out


def _beam_csv(path, record):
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


def _route_title(record):
    """The closure, route and test level of a study, for figure titles."""
    problem = record.get("problem", {})
    closure, level = problem.get("closure"), problem.get("force_rms_n")
    return ", ".join(t for t in ((f"{closure} closure" if closure else None), "linear route",
                                 (f"{level:g} N RMS" if level is not None else None)) if t)


def _beam_plots(out_dir, record, space):
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle, Polygon, Rectangle

    from pdjax.bed.packing import fill_height

    convergence_figure(out_dir, record, f"convergence, objective {record['objective']['name']} "
                                        f"({_route_title(record)})")

    best = record["optimum"]
    p = best["physical"]
    mm = 1e3
    fig = Figure(figsize=(8, 6.5), layout="constrained")
    a1, a2 = fig.subplots(2, 1, gridspec_kw={"height_ratios": [1.3, 1]})
    a1.add_patch(Rectangle((-space.width / 2 * mm, -space.height / 2 * mm), space.width * mm,
                           space.height * mm, fc="0.85", ec="k"))
    for i in range(space.holes):
        a1.add_patch(Circle((p["lateral"][i] * mm, p["offset"][i] * mm), space.radius * mm, fc="w", ec="k"))
        # the bed: the circular segment of height H(Θ) from the hole's bottom
        height = float(fill_height(p["packing"][i], space.radius))
        half = np.arccos(np.clip(1.0 - height / space.radius, -1.0, 1.0))  # from the bottom point
        t = -math.pi / 2 + np.linspace(-half, half, 60)
        a1.add_patch(Polygon(np.stack([p["lateral"][i] + space.radius * np.cos(t),
                                       p["offset"][i] + space.radius * np.sin(t)], axis=1) * mm,
                             closed=True, fc="tab:orange", ec="none", alpha=0.7))
        a1.text(p["lateral"][i] * mm, p["offset"][i] * mm, f"Θ={p['packing'][i]:.2f}", ha="center", va="center",
                fontsize=8)
    a1.set_xlim(-space.width / 2 * mm - 2, space.width / 2 * mm + 2)
    a1.set_ylim(-space.height / 2 * mm - 2, space.height / 2 * mm + 2)
    a1.set_aspect("equal")
    a1.set_xlabel("lateral (mm)")
    a1.set_ylabel("height (mm)")
    a1.set_title(f"optimised section: {best['material']}, d = {p['diameter'] * mm:.3f} mm, "
                 f"{best['particle_mass_kg'] * 1e3:.1f} g (bed: filled segment at Θ)")
    for i in range(space.holes):
        a2.barh(i, (p["fill_end"][i] - p["fill_start"][i]) * mm, left=p["fill_start"][i] * mm, color="tab:orange")
        a2.barh(i, space.length * mm, left=0, fill=False, ec="k")
    a2.set_yticks(range(space.holes), [f"hole {i}" for i in range(space.holes)])
    a2.set_xlabel("position along the beam (mm)")
    a2.set_title("fill extents")
    fig.suptitle(f"objective {record['objective']['name']} = {best['objective']:.4g} ({_route_title(record)})",
                 fontsize=10)
    io.save_figure(fig, os.path.join(out_dir, "design.png"))


def _beam_describe(record):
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


def _plate_csv(path, record):
    buf, w = result_csv(record)
    best = record["optimum"]
    name = record["objective"]["name"]
    nx = record["problem"]["x_holes"]
    labels = [f"x{i}" for i in range(nx)] + [f"y{i}" for i in range(len(record["problem"]["laterals_m"]) - nx)]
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
            _zeta_row(w, "zeta_time_domain", f"mode {k + 1}", z)
    budget_rows(w, record)
    for k, (z, f) in enumerate(zip(best["zeta"], best["frequency_hz"])):
        _zeta_row(w, "zeta", f"mode {k + 1} ({f:.1f} Hz)", z)
    for p in record["paper_arrangements"].values():
        for k, z in enumerate(p["zeta"]):
            _zeta_row(w, f"zeta {p['name']}", f"mode {k + 1}", z)
    io.write_text(path, buf.getvalue())


def _plate_plots(out_dir, record, space):
    import matplotlib
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    EXCITATION_XY, MEASUREMENT_XY = np.asarray(space.setup.excitation), np.asarray(space.setup.measurement)
    arrangements = record["paper_arrangements"]
    reference = "partial" if "partial" in arrangements else "full"

    sign = -1 if record["objective"]["sense"] == "max" else 1
    convergence_figure(out_dir, record, f"plate, convergence, objective {record['objective']['name']} "
                                        f"({_route_title(record)})",
                       [(sign * math.log(p["objective"]), "k" if k == reference else "0.5", _reference_name(record, p))
                        for k, p in arrangements.items()])

    mm, side, across = 1e3, space.length, space.plan_width
    norm = Normalize(space.packing_min if space.packing_min < 1 else 0.0, 1.0)
    cmap = matplotlib.colormaps["viridis"]
    panels = [("optimum", record["optimum"]), ("paper", arrangements[reference])]
    fig = Figure(figsize=(11, 6.0), layout="constrained")
    axes = fig.subplots(1, 2)
    for a, (kind, s) in zip(axes, panels):
        p = s["physical"]
        a.add_patch(Rectangle((0, 0), side * mm, across * mm, fc="0.92", ec="k"))
        n = space.holes_per_direction
        for i, lateral in enumerate(space.laterals):
            c = (0.5 * (across if i < n else side) + lateral) * mm
            lo, hi = p["fill_start"][i] * mm, p["fill_end"][i] * mm
            line = dict(color="0.6", lw=1)
            if i < n:  # along x
                a.plot([0, side * mm], [c, c], **line)
                if hi > lo:
                    a.plot([lo, hi], [c, c], color=cmap(norm(p["packing"][i])), lw=6, solid_capstyle="butt")
                    a.text(0.5 * (lo + hi), c + 5, f"Θ {p['packing'][i]:.2f}", ha="center", fontsize=7)
            else:
                a.plot([c, c], [0, across * mm], **line)
                if hi > lo:
                    a.plot([c, c], [lo, hi], color=cmap(norm(p["packing"][i])), lw=6, solid_capstyle="butt")
                    a.text(c + 4, 0.5 * (lo + hi), f"Θ {p['packing'][i]:.2f}", rotation=90, va="center", fontsize=7)
        a.plot(*(np.asarray(EXCITATION_XY) * mm), "r*", ms=12, label="excitation")
        for k, (x, y) in enumerate(MEASUREMENT_XY):
            a.plot(x * mm, y * mm, "ks" if k == space.measurement else "k.", ms=6)
            a.text(x * mm + 4, y * mm + 4, f"#{k + 1}", fontsize=8)
        a.set_xlim(-5, side * mm + 5)
        a.set_ylim(-5, across * mm + 5)
        a.set_aspect("equal")
        a.set_xlabel("x (mm)")
        a.set_ylabel("y (mm)")
        title = (f"optimum: {s['material']}, d = {p['diameter'] * mm:.3f} mm" if kind == "optimum"
                 else f"{_reference_name(record, s)}: WC, d = 0.5 mm")
        a.set_title(f"{title}\n{s['particle_mass_kg'] * 1e3:.1f} g, {record['objective']['name']} = "
                    f"{s['objective']:.4g}", fontsize=9)
    fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=axes, shrink=0.7, label="packing ratio Θ")
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", fontsize=8, frameon=False)
    fig.suptitle(f"fill extents per hole (bars; holes start at x = 0 / y = 0); {_route_title(record)}")
    io.save_figure(fig, os.path.join(out_dir, "design.png"))


def _reference_name(record, arrangement):
    """A plate reference's name: the paper's arrangement, or your plate's full fill."""
    own = record.get("config", {}).get("structure_file")
    return f"your plate, {arrangement['name']}" if own else f"paper's {arrangement['name']}"


def _plate_describe(record):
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
        lines.append(f"{_reference_name(record, p)}, {p['particle_mass_kg'] * 1e3:.1f} g: {p['objective']:.5g}; "
                     f"improvement factor {record['improvement_factor'][k]:.3f}"
                     + (f", {td[k]:.3f} (time domain)" if td is not None else ""))
    return "\n".join(lines)


def _own_structure(path, kind):
    """(structure, test setup) of a study's ``structure_file``, which must describe a ``kind``."""
    from pdjax.tasks import structure_file

    specimen = structure_file.from_table(io.read_toml(path), path)
    if specimen.kind != kind:
        raise PdjaxInputError(f"structure_file = {path!r} describes a {specimen.kind}: the {kind} study takes a "
                              f"{kind} (structure = {specimen.kind!r})")
    return specimen.structure, specimen.setup


class BeamStudy:
    """The beam's study: keys (``DEFAULTS``), space, references (the paper's nine tested
    configurations, WC, full-length fills), record fields and outputs."""

    name = "beam"
    DEFAULTS = {
        "holes": (3, int, 1, 6, ""),
        "hole_diameter_mm": (6.0, float, 1.0, 13.0, "mm"),
        "materials": COMMON["materials"],
        "mass_budget_fraction": (0.15, float, 0.0, 1.0, ""),
        "diameter_mm_min": COMMON["diameter_mm_min"],
        "diameter_mm_max": COMMON["diameter_mm_max"],
        "packing_min": (0.5, float, 0.05, 0.99, ""),
        "min_fill_length_mm": (50.0, float, 1.0, 500.0, "mm"),
        "max_offset_mm": (-1.0, float, -1.0, 7.0, "mm"),  # -1: as far as the walls allow
        "objective": ("min_damping", str, None, None, ""),
        "modes": ([1, 2, 3, 4, 5], list, 1, 5, ""),
        "tau": COMMON["tau"],
        "band_hz": ([250.0, 5000.0], list, 0.0, 6400.0, "Hz"),
        "method": COMMON["method"],
        "steps": (30, int, 1, 10000, ""),
        **{k: COMMON[k] for k in ("starts", "seed", "learning_rate", "start_scale", "checkpoint_every",
                                  "shear_nodes", "time_domain", "closure", "force_rms_n")},
        "match_paper_mass": (True, bool, None, None, ""),
        "structure_file": ("", str, None, None, ""),  # your own beam (pdjax.tasks.structure_file); "": the paper's
    }
    #: The paper's tested beam configurations (Table 4): particle sizes (mm) × packing ratios,
    #: every hole filled over its full length, holes at lateral −12.5, 0, 12.5 mm on the mid-plane.
    PAPER_SIZES_MM, PAPER_PACKINGS = paper.DIAMETERS_MM, paper.PACKINGS
    route = "calibrated linearised model (pdjax.model.linear, calibration.SETTINGS); check: frf_damping"

    def check(self, config, where):
        # the beam's configuration keeps no ``structure`` key (its hash predates the key), nor an
        # empty ``structure_file``
        config.pop("structure")
        if not config["structure_file"]:
            config.pop("structure_file")
        _level(config, where)
        if config["diameter_mm_max"] > config["hole_diameter_mm"] / 5.0:
            raise PdjaxInputError(f"{where}: key 'diameter_mm_max' = {config['diameter_mm_max']!r} is outside the "
                             f"allowed range (0, {config['hole_diameter_mm'] / 5.0:g}] mm (a fifth of the hole "
                             "diameter)")

    def space(self, config, progress):
        from pdjax.tasks.design import beam_space

        host = setup = None
        if config.get("structure_file"):  # a beam of your own: its geometry, material, boundary, holes
            host, setup = _own_structure(config["structure_file"], "beam")
            progress(f"your beam from {config['structure_file']}: {len(host.holes())} holes; the study's holes and "
                     "hole_diameter_mm come from it")
        return beam_space(holes=config["holes"], hole_diameter=config["hole_diameter_mm"] * 1e-3,
                          mass_budget_fraction=config["mass_budget_fraction"],
                          diameter_range=(config["diameter_mm_min"] * 1e-3, config["diameter_mm_max"] * 1e-3),
                          packing_min=config["packing_min"], min_fill_length=config["min_fill_length_mm"] * 1e-3,
                          max_offset=None if config["max_offset_mm"] < 0 else config["max_offset_mm"] * 1e-3,
                          shear_nodes=config["shear_nodes"], closure=config["closure"],
                          force_rms=_level(config, "config"), host=host, setup=setup)

    def band(self, config, space):
        return tuple(config["band_hz"])

    def point(self, config):
        return 0

    def damping(self, space, physical, material, out):
        return {"zeta_linear": np.asarray(out.zeta).tolist(),
                "frequency_hz_linear": np.asarray(out.frequency_hz).tolist()}

    def references(self, space, summary, config, sign, progress):
        """The paper's nine configurations; the best within the budget, whose mass becomes
        the budget with ``match_paper_mass`` (equal or lower mass). **Returns** ``(refs, space)``."""
        paper = []
        for d_mm in self.PAPER_SIZES_MM:
            for packing in self.PAPER_PACKINGS:
                s = summary(space.paper_physical(d_mm, packing), "tungsten_carbide")
                s.update(diameter_mm=d_mm, packing=packing, within_budget=s["particle_mass_kg"] <= space.mass_budget)
                paper.append(s)
        eligible = [p for p in paper if p["within_budget"]]
        if not eligible:
            raise PdjaxInputError(f"no configuration of the paper is within the mass budget {space.mass_budget:g} kg "
                             "(raise mass_budget_fraction)")
        best = min(eligible, key=lambda s: sign * s["objective"])
        progress(f"paper's best within the budget: {best['diameter_mm']} mm, Theta {best['packing']}, "
                 f"objective {best['objective']:.6g}, mass {best['particle_mass_kg']:.4f} kg")
        refs = {"all": paper, "best": best, "budget_from_fraction": space.mass_budget}
        if config["match_paper_mass"]:
            space = dataclasses.replace(space, mass_budget=min(space.mass_budget, best["particle_mass_kg"]))
            progress(f"mass budget set to the paper's best configuration's mass: {space.mass_budget:.6g} kg")
        return refs, space

    def optimum(self, run):
        return {k: v for k, v in run.items() if k not in ("start", "history")}

    def checked(self, refs):
        return [refs["best"]]

    def improvement(self, refs, factor):
        return factor(refs["best"])

    def objective_record(self, config, space, sense):
        return {"name": config["objective"], "sense": sense, "modes": config["modes"], "tau": config["tau"],
                "band_hz": config["band_hz"]}

    def problem_record(self, space, refs):
        return {"mass_budget_kg": space.mass_budget, "mass_budget_from_fraction_kg": refs["budget_from_fraction"],
                "structure_mass_kg": space.structure_mass,
                "diameter_range_m": list(space.diameter_range), "packing_min": space.packing_min,
                "min_fill_length_m": space.min_fill_length, "max_offset_m": space.max_offset,
                "hole_diameter_m": space.hole_diameter, "holes": space.holes,
                "closure": space.closure_name, "force_rms_n": space.force_rms}

    write_csv = staticmethod(_beam_csv)
    plots = staticmethod(_beam_plots)
    describe = staticmethod(_beam_describe)

    def record(self, head, refs, improvement, improvement_td, tail):
        return {**head, "paper_best": refs["best"], "improvement_factor": improvement,
                "improvement_factor_time_domain": improvement_td,
                "paper_configurations": [{k: v for k, v in p.items() if k not in ("constraints", "physical")}
                                         for p in refs["all"]], **tail}


class PlateStudy:
    """The plate's study: keys (``DEFAULTS``), space, references (the paper's arrangements 1
    "full" and 2 "partial", WC 0.5 mm, Θ = 1), record fields and outputs."""

    name = "plate"
    DEFAULTS = {
        "materials": COMMON["materials"],
        "mass_budget_g": (-1.0, float, -1.0, 5000.0, "g"),  # -1: the paper's arrangement 2 (401.6 g)
        "diameter_mm_min": COMMON["diameter_mm_min"],
        "diameter_mm_max": COMMON["diameter_mm_max"],
        "packing_min": (0.5, float, 0.05, 1.0, ""),
        "min_fill_length_mm": (0.0, float, 0.0, 299.0, "mm"),
        "objective": ("rms_accelerance", str, None, None, ""),
        "modes": ([2, 3, 4], list, 1, 5, ""),
        "tau": COMMON["tau"],
        "band_hz": ([], list, 0.0, 6400.0, "Hz"),  # []: modes 2-8 (from mode 2's band to the lines' top)
        "point": (2, int, 1, 4, ""),
        "method": COMMON["method"],
        "steps": (80, int, 1, 10000, ""),
        **{k: COMMON[k] for k in ("starts", "seed", "learning_rate", "start_scale", "checkpoint_every")},
        "basis_size": (12, int, 6, 14, ""),
        "num_modes": (12, int, 8, 40, ""),
        "spheres_per_hole": (5, int, 1, 20, ""),
        "shear_nodes": COMMON["shear_nodes"],
        "resolution_hz": (1.0, float, 0.25, 5.0, "Hz"),
        "time_domain": COMMON["time_domain"],
        "closure": COMMON["closure"],
        "force_rms_n": COMMON["force_rms_n"],
        "structure_file": ("", str, None, None, ""),  # your own plate (pdjax.tasks.structure_file); "": the paper's
    }
    ARRANGEMENT_NAMES = {"full": "arrangement 1 (full)", "partial": "arrangement 2 (partial)"}
    #: A plate of your own: its one reference, every hole filled.
    OWN_NAME = "every hole filled"
    route = "calibrated linearised model on the traceable plate system (pdjax.tasks.design.plate)"

    def check(self, config, where):
        if not config["structure_file"]:  # (the paper's plate: the hash predates the key)
            config.pop("structure_file")
        _level(config, where)
        budget = config["mass_budget_g"]
        if budget != -1.0 and budget <= 0.0:
            raise PdjaxInputError(f"{where}: key 'mass_budget_g' = {budget!r} is outside the allowed range (0, 5000] g "
                             "(or -1: the paper's arrangement 2)")

    def space(self, config, progress):
        from pdjax.tasks.design import plate_space

        host = setup = None
        if config.get("structure_file"):  # a plate of your own: its plan, material, edges, holes
            host, setup = _own_structure(config["structure_file"], "plate")
            progress(f"your plate from {config['structure_file']}: {len(host.holes())} holes")
        progress("plate problem: modes of the empty drilled plate, bands from the full arrangement ...")
        budget = None if config["mass_budget_g"] == -1.0 else config["mass_budget_g"] * 1e-3
        return plate_space(host=host, setup=setup, basis_size=config["basis_size"], num_modes=config["num_modes"],
                           spheres_per_hole=config["spheres_per_hole"], shear_nodes=config["shear_nodes"],
                           resolution_hz=config["resolution_hz"], measurement=config["point"] - 1,
                           diameter_range=(config["diameter_mm_min"] * 1e-3, config["diameter_mm_max"] * 1e-3),
                           packing_min=config["packing_min"], min_fill_length=config["min_fill_length_mm"] * 1e-3,
                           mass_budget=budget, closure=config["closure"], force_rms=_level(config, "config"))

    def band(self, config, space):
        """The accelerance objectives' band, Hz: ``band_hz``, or modes 2–8 (mode 2's band's
        lower edge to the lines' top, past the empty plate's mode 8)."""
        if config["band_hz"]:
            return tuple(float(x) for x in config["band_hz"])
        return float(space.bands[0][1]), float(space.freqs[-1])

    def point(self, config):
        return config["point"] - 1

    def damping(self, space, physical, material, out):
        f8, z8 = space.report_damping(physical, material, out.accelerance)
        return {"zeta": _finite(z8), "frequency_hz": [float(x) for x in f8],
                "zeta_traced_modes_1_5": _finite(out.zeta)}

    def references(self, space, summary, config, sign, progress):
        from pdjax.tasks.design import PAPER_DIAMETER, PAPER_PACKING

        paper = {}
        own = bool(space.setup_points)
        for arrangement in ("full",) if own else ("full", "partial"):
            s = summary(space.paper_physical(arrangement), "tungsten_carbide")
            s.update(arrangement=arrangement, name=self.OWN_NAME if own else self.ARRANGEMENT_NAMES[arrangement],
                     diameter_mm=PAPER_DIAMETER * 1e3, packing=PAPER_PACKING,
                     within_budget=s["particle_mass_kg"] <= space.mass_budget)
            paper[arrangement] = s
            progress(f"{'your plate' if own else 'paper'}'s {s['name']}: objective {s['objective']:.6g}, mass "
                     f"{s['particle_mass_kg'] * 1e3:.1f} g")
        progress(f"mass budget {space.mass_budget * 1e3:.2f} g")
        return paper, space

    def optimum(self, run):
        return run

    def checked(self, refs):
        return list(refs.values())

    def improvement(self, refs, factor):
        return {k: factor(p) for k, p in refs.items()}

    def objective_record(self, config, space, sense):
        band = self.band(config, space) if "accelerance" in config["objective"] else None
        return {"name": config["objective"], "sense": sense, "modes": config["modes"], "tau": config["tau"],
                "band_hz": list(band) if band else None, "point": config["point"]}

    def problem_record(self, space, refs):
        return {"mass_budget_kg": space.mass_budget, "structure_mass_kg": space.structure_mass,
                "diameter_range_m": list(space.diameter_range), "packing_min": space.packing_min,
                "min_fill_length_m": space.min_fill_length, "hole_diameter_m": space.hole_diameter,
                "hole_length_m": space.length, "laterals_m": list(space.laterals), "x_holes": space.holes_per_direction,
                "hole_lengths_m": list(space.hole_lengths),
                "bands_hz": [list(space.bands[0]), list(space.bands[1])],
                "lines_hz": [float(space.freqs[0]), float(space.freqs[-1]), space.resolution_hz],
                "spheres_per_hole": space.spheres_per_hole, "num_modes": space.num_modes,
                "basis_size": space.basis_size, "closure": space.closure_name,
                "force_rms_n": space.force_rms}

    write_csv = staticmethod(_plate_csv)
    plots = staticmethod(_plate_plots)
    describe = staticmethod(_plate_describe)

    def record(self, head, refs, improvement, improvement_td, tail):
        return {**head, "paper_arrangements": refs, "improvement_factor": improvement,
                "improvement_factor_time_domain": improvement_td, **tail}


#: The design study of each structure (the one place the runner asks which one it is).
STUDIES = {"beam": BeamStudy(), "plate": PlateStudy()}


def structure_of(config_path=None, overrides=None):
    """The ``structure`` key of a study configuration ("beam" when absent)."""
    table = io.read_toml(config_path) if config_path is not None else {}
    table.update(overrides or {})
    return table.get("structure", "beam")


def load_config(path=None, overrides=None):
    """The study of the configuration's structure and its configuration: the structure's
    ``DEFAULTS`` updated by the TOML file at ``path`` and ``overrides``, every value checked.
    **Returns** ``(study, config)``. **Raises** ``ValueError``: one line naming the file, the
    key, the value, the allowed range and the unit."""
    structure = structure_of(path, overrides)
    if not isinstance(structure, str):
        from pdjax._validate import PdjaxInputError

        raise PdjaxInputError(f"config {path}: key 'structure' must be 'beam' or 'plate': a design study does not "
                              "take a [structure] table; name your beam's or plate's file with "
                              "structure_file = \"FILE.toml\"")
    study = STUDIES.get(structure, STUDIES["beam"])
    defaults = {"structure": (study.name, str, None, None, ""), **study.DEFAULTS}
    config, where = read_config(path, overrides, defaults, {**CHOICES, "structure": tuple(STUDIES)})
    if config.get("structure_file") and path is not None:  # relative to the study's own file
        config["structure_file"] = os.path.join(os.path.dirname(os.path.abspath(path)), config["structure_file"])
    study.check(config, where)
    return study, config


def run_study(out_dir, config_path=None, resume=False, overrides=None, progress=print, stop_after=None):
    """Run the configured study (beam or plate) and write its outputs to ``out_dir``.
    **Returns** the result dict (``None`` when ``stop_after`` interrupted it)."""
    import equinox as eqx

    from pdjax.tasks import design

    clock = time.time()
    study, config = load_config(config_path, overrides)
    space = study.space(config, progress)
    objective = make_objective(config, study.band(config, space), study.point(config))
    value_fn, sense = objective
    sign = -1.0 if sense == "max" else 1.0
    # (the model does not depend on the budget, so one compiled evaluation serves every budget)
    evaluate = eqx.filter_jit(lambda p, m, _space=space: _space.evaluate_physical(p, m))

    def summary(physical, name):
        material = design.as_material(name)
        out = evaluate(physical, material)
        return {"material": name, "physical": physical.as_dict(), "objective": float(value_fn(out)),
                "particle_mass_kg": float(out.particle_mass),
                "mass_fraction": float(out.particle_mass) / space.structure_mass,
                **study.damping(space, physical, material, out),
                "constraints": space.constraints(physical, material)}

    refs, space = study.references(space, summary, config, sign, progress)
    optimised = run_starts(out_dir, space, objective, config, resume, progress, stop_after, summary)
    if optimised is None:
        return None
    runs, _ = optimised
    t_opt = time.time() - clock
    best = study.optimum(min(runs, key=lambda s: sign * s["objective"] if math.isfinite(s["objective"]) else math.inf))
    progress(f"optimum: {best['material']}, objective {best['objective']:.6g}, "
             f"mass {best['particle_mass_kg'] * 1e3:.2f} g")

    def factor(key):
        return lambda p: (best[key] / p[key]) ** (-sign)

    improvement = study.improvement(refs, factor("objective"))
    improvement_td = None
    if config["time_domain"]:  # the optimiser's linearised route, checked by the simulated test
        for s in (best, *study.checked(refs)):
            progress(f"time-domain check of {s.get('name', 'the optimum')} (simulated test, frf_damping) ...")
            physical = space.physical_class.from_dict(s["physical"])
            z, f, v, _ = time_domain(space, physical, design.as_material(s["material"]), value_fn)
            s.update(zeta_time_domain=z, frequency_hz_time_domain=f, objective_time_domain=v)
        improvement_td = study.improvement(refs, factor("objective_time_domain"))
    head = {
        **io.provenance(config),
        **({} if study.name == "beam" else {"structure": study.name}),
        "objective": study.objective_record(config, space, sense),
        "route": f"{study.route}; closure: {space.closure_name} at {space.force_rms:g} N RMS",
        "problem": study.problem_record(space, refs),
        "optimum": best,
        "all_constraints_satisfied": all(c["satisfied"] for c in best["constraints"]),
    }
    tail = {"runs": [{k: v for k, v in r.items() if k != "constraints"} for r in runs],
            "seconds": {"optimisation": t_opt, "total": time.time() - clock}}
    record = study.record(head, refs, improvement, improvement_td, tail)
    return write_outputs(out_dir, record, space, study, clock, progress)


def run_starts(out_dir, space, objective, config, resume, progress, stop_after, summary):
    """``design.run`` over ``space`` under the study's ``config``, checkpointing to
    ``out_dir``/checkpoint.eqx (a stale one is removed unless ``resume``). **Returns**
    ``(runs, result)``: each run's ``summary(physical, material_name)`` with its start and
    history, and ``design.run``'s result; ``None`` when ``stop_after`` interrupted it."""
    from pdjax.tasks import design

    os.makedirs(out_dir, exist_ok=True)
    checkpoint = os.path.join(out_dir, "checkpoint.eqx")
    if not resume and os.path.exists(checkpoint):
        os.remove(checkpoint)
    result = design.run(space, objective, materials=tuple(config["materials"]), method=config["method"],
                        steps=config["steps"], num_starts=config["starts"], seed=config["seed"],
                        learning_rate=config["learning_rate"], start_scale=config["start_scale"],
                        checkpoint=checkpoint, checkpoint_every=config["checkpoint_every"], resume=resume,
                        config=config, progress=progress, stop_after=stop_after)
    if result is None:
        return None
    runs = [{**summary(space.to_physical(r["design"], design.as_material(r["material"])), r["material"]),
             "start": r["start"], "history": r["history"]} for r in result["runs"]]
    return runs, result


def write_outputs(out_dir, record, space, study, clock, progress):
    """Write a study's ``result.json``, ``result.csv`` and figures, the JSON again with the
    total time since ``clock``. **Returns** ``record``."""
    io.write_json(os.path.join(out_dir, "result.json"), record)
    study.write_csv(os.path.join(out_dir, "result.csv"), record)
    io.write_provenance(out_dir, record["config"])
    study.plots(out_dir, record, space)
    record["seconds"]["total"] = time.time() - clock
    io.write_json(os.path.join(out_dir, "result.json"), record)
    progress(f"wrote result.json, result.csv, {io.PROVENANCE}, convergence.png, design.png to {out_dir} "
             f"({record['seconds']['total']:.0f} s)")
    return record


#: ``result.csv``'s columns: a tidy long table, one type per column (``value``, ``bound``,
#: ``margin`` numbers in ``unit``; ``satisfied`` 1 or 0 for a constraint; ``text`` what is not a number).
RESULT_COLUMNS = ("section", "name", "value", "bound", "margin", "unit", "satisfied", "text")


class _Rows:
    """A csv writer of ``RESULT_COLUMNS`` rows, the trailing empty cells of a short row added."""

    def __init__(self, writer):
        self.writer = writer

    def writerow(self, row):
        self.writer.writerow(list(row) + [""] * (len(RESULT_COLUMNS) - len(row)))


def _zeta_row(w, section, name, zeta):
    """A damping ratio's row: the value, or an empty value and "unresolved" in ``text``."""
    missing = zeta is None
    w.writerow([section, name, "" if missing else f"{zeta:.6g}", "", "", "", "", "unresolved" if missing else ""])


def result_csv(record):
    """A study's ``result.csv`` begun (a bare ``pandas.read_csv`` reads it; the provenance is
    in ``io.PROVENANCE`` beside it): **returns** ``(buffer, writer)`` after the header and the
    optimum's material row."""
    import csv
    import io as _io

    buf = _io.StringIO()
    w = _Rows(csv.writer(buf))
    w.writerow(RESULT_COLUMNS)
    w.writerow(["design", "material", "", "", "", "", "", record["optimum"]["material"]])
    return buf, w


def budget_rows(w, record):
    """The optimum's particle mass against the budget and one row per constraint."""
    best, budget = record["optimum"], record["problem"]["mass_budget_kg"]
    w.writerow(["mass", "particle mass", f"{best['particle_mass_kg']:.10g}", f"{budget:.10g}",
                f"{budget - best['particle_mass_kg']:.6g}", "kg", ""])
    for c in best["constraints"]:
        w.writerow(["constraint", f"{c['name']} {c['kind']}", f"{c['value']:.10g}", f"{c['bound']:.10g}",
                    f"{c['margin']:.6g}", c["unit"], int(c["satisfied"])])


def convergence_figure(out_dir, record, title, references=()):
    """``convergence.png``: the loss of every run against iteration, with horizontal
    ``references`` ((value, colour, label), in loss units); the legend beside the axes."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.5, 4), layout="constrained")
    ax = fig.add_subplot()
    for r in record["runs"]:
        ax.plot(range(1, len(r["history"]) + 1), r["history"], lw=1, label=f"{r['material']} start {r['start'] + 1}")
    for value, colour, label in references:
        ax.axhline(value, ls="--", lw=0.8, color=colour, label=label)
    ax.set_xlabel("iteration")
    ax.set_ylabel("loss (" + ("−ln" if record["objective"]["sense"] == "max" else "ln") + " objective)")
    ax.set_title(title, fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    io.save_figure(fig, os.path.join(out_dir, "convergence.png"))


def describe(record):
    """A few lines summarising a result record (beam or plate)."""
    return STUDIES[record.get("structure", "beam")].describe(record)


__all__ = ["STUDIES", "BeamStudy", "PlateStudy", "describe", "load_config", "make_objective", "run_study",
           "structure_of", "time_domain"]
