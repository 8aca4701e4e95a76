# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Plate layouts: which holes are filled, and over what length
#
# The paper's plate (300 × 300 × 13 mm steel, four 6 mm holes each way, WC 0.5 mm at
# Θ = 100 %) under the calibrated linearised model: the damping of the first eight elastic
# modes for the full arrangement and for the partial layout (three holes each way around
# the excitation point) filled over a growing fraction of their length, with the paper's
# two arrangements marked. `PDJAX_NOTEBOOK_SMALL=1`: fewer fractions, a smaller Ritz basis.

# %%
import os

import jax
import matplotlib.pyplot as plt
import numpy as np

jax.config.update("jax_enable_x64", True)  # pdjax computes in float64: before importing its modules

from pdjax import io  # noqa: E402
from pdjax.bed.material import TUNGSTEN_CARBIDE  # noqa: E402
from pdjax.bed.packing import ParticleBed  # noqa: E402
from pdjax.model.bands import search_bands  # noqa: E402
from pdjax.model.response import damping  # noqa: E402
from pdjax.paper import POINT_2  # noqa: E402
from pdjax.paper import arrangement_system as plate_system  # noqa: E402
from pdjax.paper.specimens import paper_plate  # noqa: E402

SMALL = os.environ.get("PDJAX_NOTEBOOK_SMALL") == "1"
OUT = os.path.join("out", "notebooks")
MODES = 8
plate = paper_plate(basis_size=8 if SMALL else 12)
bed = ParticleBed(TUNGSTEN_CARBIDE, 0.5e-3, 1.0)
fractions = (0.8, 1.0) if SMALL else (0.2, 0.4, 0.6, 0.8, 1.0)

# %% [markdown]
# Full arrangement (the paper's arrangement 1) and the partial layout at each fill fraction
# (0.8 is the paper's arrangement 2: it holds the measured 402 g; the printed 3/5 holds 302 g).

# %%
layouts = {"full": plate_system(plate, bed, "full", num_modes=10)}
for fr in fractions:
    layouts[f"partial {fr:.1f}"] = plate_system(plate, bed, "partial", num_modes=10, partial_fraction=fr)
results = {}
for name, sys in layouts.items():
    f, z = damping(sys, "linear", MODES, POINT_2, search_bands(sys, MODES, "resonances"))
    results[name] = (float(sys.particle_mass), np.asarray(f), np.asarray(z))
    print(f"{name:>12}: {results[name][0] * 1e3:6.1f} g  zeta " + " ".join(f"{x:.4f}" for x in results[name][2]))

# %% [markdown]
# Damping per mode against particle mass: does a smaller, well-placed fill give nearly the
# damping of the full one (the paper's second observation)?

# %%
fig, axes = plt.subplots(1, 2, figsize=(11, 4))
modes = np.arange(1, MODES + 1)
for name, (mass, _f, z) in results.items():
    style = {"lw": 2.0} if name in ("full", "partial 0.8") else {"lw": 0.8, "alpha": 0.7}
    axes[0].semilogy(modes, z, "o-", label=f"{name} ({mass * 1e3:.0f} g)", **style)
axes[0].set(xlabel="elastic mode", ylabel="ζ at point #2", title="Modal damping by layout")
axes[0].legend(fontsize=7)
def high(z):
    """Mean log10 ζ of the modes above 1.5 kHz that have a resolved peak (NaN: merged hump)."""
    z = z[5:]
    return float(np.mean(np.log10(z[np.isfinite(z)]))) if np.any(np.isfinite(z)) else np.nan


partial = [(results[f"partial {fr:.1f}"][0], high(results[f"partial {fr:.1f}"][2])) for fr in fractions]
axes[1].plot([m * 1e3 for m, _ in partial], [v for _, v in partial], "s-", label="partial layout, by fill fraction")
full_mass, _, full_z = results["full"]
axes[1].plot([full_mass * 1e3], [high(full_z)], "k*", ms=12, label="full (arrangement 1)")
m2 = results["partial 0.8"][0]
axes[1].plot([m2 * 1e3], [high(results["partial 0.8"][2])], "ro", mfc="none", ms=12,
             label="arrangement 2 (402 g)")
axes[1].set(xlabel="particle mass (g)", ylabel="mean log10 ζ, modes 6-8", title="High-frequency damping vs mass")
axes[1].legend(fontsize=7)
fig.tight_layout()
io.save_figure(fig, os.path.join(OUT, "04_plate_layouts.png"))
assert all(np.all(np.isfinite(z[:5])) for _, _, z in results.values())
