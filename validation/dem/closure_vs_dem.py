"""The granular closure's harmonic response against the DEM reference (docs/MODEL.md §18):
for every shipped point (``pdjax/data/dem_segment.json``: a hole segment whose wall moves as
A sin ωt at peak acceleration Γg), the energy dissipated per cycle and the in-phase effective
mass, DEM against the closure evaluated with the DEM's own contact physics — the particles'
modulus of the run (softness 1: Hertz–Mindlin effective-medium columns), smooth Hertz walls of
the same material (wall softness 1), no cohesion, the shipped micro-slip coefficient and κ:

* seated part, weight 1 − χ_h (χ_h = acos(1/Γ)/π, the fraction of the cycle with a < −g):
  energy −π m Im S(ω) (ωA)², in-phase mass m Re S(ω), S = M(ω)/m of ``granular.seated_mass``
  with the loss Q of ``seated_loss`` at the seated bed's RMS acceleration Γg|S|/√2;
* lifted part: the momentum sink 4κχ_h m g A (``granular.harmonic_lift_dissipation``), no
  in-phase mass.

Run: ``python validation/dem/closure_vs_dem.py [--runs]`` (seconds; ``--runs`` adds the
unshipped results in validation/dem/runs/).
"""

import argparse
import json
import os

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)  # pdjax computes in float64: before importing its modules

from pdjax.bed import granular  # noqa: E402
from pdjax.bed.closure import load_granular  # noqa: E402
from pdjax.bed.material import TUNGSTEN_CARBIDE, Material  # noqa: E402
from pdjax.bed.packing import ParticleBed  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
DATA = os.path.join(HERE, "..", "..", "pdjax", "data", "dem_segment.json")


def closure_response(point, micro_slip, radius=3e-3):
    """(energy per cycle J/m, in-phase mass kg/m, |S|) of the closure at a DEM ``point``
    (``granular.harmonic_response`` with the run's modulus, smooth walls of it, no cohesion)."""
    material = Material(TUNGSTEN_CARBIDE.density, point["modulus_pa"], 0.25, TUNGSTEN_CARBIDE.friction_diameters,
                        TUNGSTEN_CARBIDE.friction_coefficients)
    bed = ParticleBed(material, point["diameter_mm"] * 1e-3, point["theta"])
    energy, mass, ratio = granular.harmonic_response(bed, material, radius, point["bed_mass_per_m"], point["gamma"],
                                                     point["frequency_hz"], micro_slip=micro_slip)
    return float(energy), float(mass), abs(complex(ratio))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", action="store_true", help="add the results in validation/dem/runs/")
    args = ap.parse_args()
    points = json.load(open(DATA))["points"]
    if args.runs:  # a run in runs/ replaces the shipped point it redoes
        from run_dem import merged_with_runs

        points = merged_with_runs(points)
    eta = float(load_granular().micro_slip)
    base = [p for p in points if p.get("friction", 0.4) == 0.4 and p.get("restitution", 0.6) == 0.6]
    base.sort(key=lambda p: (p["modulus_pa"], p["diameter_mm"], p["theta_nominal"], p["frequency_hz"], p["gamma"]))
    print("E (GPa)  d (mm)  Θ    f (Hz)   Γ     energy model/DEM   in-phase mass / m: DEM  model   |S|")
    ratios = []
    for p in base:
        energy, mass, size = closure_response(p, eta)
        ratios.append(energy / p["dissipation_wall_force"])
        m = p["bed_mass_per_m"]
        print(f"{p['modulus_pa'] / 1e9:7.0f}  {p['diameter_mm']:6.1f}  {p['theta_nominal']:3.1f}  "
              f"{p['frequency_hz']:6.0f}  {p['gamma']:5.1f}  {ratios[-1]:10.2f}          "
              f"{p['effective_mass_per_m'] / m:7.3f}  {mass / m:6.3f}  {size:5.2f}")
    r = np.array(ratios)
    print(f"energy within x1.5 of the DEM on {np.mean((r > 1 / 1.5) & (r < 1.5)):.0%} of {r.size} points "
          f"(geometric mean model/DEM {np.exp(np.mean(np.log(r))):.2f})")


if __name__ == "__main__":
    main()
