"""Regime map and magnitude audit of the granular closure at the paper's test level
(docs/MODEL.md §18): for WC beds in the paper's beam at 10 N RMS,

* Γ_rms, the RMS wall acceleration in g, along the beam (at the bed elements) from each mode
  alone and from all together, the seated bed's own RMS acceleration (which decides lift-off)
  and the lifted fraction χ;
* each mechanism's share of the dissipated power (structural, inter-layer shear, bed).

Run: ``python validation/regime_map.py [--force-rms N]`` (about a minute).
"""

import argparse
import math

import jax
import jax.numpy as jnp
import numpy as np

jax.config.update("jax_enable_x64", True)  # pdjax computes in float64: before importing its modules

from pdjax.bed.closure import load_granular  # noqa: E402
from pdjax.bed.material import TUNGSTEN_CARBIDE  # noqa: E402
from pdjax.bed.packing import ParticleBed  # noqa: E402
from pdjax.bed.pressure import GRAVITY  # noqa: E402
from pdjax.model.linear import linear_response, modal_response, statistics_lines  # noqa: E402
from pdjax.paper.specimens import paper_beam  # noqa: E402
from pdjax.tasks.closure_fit import SETTINGS, TEST_LEVEL_N, host_damping, system  # noqa: E402


def regime(diameter_mm, packing, force_rms):
    beam = paper_beam()
    sys = system(load_granular(), beam, ParticleBed(TUNGSTEN_CARBIDE, diameter_mm * 1e-3, packing),
                 zeta=host_damping())
    w = statistics_lines(2 * math.pi * jnp.arange(0.5, 6400.0, 1.0), SETTINGS["band_hz"])
    freqs = w / (2 * math.pi)
    _, xq, (_, lifted, _, sigma_bed, sigma_wall, _), psd = modal_response(sys, freqs, force_rms, SETTINGS["band_hz"],
                                                                         SETTINGS["iterations"])
    r = sys.rigid_modes
    per_mode = []
    for k in range(sys.num_modes):
        u = xq[:, k:k + 1] * sys.phi_spheres[k][None]
        per_mode.append(np.sqrt(psd * 1.0 * np.sum(np.asarray(w[:, None] ** 4 * jnp.abs(u) ** 2), axis=0)) / GRAVITY)
    _, power = linear_response(sys, freqs, force_rms, SETTINGS["band_hz"], SETTINGS["iterations"])
    total = sum(float(v) for v in power.values())
    return {"labels": ["rigid " + str(k + 1) for k in range(r)] + [f"mode {k + 1}" for k in range(sys.num_modes - r)],
            "per_mode": per_mode, "total": np.asarray(sigma_wall) / GRAVITY, "bed": np.asarray(sigma_bed) / GRAVITY,
            "lifted": np.asarray(lifted),
            "shares": {k: float(v) / total for k, v in power.items()}, "holes": len(beam.holes())}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--force-rms", type=float, default=TEST_LEVEL_N)
    args = parser.parse_args()
    for key in ((0.1, 1.0), (0.5, 0.5), (0.5, 1.0)):
        out = regime(*key, args.force_rms)
        n = len(out["total"]) // out["holes"]  # elements of the first hole, along the beam
        print(f"\n{key[0]} mm, Θ = {key[1]}, {args.force_rms:g} N RMS: Γ_rms (g) at the first hole's "
              f"{n} elements along the beam")
        for label, g in zip(out["labels"], out["per_mode"]):
            print(f"  {label:>8}: " + " ".join(f"{x:6.2f}" for x in g[:n]))
        print(f"  {'all':>8}: " + " ".join(f"{x:6.2f}" for x in out["total"][:n]))
        print(f"  {'bed':>8}: " + " ".join(f"{x:6.2f}" for x in out["bed"][:n]) + "  (seated bed's own, sets χ)")
        print(f"  {'χ':>8}: " + " ".join(f"{x:6.3f}" for x in out["lifted"][:n]))
        print("  power shares: " + ", ".join(f"{k} {v:.1%}" for k, v in out["shares"].items()))


if __name__ == "__main__":
    main()
