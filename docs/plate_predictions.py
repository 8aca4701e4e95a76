"""Predictions for the paper's plate (docs/MODEL.md §11): masses, f and ζ of the first eight
elastic modes at points #2 and #4 for both arrangements (linearised route), and the FRF
with and without particles (out/plate/plate_frf.png). Run: python docs/plate_predictions.py"""

import os

import matplotlib

matplotlib.use("Agg")
import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

jax.config.update("jax_enable_x64", True)  # pdjax computes in float64: before importing its modules

from pdjax import io  # noqa: E402
from pdjax.bed.material import TUNGSTEN_CARBIDE  # noqa: E402
from pdjax.bed.packing import ParticleBed  # noqa: E402
from pdjax.model.bands import search_bands  # noqa: E402
from pdjax.model.linear import linear_frf  # noqa: E402
from pdjax.model.response import damping  # noqa: E402
from pdjax.paper import POINT_2, POINT_4  # noqa: E402
from pdjax.paper import arrangement_system as plate_system  # noqa: E402
from pdjax.paper.specimens import paper_plate  # noqa: E402

plate = paper_plate(basis_size=12)
bed = ParticleBed(TUNGSTEN_CARBIDE, 0.5e-3, 1.0)
freqs = jnp.arange(300.0, 3200.0, 0.5)
frf = jax.jit(linear_frf)
curves = {}
for name in ("empty", "full", "partial"):
    sys = plate_system(plate, None if name == "empty" else bed, "full" if name == "empty" else name)
    print(f"{name}: particle mass {float(sys.particle_mass) * 1e3:.1f} g")
    for label, m in (("#2", POINT_2), ("#4", POINT_4)):
        f, z = damping(sys, "linear", 8, m, search_bands(sys, 8, "resonances"))
        print(f"  point {label}: f " + " ".join(f"{x:7.1f}" for x in np.asarray(f)))
        print(f"  point {label}: ζ " + " ".join(f"{x:7.4f}" for x in np.asarray(z)))
    curves[name] = np.asarray(frf(sys, freqs))
fig, axes = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
for ax, (label, m) in zip(axes, (("#2", POINT_2), ("#4", POINT_4))):
    for name, style in (("empty", "k-"), ("full", "C0-"), ("partial", "C1-")):
        ax.semilogy(freqs, np.abs(curves[name][m]), style, lw=0.8, label=name)
    ax.set_ylabel(f"|accelerance| at {label} (m/s²/N)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
axes[-1].set_xlabel("frequency (Hz)")
axes[0].set_title("Paper's plate, WC 0.5 mm, Θ = 1: calibrated linearised model")
io.save_figure(fig, os.path.join("out", "plate", "plate_frf.png"))
