"""Compare the reduced model (pdjax.segment) with the shipped DEM reference.

Usage (repository root): PYTHONPATH=. python validation/dem/compare.py [--figure PATH]
Prints a Markdown table (the one in docs/MODEL.md) and writes the figure (default
validation/dem/out/comparison.png, not committed).
"""

import json
import os
import sys

import numpy as np

import pdjax  # noqa: F401  (float64)
from pdjax.material import TUNGSTEN_CARBIDE
from pdjax.packing import ParticleBed
from pdjax.segment import segment_dissipation

HERE = os.path.dirname(os.path.abspath(__file__))
DATA = os.path.join(HERE, "..", "..", "pdjax", "data", "dem_segment.json")


def dem_contact_modulus(modulus, poisson):
    """Particle–wall Hertz modulus of the DEM's (equal) materials, E/(2(1 − ν²)), Pa."""
    return modulus / (2.0 * (1.0 - poisson**2))


def model(point, packing=None, contact_modulus=None):
    bed = ParticleBed(TUNGSTEN_CARBIDE, point["diameter_mm"] * 1e-3, packing or point["theta"])
    return segment_dissipation(bed, point["frequency_hz"], point["gamma"], contact_modulus=contact_modulus)


def rows(data):
    nu = data["parameters"]["poisson"]
    out = []
    for p in data["points"]:
        full = model(p)
        nominal = model(p, packing=p["theta_nominal"])
        soft = model(p, contact_modulus=dem_contact_modulus(p["modulus_pa"], nu))
        out.append({**p, "model": full["dissipation_per_cycle_per_m"], "model_nominal": nominal[
            "dissipation_per_cycle_per_m"], "model_dem_modulus": soft["dissipation_per_cycle_per_m"],
            "model_meff": full["effective_mass_per_m"]})
    return out


def table(rs):
    lines = ["| φ mm | Θ (achieved) | f Hz | Γ | E GPa | DEM J/m (±se) | routes a/b | DEM m_eff kg/m | model J/m | "
             "model/DEM | model, Θ nominal | model, DEM E* | model m_eff |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in sorted(rs, key=lambda r: (r["diameter_mm"], -r["theta_nominal"], r["frequency_hz"], r["modulus_pa"],
                                       r["gamma"])):
        dem = r["dissipation_wall_force"]
        lines.append(
            f"| {r['diameter_mm']:g} | {r['theta_nominal']:g} ({r['theta']:.3f}) | {r['frequency_hz']:g} | "
            f"{r['gamma']:g} | {r['modulus_pa'] / 1e9:g} | {dem:.3g} ± {r['stderr_wall_force']:.2g} | "
            f"{dem / r['dissipation_momentum']:.3f} | {r['effective_mass_per_m']:.3f} | {r['model']:.3g} | "
            f"{r['model'] / dem:.2f} | {r['model_nominal'] / dem:.2f} | {r['model_dem_modulus'] / dem:.2f} | "
            f"{r['model_meff']:.3f} |")
    return "\n".join(lines)


def figure(rs, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from pdjax import io

    groups = sorted({(r["diameter_mm"], r["theta_nominal"]) for r in rs}, key=lambda k: (k[0], -k[1]))
    freqs = sorted({r["frequency_hz"] for r in rs})
    fig, axes = plt.subplots(1, len(freqs), figsize=(6 * len(freqs), 4.5), squeeze=False)
    gammas = np.geomspace(0.5, 40, 25)
    for ax, f in zip(axes[0], freqs):
        for i, (d, th) in enumerate(groups):
            pts = [r for r in rs if r["frequency_hz"] == f and r["diameter_mm"] == d and r["theta_nominal"] == th
                   and r["modulus_pa"] == min(x["modulus_pa"] for x in rs)]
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
    figure(rs, path)
    print(f"\nfigure: {os.path.relpath(path)}")
