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
# # Sensitivity of each mode's damping to every physical and design parameter
#
# Elasticities ∂ln ζ_k/∂ln p of the calibrated prediction (linearised route) at one of the
# paper's configurations, from one `jax.jacfwd`, checked against central finite
# differences, shown as a table and a tornado chart. `PDJAX_NOTEBOOK_SMALL=1` runs the
# reduced version of the test suite (three modes, 2 Hz lines).

# %%
import os

import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

jax.config.update("jax_enable_x64", True)  # pdjax computes in float64: before importing its modules

from pdjax import io  # noqa: E402
from pdjax.bed.material import STEEL, TUNGSTEN_CARBIDE  # noqa: E402
from pdjax.bed.packing import Hole, ParticleBed  # noqa: E402
from pdjax.model.bands import mode_bands  # noqa: E402
from pdjax.model.response import linear_damping  # noqa: E402
from pdjax.paper.specimens import paper_beam  # noqa: E402
from pdjax.structures.beam import Beam, Section  # noqa: E402
from pdjax.tasks import calibration  # noqa: E402

SMALL = os.environ.get("PDJAX_NOTEBOOK_SMALL") == "1"
OUT = os.path.join("out", "notebooks")
MODES = 3 if SMALL else 5
RESOLUTION = 2.0 if SMALL else 1.0

# %% [markdown]
# The parameters, at the paper's 0.5 mm, Θ = 90 % configuration. The hole offset from the
# neutral axis is 0 in the paper's beam (where ζ is even in it, so its derivative is 0);
# it is evaluated at 1 mm here. The fill extent is the end of the filled length (the
# holes are full: its finite difference is one-sided).

# %%
base = paper_beam()
scale = float(base.modulus_scale)
closure = calibration.load()
p0 = {
    "diameter": 0.5e-3, "packing": 0.9, "psi": 0.625, "mu": 0.47, "mu_w": 0.3, "K_a": 0.7,
    "restitution": float(closure.restitution), "hole_offset": 1e-3, "fill_end": 0.5,
    "force_rms": calibration.SETTINGS["force_rms_n"],
}
names = list(p0)
bands = mode_bands(calibration.system(calibration.load(), base, None).elastic_frequencies_hz(MODES))


def zeta(x):
    p = dict(zip(names, x))
    holes = tuple(Hole(6e-3, 0.5, fill_end=p["fill_end"], offset=p["hole_offset"], lateral=k * 12.5e-3)
                  for k in (-1, 0, 1))
    beam = Beam(0.5, Section(0.05, 0.015, holes), STEEL, scale)
    bed = ParticleBed(TUNGSTEN_CARBIDE, p["diameter"], p["packing"], filling_ratio=p["psi"], friction=p["mu"],
                      wall_friction=p["mu_w"], pressure_coefficient=p["K_a"])
    varied = calibration.Closure(closure.contact_modulus, p["restitution"], closure.pressure_scale)
    sys = calibration.system(varied, beam, bed)
    return linear_damping(sys, modes=MODES, resolution_hz=RESOLUTION, bands=bands, iterations=4,
                          force_rms=p["force_rms"])[1]


x0 = jnp.array([p0[n] for n in names])
z0 = np.asarray(jax.jit(zeta)(x0))
jac = np.asarray(jax.jit(jax.jacfwd(zeta))(x0))  # (modes, parameters)
elasticity = jac * np.asarray(x0)[None, :] / z0[:, None]
print("zeta:", np.round(z0, 5))

# %% [markdown]
# Finite-difference check of every column (relative step 1e-6; one-sided for `fill_end`).
# The step is small on purpose: the half-power fit picks the lines above half power, and a
# line entering or leaving that set is a small jump in ζ, which a coarse difference
# (1e-4) can straddle; `jacfwd` is the derivative of the smooth piece the design sits on.

# %%
f = jax.jit(zeta)
worst = 0.0
for i, n in enumerate(names):
    h = 1e-6 * abs(float(x0[i]))
    e = jnp.zeros(len(names)).at[i].set(h)
    if n == "fill_end":
        fd = (np.asarray(f(x0)) - np.asarray(f(x0 - e))) / h
        tol = 2e-2
    else:
        fd = (np.asarray(f(x0 + e)) - np.asarray(f(x0 - e))) / (2 * h)
        tol = 2e-3
    err = np.max(np.abs(fd - jac[:, i]) / (np.abs(fd) + 1e-3 * np.abs(z0) / abs(float(x0[i]))))
    worst = max(worst, err if n != "fill_end" else 0.0)
    print(f"{n:>12}: max relative difference jacfwd vs FD {err:.1e}")
    assert err < tol, (n, err)

# %% [markdown]
# Elasticities: a 1 % change of the parameter changes ζ_k by this many %.

# %%
print(f"{'parameter':>12} " + " ".join(f"mode {k + 1:>2}" for k in range(MODES)))
for i, n in enumerate(names):
    print(f"{n:>12} " + " ".join(f"{elasticity[k, i]:+7.3f}" for k in range(MODES)))

# %%
fig, axes = plt.subplots(1, MODES, figsize=(3 * MODES, 4), sharey=True)
order = np.argsort(np.max(np.abs(elasticity), axis=0))
for k, ax in enumerate(axes):
    ax.barh(np.array(names)[order], elasticity[k, order], color=np.where(elasticity[k, order] > 0, "C0", "C3"))
    ax.axvline(0.0, color="k", lw=0.6)
    ax.set_title(f"mode {k + 1}")
    ax.set_xlabel("∂ln ζ / ∂ln p")
fig.suptitle("Elasticities of modal damping, 0.5 mm WC, Θ = 90 % (calibrated linearised model)")
fig.tight_layout()
io.save_figure(fig, os.path.join(OUT, "02_tornado.png"))
