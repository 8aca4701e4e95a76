"""Exploration (not the shipped model): inter-layer contacts that stick below a slip length.

docs/MODEL.md §13, "A fourth parameter that helps". The shipped shear is pure Coulomb
sliding between particle layers. With ``modal_system(..., stick_ratio=λ)`` each shear node
is instead a Jenkins element (``pdjax.shear.stick_rate``): the layers stick below a slip
δ_y = λs (s the layer spacing; Mindlin's partial-slip length scales as d at a given
pressure, so λ is size-free), and the linearised route makes each node a Maxwell element
(``pdjax.linear``). This script fits (E_c, e, pressure scale, λ) — or one δ_y for every
size, ``--scaling constant`` — to the visible Table-4 values through the linearised route
with optax L-BFGS and prints the steps, the score per size and the predictions (about 2 min
on 2 cores):

    EQX_ON_ERROR=nan python optimise/explore_stick_shear.py [--keys all|0.5] [--scaling size|constant]
                                                             [--without D_MM,THETA]
"""

import argparse
import math
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax

from pdjax import calibration, paper
from pdjax.beam import paper_beam
from pdjax.linear import linear_damping
from pdjax.material import TUNGSTEN_CARBIDE
from pdjax.packing import ParticleBed, layer_spacing

jax.config.update("jax_enable_x64", True)
SETTINGS = calibration.SETTINGS


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--keys", choices=("all", "0.5"), default="all", help="configurations fitted")
    parser.add_argument("--scaling", choices=("size", "constant"), default="size",
                        help="δ_y = λ·s (Mindlin, default) or one δ_y for every size")
    parser.add_argument("--max-steps", type=int, default=25)
    parser.add_argument("--without", metavar="D_MM,THETA", default=None,
                        help="leave this configuration out of the fit and print its prediction")
    args = parser.parse_args()
    beam = paper_beam()
    bands = calibration._bands(beam)
    table = paper.table4("experiment")
    keys = sorted(table)
    diameters = jnp.array([k[0] * 1e-3 for k in keys])
    packings = jnp.array([k[1] for k in keys])
    measured = jnp.array([table[k] for k in keys])
    left = None if args.without is None else tuple(float(v) for v in args.without.split(","))
    weight = jnp.array([1.0 if (args.keys == "all" or k[0] == 0.5) and k != left else 0.0 for k in keys])

    def predict(theta):
        c = calibration.from_unconstrained(theta[:3])

        def one(d, p):
            bed = ParticleBed(TUNGSTEN_CARBIDE, d, p)
            ratio = jnp.exp(theta[3])
            if args.scaling == "constant":  # δ_y fixed: λ = δ_y / s of this bed
                ratio = ratio / layer_spacing(bed.filling_ratio, 0.5 * bed.diameter)
            sys = c.system(beam, bed, stick_ratio=ratio)
            return linear_damping(sys, resolution_hz=SETTINGS["resolution_hz"], bands=bands,
                                  iterations=SETTINGS["iterations"], force_rms=SETTINGS["force_rms_n"],
                                  band_hz=SETTINGS["band_hz"])[1]

        return jax.vmap(one)(diameters, packings)

    def loss(theta):
        r = jnp.log10(jnp.clip(predict(theta), 1e-5, 0.5)) - jnp.log10(measured)
        return jnp.sum(weight[:, None] * r**2) / (5.0 * jnp.sum(weight))

    # Start in the basin the 0.5 mm rows pick (pressure scale ~10); from the shipped
    # closure's 0.58 the joint fit stops in a poorer minimum (loss 0.0461, docs/MODEL.md §13).
    shipped = calibration.load()
    start = calibration.Closure(shipped.contact_modulus, shipped.restitution, jnp.asarray(10.0))
    stick = 4.0e-6 if args.scaling == "size" else 1.6e-9
    theta = jnp.concatenate([calibration.to_unconstrained(start), jnp.array([math.log(stick)])])
    optimiser = optax.lbfgs()
    value_and_grad = optax.value_and_grad_from_state(loss)

    @jax.jit
    def step(theta, state):
        value, grad = value_and_grad(theta, state=state)
        updates, state = optimiser.update(grad, state, theta, value=value, grad=grad, value_fn=loss)
        return optax.apply_updates(theta, updates), state, value

    state, previous, clock = optimiser.init(theta), math.inf, time.time()
    for i in range(args.max_steps):
        theta, state, value = step(theta, state)
        c = calibration.from_unconstrained(theta[:3])
        print(f"step {i + 1:2d}  loss {float(value):.5f}  E_c {float(c.contact_modulus):.3e} Pa  "
              f"e {float(c.restitution):.3f}  pressure scale {float(c.pressure_scale):.2f}  "
              f"{'λ' if args.scaling == 'size' else 'δ_y (m)'} {math.exp(float(theta[3])):.3e}  "
              f"{time.time() - clock:.0f} s", flush=True)
        if previous - float(value) < 1e-7:
            break
        previous = float(value)
    zeta = np.asarray(jax.jit(predict)(theta))
    print("score", paper.score({k: [float(z) for z in zeta[i]] for i, k in enumerate(keys)}))
    if left is not None:
        print("left out", left, "prediction", [float(z) for z in zeta[keys.index(left)]])
    for i, k in enumerate(keys):
        print(k, "pdjax", np.round(zeta[i], 4).tolist(), "measured", table[k])


if __name__ == "__main__":
    main()
