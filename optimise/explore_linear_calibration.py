"""Exploratory calibration of the linearised route against Table 4 (not the product yet).

Fits four global parameters of ``pdjax.linear`` to the 30 visible measured damping ratios
with optax (Adam on the mean squared log10 error):

* ``log_modulus``: ln of the equivalent spheres' contact modulus E* at 0.3 mm (Pa),
* ``exponent``: E* ∝ (diameter / 0.3 mm)^exponent,
* ``restitution``: e = 0.1 + 0.89·sigmoid(raw),
* ``log_pressure``: ln of the granular pressure scale on the shear friction.

Measured here (docs/MODEL.md §12): after 60 Adam steps (lr 0.05, ~5 min on 2 cores),
E* = 5.0e11 Pa at 0.3 mm, exponent −1.48, e = 0.235, pressure scale 11.1; metric 0.168 on
the 0.1 mm rows (paper 0.200) and 0.265 on the 0.5 mm rows (paper 0.095). The time-domain
model at the same parameters agrees within 45 % at full packing but not with a gap, so
this is a direction for the calibration issue, not its answer. Run:
``python optimise/explore_linear_calibration.py [steps]``.
"""

import math
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax

import pdjax  # noqa: F401
from pdjax import paper
from pdjax.beam import paper_beam
from pdjax.damping import mode_bands
from pdjax.linear import linear_damping
from pdjax.material import TUNGSTEN_CARBIDE
from pdjax.packing import ParticleBed
from pdjax.simulate import modal_system

BEAM = paper_beam()
MEASURED = paper.table4("experiment")
KEYS = sorted(MEASURED)
LOG_MEASURED = jnp.log10(jnp.array([MEASURED[k] for k in KEYS]))
BANDS = mode_bands(np.asarray(modal_system(BEAM, None, num_modes=6).omega)[2:7] / (2 * math.pi))
DIAMETERS = jnp.array([k[0] * 1e-3 for k in KEYS])
PACKINGS = jnp.array([k[1] for k in KEYS])


def unpack(theta):
    log_modulus, exponent, raw, log_pressure = theta
    return log_modulus, exponent, 0.1 + 0.89 * jax.nn.sigmoid(raw), jnp.exp(log_pressure)


def predict(theta):
    log_modulus, exponent, restitution, pressure = unpack(theta)

    def one(diameter, packing):
        modulus = jnp.exp(log_modulus) * (diameter / 0.3e-3) ** exponent
        sys = modal_system(BEAM, ParticleBed(TUNGSTEN_CARBIDE, diameter, packing), num_modes=6,
                           restitution=restitution, contact_modulus=modulus, pressure_scale=pressure)
        return linear_damping(sys, resolution_hz=1.0, bands=BANDS, iterations=4)[1]

    return jax.vmap(one)(DIAMETERS, PACKINGS)


def loss(theta):
    return jnp.mean((jnp.log10(jnp.clip(predict(theta), 1e-5, 0.5)) - LOG_MEASURED) ** 2)


def main(steps=60):
    value_and_grad = jax.jit(jax.value_and_grad(loss))
    theta = jnp.array([math.log(1e11), -1.0, 0.0, math.log(10.0)])
    optimiser = optax.adam(0.05)
    state = optimiser.init(theta)
    best = (math.inf, theta)
    start = time.time()
    for step in range(steps):
        value, grad = value_and_grad(theta)
        if value < best[0]:
            best = (float(value), theta)
        updates, state = optimiser.update(jnp.where(jnp.isfinite(grad), grad, 0.0), state)
        theta = optax.apply_updates(theta, updates)
        print(f"step {step:3d}  loss {float(value):.4f}  theta {np.round(np.asarray(theta), 3)}  "
              f"{time.time() - start:.0f} s", flush=True)
    zeta = np.asarray(predict(best[1]))
    print("parameters (log E*, exponent, e, pressure scale):", [float(x) for x in unpack(best[1])])
    print("score:", paper.score({k: list(map(float, zeta[i])) for i, k in enumerate(KEYS)}))


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 60)
