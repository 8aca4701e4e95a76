"""Compare the reduced model (pdjax.tasks.segment) with the shipped DEM reference.

Usage (repository root): PYTHONPATH=. python validation/dem/compare.py [--figure PATH] [--mark-claims]
Prints a Markdown table (the one in docs/MODEL.md) and writes the figure (default
validation/dem/out/comparison.png, not committed), the beam-level estimate and the DEM
cost extrapolation; ``--mark-claims`` records in the data file where agreement is claimed.
"""

import json
import os
import sys

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)  # pdjax computes in float64: before importing its modules

from pdjax.bed.material import TUNGSTEN_CARBIDE  # noqa: E402
from pdjax.bed.packing import ParticleBed  # noqa: E402
from pdjax.tasks.segment import segment_dissipation  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
DATA = os.path.join(HERE, "..", "..", "pdjax", "data", "dem_segment.json")
BAND = 1.5  # agreement goal of issue 10


def dem_contact_modulus(modulus, poisson):
    """Particle–wall Hertz modulus of the DEM's (equal) materials, E/(2(1 − ν²)), Pa."""
    return modulus / (2.0 * (1.0 - poisson**2))


def model(point, packing=None, contact_modulus=None, restitution=None):
    """The reduced model at the DEM point's achieved Θ (or ``packing``); closure parameters
    left ``None`` are the beam's shipped calibration (docs/MODEL.md §13)."""
    bed = ParticleBed(TUNGSTEN_CARBIDE, point["diameter_mm"] * 1e-3, packing or point["theta"])
    return segment_dissipation(bed, point["frequency_hz"], point["gamma"], contact_modulus=contact_modulus,
                               restitution=restitution)


def baseline(point, data):
    """True for the campaign's standard contact parameters (not a sensitivity run)."""
    par = data["parameters"]
    return (point["modulus_pa"] == par["default_modulus_pa"] and point["friction"] == par["friction"]
            and point["restitution"] == par["restitution"])


def rows(data):
    nu = data["parameters"]["poisson"]
    out = []
    for p in data["points"]:
        full = model(p)
        nominal = model(p, packing=p["theta_nominal"])
        soft = model(p, contact_modulus=dem_contact_modulus(p["modulus_pa"], nu), restitution=p["restitution"])
        out.append({**p, "model": full["dissipation_per_cycle_per_m"], "model_nominal": nominal[
            "dissipation_per_cycle_per_m"], "model_dem_modulus": soft["dissipation_per_cycle_per_m"],
            "model_meff": full["effective_mass_per_m"]})
    return out


def table(rs):
    lines = [("| φ mm | Θ (achieved) | f Hz | Γ | E GPa, μ, e | DEM J/m (±se) | routes a/b | D/(m'gA) | "
              "DEM m_eff kg/m | model J/m | model/DEM | model, Θ nominal | model, DEM E* | model m_eff |"),
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in sorted(rs, key=lambda r: (r["diameter_mm"], -r["theta_nominal"], r["frequency_hz"], r["modulus_pa"],
                                       -r["friction"], r["restitution"], r["gamma"])):
        dem = r["dissipation_wall_force"]
        lines.append(
            f"| {r['diameter_mm']:g} | {r['theta_nominal']:g} ({r['theta']:.3f}) | {r['frequency_hz']:g} | "
            f"{r['gamma']:g} | {r['modulus_pa'] / 1e9:g}, {r['friction']:g}, {r['restitution']:g} | "
            f"{dem:.3g} ± {r['stderr_wall_force']:.2g} | "
            f"{dem / r['dissipation_momentum']:.4f} | {dem / (r['bed_mass_per_m'] * 9.81 * r['amplitude_m']):.1f} | "
            f"{r['effective_mass_per_m']:.3f} | {r['model']:.3g} | "
            f"{r['model'] / dem:.2f} | {r['model_nominal'] / dem:.2f} | {r['model_dem_modulus'] / dem:.2f} | "
            f"{r['model_meff']:.3f} |")
    return "\n".join(lines)


def beam_estimate(rs, data):
    """What the DEM's transverse dissipation would add to the paper's beam (modes 3 and 5).

    At the experiment's response level (``pdjax.tasks.audit``: 10 N RMS random force, measured ζ
    of the 0.5 mm, Θ = 1 beam) each point x of a hole moves across it with amplitude
    |A(x)| = |q_k φ_k(x)|; the DEM's dissipation per cycle per metre at that Γ(x) and the
    nearest DEM frequency (log-log interpolation in Γ, extrapolated below the smallest Γ
    with the slope of the two lowest points, ≈ 2: the DEM's loss ∝ A² below lift-off) is
    integrated over the three holes and turned into ζ_k = ΔE/(4π U_k), U_k = ω²q_k²/2.
    **Returns** rows (mode, f, tip Γ, ζ from DEM transverse, ζ shear (9'), ζ measured).
    """
    from pdjax import paper
    from pdjax.bed.packing import particle_mass
    from pdjax.bed.shear import fill_quadrature
    from pdjax.paper.specimens import paper_beam
    from pdjax.structures.beam import free_free_shapes
    from pdjax.tasks.audit import audit

    beam = paper_beam()
    zeta_exp = paper.table4("experiment")[(0.5, 1.0)]
    pbed = ParticleBed(TUNGSTEN_CARBIDE, 0.5e-3, 1.0)
    a = {k: np.asarray(v) for k, v in audit(beam, pbed, zeta_exp).items()}
    length = float(beam.length)
    out = []
    full = [r for r in rs if r["diameter_mm"] == 0.5 and r["theta_nominal"] == 1.0 and baseline(r, data)]
    for k in (2, 4):  # modes 3 and 5
        f = float(a["frequency_hz"][k])
        f_dem = min({r["frequency_hz"] for r in full}, key=lambda x: abs(np.log(x / f)))
        pts = sorted((r["gamma"], r["dissipation_wall_force"]) for r in full if r["frequency_hz"] == f_dem)
        g_dem, d_dem = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
        omega = 2 * np.pi * f
        mass = float(beam.mass_per_length) * length + sum(float(particle_mass(pbed, h)) for h in beam.section.holes)
        norm = 1.0 / np.sqrt(mass)  # as pdjax.tasks.audit: modes normalised with beam + particles
        energy = 0.0
        for h in beam.section.holes:
            x, w = (np.asarray(v) for v in fill_quadrature(h, 64))
            amp = np.abs(float(a["amplitude"][k]) * np.asarray(free_free_shapes(x, length, 5)[0][k]) * norm)
            gamma = omega**2 * amp / 9.81
            lg = np.log(np.maximum(gamma, 1e-12))
            d = np.exp(np.interp(lg, g_dem, d_dem))
            slope = (d_dem[1] - d_dem[0]) / (g_dem[1] - g_dem[0])  # ≈ 2: linear damping below lift-off
            d = np.where(lg < g_dem[0], np.exp(d_dem[0] + slope * (lg - g_dem[0])), d)
            energy += np.sum(w * d)
        strain = 0.5 * omega**2 * float(a["amplitude"][k]) ** 2
        out.append({"mode": k + 1, "frequency_hz": f, "dem_frequency_hz": f_dem,
                    "tip_gamma": float(a["tip_acceleration_g"][k]),
                    "zeta_dem_transverse": energy / (4 * np.pi * strain),
                    "zeta_shear": float(a["zeta_shear"][k]), "zeta_measured": zeta_exp[k]})
    return out


def beam_cost(rs, data):
    """Wall time to simulate the paper's beam (three 0.5 m, 6 mm holes, 0.5 mm WC, Θ = 1,
    ψ = 0.625 as pdjax assumes) by DEM for one second, extrapolated linearly in particle
    count from the 0.5 mm baseline runs (median wall s per simulated ms per particle), at
    the DEM's 5 GPa and at solid WC (600 GPa: time step ∝ E^(-1/2), 11x more steps).
    **Returns** a dict."""
    from pdjax.bed.packing import particle_mass
    from pdjax.paper.specimens import paper_beam

    base = [r for r in rs if r["diameter_mm"] == 0.5 and baseline(r, data)]
    per_particle = float(np.median([r["wall_s_per_ms"] / r["count"] for r in base]))
    beam = paper_beam()
    bed = ParticleBed(TUNGSTEN_CARBIDE, 0.5e-3, 1.0)
    mass = sum(float(particle_mass(bed, h)) for h in beam.section.holes)
    count = mass / (TUNGSTEN_CARBIDE.density * np.pi / 6 * 0.5e-3**3)
    seconds = per_particle * count * 1000.0
    stiff = seconds * np.sqrt(600e9 / data["parameters"]["default_modulus_pa"])
    return {"wall_s_per_ms_per_particle": per_particle, "beam_particles": count, "wall_s_5gpa": seconds,
            "wall_s_600gpa": stiff, "median_wall_s_per_ms_segment": float(np.median([r["wall_s_per_ms"]
                                                                                     for r in base])),
            "segment_particles": int(np.median([r["count"] for r in base]))}


def mark_claims(rs, data, path):
    """Write ``agreement_claimed`` into the data file: baseline points where the reduced model
    (defaults, DEM's achieved Θ) was within the band when the data were shipped."""
    ratio = {(r["diameter_mm"], r["theta_nominal"], r["frequency_hz"], r["gamma"], r["modulus_pa"], r["friction"],
              r["restitution"]): r["model"] / r["dissipation_wall_force"] for r in rs}
    for p in data["points"]:
        key = (p["diameter_mm"], p["theta_nominal"], p["frequency_hz"], p["gamma"], p["modulus_pa"], p["friction"],
               p["restitution"])
        p["model_over_dem_at_shipping"] = ratio[key]
        p["agreement_claimed"] = bool(baseline(p, data) and 1 / BAND <= ratio[key] <= BAND)
    data["agreement"] = ("agreement_claimed: baseline contact parameters and pdjax.tasks.segment (defaults, DEM's "
                         f"achieved Θ) within a factor {BAND:g} of the wall-force route when shipped; tests/tasks/test_segment.py "
                         "holds the model to it there")
    with open(path, "w") as f:
        json.dump(data, f, indent=1)
        f.write("\n")


def figure(rs, data, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from pdjax import io

    groups = sorted({(r["diameter_mm"], r["theta_nominal"]) for r in rs}, key=lambda k: (k[0], -k[1]))
    freqs = sorted({r["frequency_hz"] for r in rs})
    fig, axes = plt.subplots(1, len(freqs), figsize=(6 * len(freqs), 4.5), squeeze=False)
    gammas = np.geomspace(0.2, 40, 30)
    for ax, f in zip(axes[0], freqs):
        for i, (d, th) in enumerate(groups):
            pts = [r for r in rs if r["frequency_hz"] == f and r["diameter_mm"] == d and r["theta_nominal"] == th
                   and baseline(r, data)]
            if not pts:
                continue
            c = f"C{i}"
            g = [p["gamma"] for p in pts]
            ax.errorbar(g, [p["dissipation_wall_force"] for p in pts], yerr=[2 * p["stderr_wall_force"] for p in pts],
                        fmt="o", color=c, capsize=3, label=f"DEM {d:g} mm, Θ={pts[0]['theta']:.2f}")
            line = [model({**pts[0], "gamma": float(x)})["dissipation_per_cycle_per_m"] for x in gammas]
            ax.plot(gammas, line, "-", color=c, label=f"reduced model, Θ={pts[0]['theta']:.2f}")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("peak wall acceleration Γ (g)")
        ax.set_ylabel("dissipation per cycle per metre (J/m)")
        ax.set_title(f"f = {f:g} Hz (error bars ±2 s.e.)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    io.save_figure(fig, path)


if __name__ == "__main__":
    with open(DATA) as fh:
        data = json.load(fh)
    rs = rows(data)
    print(table(rs))
    path = sys.argv[sys.argv.index("--figure") + 1] if "--figure" in sys.argv else os.path.join(HERE, "out",
                                                                                                "comparison.png")
    figure(rs, data, path)
    if "--mark-claims" in sys.argv:
        mark_claims(rs, data, DATA)
    cost = beam_cost(rs, data)
    print(f"\nDEM cost: {cost['median_wall_s_per_ms_segment']:.2f} s per simulated ms for "
          f"{cost['segment_particles']} particles ({cost['wall_s_per_ms_per_particle'] * 1e3:.2f} ms per particle); "
          f"paper's beam {cost['beam_particles']:.3g} particles, 1 s: {cost['wall_s_5gpa'] / 3600:.0f} h at 5 GPa, "
          f"{cost['wall_s_600gpa'] / 3600:.0f} h at 600 GPa (one core)")
    print(f"\nfigure: {os.path.relpath(path)}")
    print("\n| mode | f Hz | DEM f Hz | tip Γ | ζ transverse (DEM) | ζ shear (9') | ζ measured |")
    print("|---|---|---|---|---|---|---|")
    for b in beam_estimate(rs, data):
        print(f"| {b['mode']} | {b['frequency_hz']:.0f} | {b['dem_frequency_hz']:g} | {b['tip_gamma']:.1f} | "
              f"{b['zeta_dem_transverse']:.4f} | {b['zeta_shear']:.5f} | {b['zeta_measured']:.4f} |")
