"""Predicted damping as a function of the design, under the shipped (contact) closure on the
paper's beam: finite with finite gradients over random valid designs, the box's edges and the
region where a mode merges into the bed's resonance; autodiff equal to central differences at
two steps (docs/MODEL.md §19)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pdjax.bed.material import DIAMETER_RANGE
from pdjax.paper.specimens import paper_beam
from pdjax.tasks import calibration

BATCH = 128


@pytest.fixture(scope="module")
def log_zeta():
    """ln ζ of modes 1–5 of one design (d in m, Θ), and a batch's values with their derivative
    along a direction (δd, δΘ) per design (one forward-mode pass: a NaN or infinite partial
    derivative shows in any direction with non-zero components)."""
    beam = paper_beam()
    bands = calibration.beam_bands(beam)
    closure = calibration.load()

    def one(d, theta):
        return jnp.log(calibration.predict_arrays(closure, d[None], theta[None], beam, bands)[0])

    along = jax.jit(jax.vmap(lambda d, theta, vd, vt: jax.jvp(one, (d, theta), (vd, vt))))
    return jax.jit(one), along


def designs(count, seed=0):
    """``count`` random valid designs (log-uniform d over the material's range, uniform Θ in
    [0.02, 1]), then the box's corners and edges and the merged-mode region (d 0.17–0.23 mm,
    Θ 0.9–1), as (d m, Θ) arrays whose length is a multiple of ``BATCH``, and the number of
    random ones (they come first)."""
    rng = np.random.default_rng(seed)
    lo, hi = DIAMETER_RANGE
    edges = [(d, t) for d in (lo, 0.1e-3, 0.5e-3, hi) for t in (0.02, 0.5, 0.999, 1.0)]
    merged = [(rng.uniform(0.17e-3, 0.23e-3), rng.uniform(0.9, 1.0)) for _ in range(64)]
    merged += [(0.2274e-3, 0.9604)]
    free = count - len(edges) - len(merged)
    free += (-(free + len(edges) + len(merged))) % BATCH
    d = np.exp(rng.uniform(np.log(lo), np.log(hi), free))
    t = rng.uniform(0.02, 1.0, free)
    d = np.concatenate([d, [e[0] for e in edges + merged]])
    t = np.concatenate([t, [e[1] for e in edges + merged]])
    return d, t, free


@pytest.fixture(scope="module")
def sweep(log_zeta):
    """Values and directional derivatives (δd = ±(0.5–1)·d, δΘ = ±(0.5–1), random) over ``designs``."""
    d, t, free = designs(1000)
    rng = np.random.default_rng(1)
    vd = d * rng.choice([-1.0, 1.0], d.size) * rng.uniform(0.5, 1.0, d.size)
    vt = rng.choice([-1.0, 1.0], d.size) * rng.uniform(0.5, 1.0, d.size)
    values, slopes = [], []
    for i in range(0, len(d), BATCH):
        part = slice(i, i + BATCH)
        v, s = log_zeta[1](*(jnp.asarray(a[part]) for a in (d, t, vd, vt)))
        values.append(np.asarray(v))
        slopes.append(np.asarray(s))
    return d, t, free, np.concatenate(values), np.concatenate(slopes)


@pytest.mark.slow
def test_damping_and_its_gradient_are_finite_or_undefined_together(sweep):
    """Over ≥ 1000 designs: every mode's ln ζ is finite with a finite gradient, or NaN with a NaN
    gradient — never NaN forward with a finite gradient. NaN happens only to mode 5 and only
    where the beds' absorber, tuned near it (fine beds, d 0.1–0.3 mm, Θ > 0.5), damps it past
    having a peak of its own in its band (docs/MODEL.md §19: 7 % of random valid designs)."""
    d, t, free, values, slopes = sweep
    assert len(d) >= 1000
    finite = np.isfinite(values)
    assert np.array_equal(np.isfinite(slopes), finite), "a gradient's finiteness differs from its value's"
    assert finite[:, :4].all(), (d[~finite[:, :4].all(axis=1)], t[~finite[:, :4].all(axis=1)])
    merged = ~finite[:, 4]
    assert 0 < merged[:free].mean() < 0.10, merged[:free].mean()
    assert np.all((d[merged] > 0.1e-3) & (d[merged] < 0.3e-3) & (t[merged] > 0.5)), (d[merged], t[merged])
    interior = finite & (t < 0.999)[:, None]  # (at Θ → 1 the wetted arc's dα/dΘ is infinite: §2)
    assert np.all(np.abs(slopes[interior]) < 1e3)  # an elasticity in d plus a slope in Θ


@pytest.mark.slow
def test_autodiff_matches_central_differences_at_two_steps(sweep, log_zeta):
    """On 12 resolved designs away from full packing: d ln ζ/dd and d ln ζ/dΘ by autodiff agree
    with central differences at steps 1e-4 and 1e-3 mm (d) and 1e-5 and 1e-4 (Θ) — the
    half-power fit no longer jumps as a peak crosses a line, so both steps give the slope. (Θ's
    steps are finer: the layers' C¹ weights, §2, bend the slope over ~1e-3 at low Θ.)"""
    d, t, _, values, _ = sweep
    one = log_zeta[0]
    partials = jax.jit(jax.jacfwd(one, argnums=(0, 1)))
    pick = [i for i in range(len(d)) if np.isfinite(values[i]).all() and t[i] < 0.99
            and 0.06e-3 < d[i] < 0.99e-3][:12]
    assert len(pick) == 12
    for i in pick:
        grads = partials(jnp.asarray(d[i]), jnp.asarray(t[i]))
        for axis, steps in ((0, (1e-7, 1e-6)), (1, (1e-5, 1e-4))):
            for h in steps:
                up = [d[i] + h, t[i]] if axis == 0 else [d[i], t[i] + h]
                down = [d[i] - h, t[i]] if axis == 0 else [d[i], t[i] - h]
                fd = (np.asarray(one(*map(jnp.asarray, up))) - np.asarray(one(*map(jnp.asarray, down)))) / (2 * h)
                scale = 1e-3 if axis == 0 else 1.0  # compare per mm and per unit Θ
                np.testing.assert_allclose(fd * scale, np.asarray(grads[axis]) * scale, rtol=0.05, atol=0.05,
                                           err_msg=f"design {d[i] * 1e3:.4f} mm, Θ {t[i]:.4f}, step {h:g}")
