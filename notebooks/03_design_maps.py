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
# # Design maps: particle size × packing, and hole offset
#
# Each mode's calibrated damping over a grid of particle diameters and packing ratios from
# batched (`vmap`) evaluations of the linearised model, the damping against the holes'
# offset from the neutral axis, and — if the design-optimisation study has been run
# (`pdjax optimise --out out/optimise`) — where its optimum sits. `PDJAX_NOTEBOOK_SMALL=1`
# uses a coarse grid.

# %%
import json
import os

import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

jax.config.update("jax_enable_x64", True)  # pdjax computes in float64: before importing its modules

from pdjax import io, paper  # noqa: E402
from pdjax.bed.material import TUNGSTEN_CARBIDE  # noqa: E402
from pdjax.bed.packing import ParticleBed  # noqa: E402
from pdjax.model.response import linear_damping  # noqa: E402
from pdjax.paper.specimens import paper_beam  # noqa: E402
from pdjax.tasks import calibration  # noqa: E402

SMALL = os.environ.get("PDJAX_NOTEBOOK_SMALL") == "1"
OUT = os.path.join("out", "notebooks")
closure = calibration.load()
beam = paper_beam()
bands = calibration.beam_bands(beam)

# %% [markdown]
# The whole grid in one jitted, vmapped evaluation (`pdjax.tasks.scale.evaluate` chunks and shards
# larger batches).

# %%
diameters = np.linspace(0.1, 0.5, 3 if SMALL else 9)
packings = np.linspace(0.4, 1.0, 3 if SMALL else 7)
d_grid, p_grid = (a.ravel() for a in np.meshgrid(diameters, packings, indexing="ij"))
batched = jax.jit(lambda d, p: calibration.predict_arrays(closure, d, p, beam, bands))
zeta = np.asarray(batched(jnp.asarray(d_grid * 1e-3), jnp.asarray(p_grid))).reshape(len(diameters), len(packings), 5)
print("zeta range per mode:", [(float(zeta[..., k].min()), float(zeta[..., k].max())) for k in range(5)])

# %%
optimum = None
path = os.path.join("out", "optimise", "result.json")
if os.path.exists(path):
    with open(path) as f:
        optimum = json.load(f)
fig, axes = plt.subplots(1, 5, figsize=(18, 3.6), sharey=True)
for k, ax in enumerate(axes):
    im = ax.pcolormesh(packings, diameters, np.log10(zeta[..., k]), shading="nearest", cmap="viridis")
    fig.colorbar(im, ax=ax, label="log10 ζ")
    for d, p in paper.table4("experiment"):
        ax.plot(p, d, "w+", ms=8)
    if optimum is not None:  # pdjax optimise's record: optimum.physical in SI units
        physical = optimum["optimum"]["physical"]
        ax.plot(np.mean(physical["packing"]), float(np.asarray(physical["diameter"])) * 1e3, "r*", ms=12)
    ax.set(title=f"mode {k + 1}", xlabel="packing Θ")
axes[0].set_ylabel("particle diameter (mm)")
fig.suptitle("Calibrated damping maps (+ the paper's tested configurations, * the optimiser's design)")
fig.tight_layout()
io.save_figure(fig, os.path.join(OUT, "03_maps.png"))

# %% [markdown]
# Damping against the holes' offset from the neutral axis (0.5 mm, Θ = 100 %); the offset
# is limited by the 0.5 mm wall to the beam's faces (7.5 − 3 − 0.5 = 4 mm; 3.9 mm is used).

# %%
scale = float(beam.modulus_scale)
offsets = np.linspace(0.0, 3.9e-3, 3 if SMALL else 9)  # 4 mm leaves exactly the minimum wall
by_offset = []
for o in offsets:
    b = paper_beam(modulus_scale=scale, hole_offset=float(o))
    s = calibration.system(closure, b, ParticleBed(TUNGSTEN_CARBIDE, 0.5e-3, 1.0))
    by_offset.append(np.asarray(linear_damping(s, bands=bands, iterations=4)[1]))
by_offset = np.array(by_offset)
fig, ax = plt.subplots(figsize=(6, 4))
for k in range(5):
    ax.semilogy(offsets * 1e3, by_offset[:, k], "o-", label=f"mode {k + 1}")
ax.set(xlabel="hole offset from the neutral axis (mm)", ylabel="ζ", title="0.5 mm WC, Θ = 100 %")
ax.legend(fontsize=8)
io.save_figure(fig, os.path.join(OUT, "03_offset.png"))
assert np.all(np.isfinite(zeta)) and np.all(np.isfinite(by_offset))
