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
# # pdjax quickstart: the paper's beam, empty and filled
#
# A percent-format notebook (open it in Jupyter through jupytext, or run it as a script).
# Set `PDJAX_NOTEBOOK_SMALL=1` for the reduced version the test suite runs (fewer modes,
# coarser lines, a shorter simulation). Figures go to `out/notebooks/`.

# %%
import os

import jax
import matplotlib.pyplot as plt
import numpy as np

jax.config.update("jax_enable_x64", True)  # pdjax computes in float64: before importing its modules

from pdjax import io  # noqa: E402
from pdjax.bed.material import TUNGSTEN_CARBIDE  # noqa: E402
from pdjax.bed.packing import ParticleBed, particle_mass  # noqa: E402
from pdjax.model.excitation import TEST_FORCE_RMS  # noqa: E402
from pdjax.model.linear import linear_frf  # noqa: E402
from pdjax.model.response import frf_damping, linear_damping  # noqa: E402
from pdjax.paper.specimens import paper_beam  # noqa: E402
from pdjax.plot import frf_figure  # noqa: E402
from pdjax.tasks import calibration  # noqa: E402

SMALL = os.environ.get("PDJAX_NOTEBOOK_SMALL") == "1"
OUT = os.path.join("out", "notebooks")

# %% [markdown]
# The beam: 500 × 50 × 15 mm steel, three 6 mm holes, its modulus calibrated to the measured
# solid-beam frequencies. The bed: tungsten carbide, 0.5 mm, packing Θ = 90 %.

# %%
beam = paper_beam()
bed = ParticleBed(TUNGSTEN_CARBIDE, 0.5e-3, 0.9)
mass = sum(float(particle_mass(bed, h)) for h in beam.section.holes)
print(f"particle mass {mass * 1e3:.0f} g on a {float(beam.mass_per_length * beam.length):.3f} kg beam")
print("shipped closure:", calibration.record()["closure"])

# %% [markdown]
# `modal_system` assembles the modal model (a pytree of arrays). Its closure parameters
# default to the shipped calibration (docs/MODEL.md §13).

# %%
modes = 4 if SMALL else 6
empty = calibration.system(calibration.load(), beam, None, num_modes=modes)
filled = calibration.system(calibration.load(), beam, bed, num_modes=modes)
print("elastic frequencies (Hz):", np.round(empty.elastic_frequencies_hz(modes), 1))

# %% [markdown]
# The calibrated prediction: the linearised model's accelerance at measurement point #1,
# and the half-power damping of each mode.

# %%
count = 3 if SMALL else 5
f_empty, z_empty = linear_damping(empty, modes=count)
f_filled, z_filled = linear_damping(filled, modes=count)
for k in range(count):
    print(f"mode {k + 1}: {float(f_filled[k]):7.1f} Hz  zeta empty {float(z_empty[k]):.4f}  "
          f"filled {float(z_filled[k]):.4f}")

# %%
freqs = np.arange(150.0, 2400.0 if SMALL else 5200.0, 1.0)
curves = [(label, np.asarray(linear_frf(s, freqs)[0])) for label, s in (("empty holes", empty),
                                                                          ("0.5 mm WC, Θ = 90 %", filled))]
frf_figure(freqs, curves, title=f"Point #1, linear route, {TEST_FORCE_RMS:g} N RMS",
           resonances_hz=np.asarray(f_filled), path=os.path.join(OUT, "01_frf.png"))

# %% [markdown]
# The same test simulated in the time domain (diffrax): random force, H1 accelerance,
# half-power fit. At the modelled test level the two routes agree (docs/MODEL.md §13).

# %%
est = frf_damping(filled, modes=count, resolution_hz=4.0 if SMALL else 1.0, averages=1 if SMALL else 2,
                  transient=0.05 if SMALL else 0.3)
print("time-domain zeta:", np.round(np.asarray(est.zeta), 4))
print("energy dissipated (J):", {k: f"{float(v[-1]):.3e}" for k, v in est.response.ledger.items()})

# %% [markdown]
# Damping per mode, empty and filled, on one chart.

# %%
fig, ax = plt.subplots(figsize=(6, 4))
idx = np.arange(1, count + 1)
ax.semilogy(idx, np.asarray(z_empty), "o-", label="empty")
ax.semilogy(idx, np.asarray(z_filled), "s-", label="filled (linearised)")
ax.semilogy(idx, np.asarray(est.zeta), "^", label="filled (time domain)")
ax.set(xlabel="mode", ylabel="ζ", title=f"Modal damping, 0.5 mm WC, Θ = 90 % ({TEST_FORCE_RMS:g} N RMS)")
ax.legend()
io.save_figure(fig, os.path.join(OUT, "01_damping.png"))
assert np.all(np.asarray(z_filled) > np.asarray(z_empty) * 0.9)
