"""Exploration (not the shipped model): inter-layer contacts that stick below a slip length.

docs/MODEL.md §13, "A fourth parameter that helps". The shipped shear is pure Coulomb
sliding between particle layers. With ``modal_system(..., stick_ratio=λ)`` each shear node
is instead a Jenkins element (``pdjax.bed.shear.stick_rate``): the layers stick below a slip
δ_y = λs (s the layer spacing; Mindlin's partial-slip length scales as d at a given
pressure, so λ is size-free), and the linearised route makes each node a Maxwell element
(``pdjax.model.linear``). This script fits (E_c, e, pressure scale, λ) — or one δ_y for every
size, ``--scaling constant`` — to the visible Table-4 values through the linearised route
with optax L-BFGS and prints the steps, the score per size and the predictions (about 2 min
on 2 cores). ``--spread M`` adds a fifth parameter (session 5, MODEL.md §13): each equivalent
sphere is split into M of equal mass whose absorber frequencies spread log-uniformly over
e^{±σ} (σ fitted, or fixed by ``--sigma``); ``--shear coulomb`` drops λ (the shipped Coulomb
shear); ``--loss absolute`` fits the metric itself (mean |log10 error|) and ``--loss minimax``
the larger of the two sizes' metrics over the paper's (session 6, MODEL.md §13):

    EQX_ON_ERROR=nan python validation/explore_stick_shear.py [--keys all|0.5] [--scaling size|constant]
                                                             [--without D_MM,THETA] [--spread M [--sigma S]]
                                                             [--shear stick|coulomb]
                                                             [--loss squared|absolute|minimax]
"""

import argparse
import math
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

jax.config.update("jax_enable_x64", True)  # pdjax computes in float64: before importing its modules

from pdjax import paper  # noqa: E402
from pdjax.bed.material import TUNGSTEN_CARBIDE  # noqa: E402
from pdjax.bed.packing import ParticleBed, layer_spacing  # noqa: E402
from pdjax.model.response import linear_damping  # noqa: E402
from pdjax.paper.specimens import paper_beam  # noqa: E402
from pdjax.tasks import calibration  # noqa: E402

SETTINGS = calibration.SETTINGS


def spread(sys, count, sigma):
    """``sys`` with each sphere split into ``count`` of equal mass at the same place whose
    linearised absorber frequencies are e^{σt}, t evenly spaced on [−1, 1], times the
    original's (Hertz stiffness ×r³ for frequency ×r at the same preload per mass)."""
    ratio = jnp.exp(sigma * jnp.linspace(-1.0, 1.0, count))

    def rep(a):
        return jnp.repeat(a, count, axis=-1)

    return eqx.tree_at(lambda s: (s.phi_spheres, s.sphere_mass, s.sphere_gap, s.sphere_stiffness, s.sphere_alpha),
                       sys, (rep(sys.phi_spheres), rep(sys.sphere_mass) / count, rep(sys.sphere_gap),
                             rep(sys.sphere_stiffness) / count * jnp.tile(ratio**3, sys.num_spheres),
                             rep(sys.sphere_alpha)))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--keys", choices=("all", "0.5"), default="all", help="configurations fitted")
    parser.add_argument("--scaling", choices=("size", "constant"), default="size",
                        help="δ_y = λ·s (Mindlin, default) or one δ_y for every size")
    parser.add_argument("--max-steps", type=int, default=25)
    parser.add_argument("--spread", type=int, default=0, metavar="M",
                        help="split each sphere into M with a fitted log-spread σ of absorber frequencies")
    parser.add_argument("--sigma", type=float, default=None,
                        help="with --spread: fix σ at this value instead of fitting it")
    parser.add_argument("--shear", choices=("stick", "coulomb"), default="stick")
    parser.add_argument("--loss", choices=("squared", "absolute", "minimax"), default="squared",
                        help="mean squared log10 error (default), mean |log10 error| (the metric), or the "
                             "larger of the two sizes' metrics over the paper's (0.200, 0.095), both smoothed")
    parser.add_argument("--without", metavar="D_MM,THETA", default=None,
                        help="leave this configuration out of the fit and print its prediction")
    args = parser.parse_args()
    if args.loss == "minimax" and args.keys != "all":
        parser.error("--loss minimax compares both sizes: use it with --keys all")
    beam = paper_beam()
    bands = calibration.beam_bands(beam)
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
            if args.shear == "stick":
                ratio = jnp.exp(theta[3])
                if args.scaling == "constant":  # δ_y fixed: λ = δ_y / s of this bed
                    ratio = ratio / layer_spacing(bed.filling_ratio, 0.5 * bed.diameter)
                sys = calibration.system(c, beam, bed, stick_ratio=ratio)
            else:
                sys = calibration.system(c, beam, bed)
            if args.spread:
                sys = spread(sys, args.spread, args.sigma if args.sigma is not None else jnp.exp(theta[-1]))
            return linear_damping(sys, resolution_hz=SETTINGS["resolution_hz"], bands=bands,
                                  iterations=SETTINGS["iterations"], force_rms=SETTINGS["force_rms_n"],
                                  band_hz=SETTINGS["band_hz"])[1]

        return jax.vmap(one)(diameters, packings)

    paper_score = jnp.array([0.200 if k[0] == 0.1 else 0.095 for k in keys])
    small = jnp.array([k[0] == 0.1 for k in keys])

    def loss(theta):
        r = jnp.log10(jnp.clip(predict(theta), 1e-5, 0.5)) - jnp.log10(measured)
        if args.loss == "squared":
            return jnp.sum(weight[:, None] * r**2) / (5.0 * jnp.sum(weight))
        a = jnp.sum(jnp.sqrt(r**2 + 1e-4) - 1e-2, axis=1) / 5.0  # smooth |r|, mean over modes
        if args.loss == "absolute":
            return jnp.sum(weight * a) / jnp.sum(weight)
        ratio = jnp.stack([jnp.sum(jnp.where(m, weight * a / paper_score, 0.0)) / jnp.sum(jnp.where(m, weight, 0.0))
                           for m in (small, ~small)])
        return 0.02 * jax.nn.logsumexp(ratio / 0.02)  # smooth max of the two sizes' metric / paper's

    # Start in the basin the 0.5 mm rows pick (pressure scale ~10); from the shipped
    # closure's 0.58 the joint fit stops in a poorer minimum (loss 0.0461, docs/MODEL.md §13).
    shipped = calibration.load()
    if args.shear == "stick":
        start = calibration.Closure(shipped.contact_modulus, shipped.restitution, jnp.asarray(10.0))
    else:
        start = shipped
    stick = 4.0e-6 if args.scaling == "size" else 1.6e-9
    fit_sigma = bool(args.spread) and args.sigma is None
    extra = ([math.log(stick)] if args.shear == "stick" else []) + ([math.log(0.5)] if fit_sigma else [])
    theta = jnp.concatenate([calibration.to_unconstrained(start), jnp.array(extra)])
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
              + (f"{'λ' if args.scaling == 'size' else 'δ_y (m)'} {math.exp(float(theta[3])):.3e}  "
                 if args.shear == "stick" else "")
              + (f"σ {math.exp(float(theta[-1])):.3f}  " if fit_sigma else "") +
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
