"""The granular closure on both routes at the paper's test level (docs/MODEL.md §18): ζ of modes
1–5 of the paper's beam from the linearised route (Gaussian mixture of seated columns and a lifted
momentum sink, at its fixed point) and from the time-domain route (each bed element a mass on the
columns' contact, free to fly; H1 of a simulated periodic-random test), with each mechanism's share
of the dissipated power on both, for the three configurations of the routes' agreement requirement.

Run: ``python validation/routes_at_10n.py [--force-rms N] [--averages K]`` (about 3 minutes).
"""

import argparse

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)  # pdjax computes in float64: before importing its modules

from pdjax import paper  # noqa: E402
from pdjax.bed.closure import load_granular  # noqa: E402
from pdjax.bed.material import TUNGSTEN_CARBIDE  # noqa: E402
from pdjax.bed.packing import ParticleBed  # noqa: E402
from pdjax.model.linear import linear_response  # noqa: E402
from pdjax.model.response import frf_damping, linear_damping  # noqa: E402
from pdjax.paper.specimens import paper_beam  # noqa: E402
from pdjax.tasks.calibration import beam_bands  # noqa: E402
from pdjax.tasks.closure_fit import SETTINGS, TEST_LEVEL_N, host_damping, system  # noqa: E402

CONFIGURATIONS = ((0.1, 1.0), (0.5, 0.5), (0.5, 1.0))


def compare(diameter_mm, packing, force_rms, averages):
    beam = paper_beam()
    bands = beam_bands(beam)
    sys = system(load_granular(), beam, ParticleBed(TUNGSTEN_CARBIDE, diameter_mm * 1e-3, packing),
                 zeta=host_damping())
    linear = linear_damping(sys, bands=bands, resolution_hz=SETTINGS["resolution_hz"], force_rms=force_rms,
                            iterations=SETTINGS["iterations"], band_hz=SETTINGS["band_hz"])
    _, power = linear_response(sys, linear.freqs, force_rms, SETTINGS["band_hz"], SETTINGS["iterations"])
    frf = frf_damping(sys, force_rms=force_rms, band_hz=SETTINGS["band_hz"], resolution_hz=2.0, averages=averages,
                      transient=0.3, bands=bands)
    r, start = frf.response, int(0.3 * 16384)
    td = {k: float(v[-1] - v[start]) for k, v in r.ledger.items() if k != "work"}
    share = lambda p: {k: float(v) / sum(float(x) for x in p.values()) for k, v in p.items()}  # noqa: E731
    return np.asarray(linear.zeta), np.asarray(frf.zeta), share(power), share(td)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--force-rms", type=float, default=TEST_LEVEL_N, help="random force RMS, N (default 10)")
    ap.add_argument("--averages", type=int, default=2, help="FRF averages of the time-domain route (default 2)")
    args = ap.parse_args()
    table = paper.table4("experiment")
    for d, p in CONFIGURATIONS:
        lin, td, pl, pt = compare(d, p, args.force_rms, args.averages)
        print(f"{d} mm, Θ = {p}, {args.force_rms:g} N RMS            modes 1-5")
        print("  measured      " + " ".join(f"{z:8.5f}" for z in table[(d, p)]))
        print("  linear        " + " ".join(f"{z:8.5f}" for z in lin))
        print("  time domain   " + " ".join(f"{z:8.5f}" for z in td))
        print("  time/linear   " + " ".join(f"{z:8.2f}" for z in td / lin))
        print("  power shares  linear " + ", ".join(f"{k} {100 * v:.1f}%" for k, v in pl.items())
              + " | time domain " + ", ".join(f"{k} {100 * v:.1f}%" for k, v in pt.items()))


if __name__ == "__main__":
    main()
