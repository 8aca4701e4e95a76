"""The time-domain granular bed element (docs/MODEL.md §18, "The time-domain route") on a wall
that moves at two tones: a fast one that makes the bed fly (4425 Hz, the paper's mode 5, Γ_fast)
and a slow one 13× lower (340 Hz, near mode 1, Γ_slow), so that both repeat every slow period.
Prints the power the slow tone puts into the bed as a loss factor of the bed's inertia,
2P/(V²mω), beside the linear route's lifted Maxwell element at the same relative-velocity RMS
(√(2/π)κg/σ_rel over ω, x/(1 + x²)), for the shipped closure.

Run: ``python validation/two_tone_element.py`` (about two minutes).
"""

import math

import diffrax
import jax
import jax.numpy as jnp

jax.config.update("jax_enable_x64", True)  # pdjax computes in float64: before importing its modules

from pdjax._smooth import softplus  # noqa: E402
from pdjax.bed import granular  # noqa: E402
from pdjax.bed.closure import load_granular  # noqa: E402
from pdjax.bed.impact import CONTACT_SMOOTHING, wall_contacts  # noqa: E402
from pdjax.bed.material import STEEL, TUNGSTEN_CARBIDE  # noqa: E402
from pdjax.bed.packing import ParticleBed, fill_height  # noqa: E402
from pdjax.bed.pressure import GRAVITY  # noqa: E402
from pdjax.paper.specimens import paper_beam  # noqa: E402

FAST_HZ, RATIO, MASS = 4425.0, 13, 0.25  # kg per metre of hole: the results are per unit mass


def element(closure, diameter, packing, radius):
    bed = ParticleBed(TUNGSTEN_CARBIDE, diameter, packing)
    top = fill_height(bed.packing, radius)
    h, f = granular.columns(top, radius)
    speed = granular.column_speeds(bed, h, closure.softness, closure.cohesion)
    base = granular.wall_layer_stiffness(bed, STEEL, h, closure.cohesion, closure.wall_softness)
    lift = granular.lift_threshold(bed, top, closure.cohesion)
    return granular.seated_contact(MASS, granular.seated_compliance(h, f, speed, base), MASS * lift), lift


def slow_loss_factor(closure, diameter, packing, radius, fast_gamma, slow_gamma, periods=40, skip=12):
    stiffness, lift = element(closure, diameter, packing, radius)
    wf = 2.0 * math.pi * FAST_HZ
    ws = wf / RATIO
    af, as_ = fast_gamma * GRAVITY / wf**2, slow_gamma * GRAVITY / ws**2
    w = CONTACT_SMOOTHING

    def rhs(t, y, args):
        z, zd, mean_square, work = y
        slow_v = as_ * ws * jnp.cos(ws * t)
        u = z - af * jnp.sin(wf * t) - as_ * jnp.sin(ws * t)
        v = zd - af * wf * jnp.cos(wf * t) - slow_v
        damping = granular.seated_damping(MASS, stiffness, granular.seated_loss(jnp.sqrt(mean_square),
                                                                                 closure.micro_slip))
        bottom = wall_contacts(u, v, 1.0, stiffness, damping, w)[0]
        d = softplus(-u, w)
        force = bottom - MASS * (lift - GRAVITY) * d / (d + w)
        acc = force / MASS - GRAVITY
        return jnp.stack([zd, acc, (acc**2 - mean_square) / granular.LOSS_WINDOW_S, force * slow_v])

    period = 2.0 * math.pi / ws
    # the loss's mean square starts at the wall's and settles over ``skip`` slow periods (3 windows)
    start = 0.5 * (fast_gamma**2 + slow_gamma**2) * GRAVITY**2
    y0 = jnp.array([-(MASS * lift / stiffness) ** (2.0 / 3.0), 0.0, start, 0.0])
    sol = diffrax.diffeqsolve(diffrax.ODETerm(rhs), diffrax.Tsit5(), 0.0, periods * period, 1e-8, y0,
                              saveat=diffrax.SaveAt(ts=jnp.array([skip * period, periods * period])),
                              stepsize_controller=diffrax.PIDController(rtol=1e-7, atol=1e-13), max_steps=20_000_000)
    power = float(sol.ys[1, 3] - sol.ys[0, 3]) / ((periods - skip) * period)
    td = 2.0 * power / ((as_ * ws) ** 2 * MASS * ws)
    sigma = math.sqrt(0.5 * (af * wf) ** 2 + 0.5 * (as_ * ws) ** 2)
    x = math.sqrt(2.0 / math.pi) * granular.LIFT_COEFFICIENT * GRAVITY / sigma / ws
    return td, x / (1.0 + x * x)


def main():
    closure, radius = load_granular(), float(paper_beam().holes()[0].radius)
    print(f"slow tone {FAST_HZ / RATIO:.0f} Hz under a fast tone {FAST_HZ:.0f} Hz: slow-tone loss factor of the bed")
    for d in (0.1e-3, 0.5e-3):
        for fast in (3.0, 10.0):
            for slow in (0.3, 1.0):
                td, maxwell = slow_loss_factor(closure, d, 1.0, radius, fast, slow)
                print(f"  {d * 1e3:.1f} mm, Θ = 1, Γ_fast {fast:4.1f}, Γ_slow {slow:3.1f}:  time-domain element "
                      f"{td:.3f}   linear route's lifted element {maxwell:.3f}")


if __name__ == "__main__":
    main()
