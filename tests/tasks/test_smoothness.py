"""Predicted damping as a function of the design, under the shipped (contact) closure on the
paper's beam: finite with finite gradients over random valid designs, the box's edges and the
region where a mode merges into the bed's resonance (where its coordinate's fit takes over from
the point's); autodiff equal to central differences at two steps (docs/MODEL.md §19)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pdjax.bed.material import DIAMETER_RANGE, TUNGSTEN_CARBIDE
from pdjax.bed.packing import ParticleBed
from pdjax.model.bands import lines
from pdjax.model.response import linear_fits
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
    freqs = lines(bands, calibration.SETTINGS["resolution_hz"])
    options = {k: calibration.SETTINGS[k] for k in ("force_rms_n", "band_hz", "iterations")}

    def one(d, theta):
        """ln ζ, as ``calibration.predict_arrays`` gives it, and the point fit's weight."""
        sys = calibration.system(closure, beam, ParticleBed(TUNGSTEN_CARBIDE, d, theta))
        _, zeta, weight, _ = linear_fits(sys, freqs, bands, force_rms=options["force_rms_n"],
                                         band_hz=options["band_hz"], iterations=options["iterations"])
        return jnp.log(zeta), weight

    along = jax.jit(jax.vmap(lambda d, theta, vd, vt: jax.jvp(one, (d, theta), (vd, vt))))
    return one, along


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
    values, slopes, weights = [], [], []
    for i in range(0, len(d), BATCH):
        part = slice(i, i + BATCH)
        (v, w), (s, _) = log_zeta[1](*(jnp.asarray(a[part]) for a in (d, t, vd, vt)))
        values.append(np.asarray(v))
        slopes.append(np.asarray(s))
        weights.append(np.asarray(w))
    return d, t, free, np.concatenate(values), np.concatenate(slopes), np.concatenate(weights)


@pytest.mark.slow
def test_damping_and_its_gradient_are_finite_everywhere(sweep):
    """Over ≥ 1000 designs: every mode's ln ζ is finite with a finite, bounded derivative, up to
    full packing (the geometry's regularised deficit, §2): an elasticity in d plus a slope in Θ.
    The point's fit hands over to the mode's own coordinate (weight < 1) only for mode 5 and only
    where the beds' absorber, tuned near it (fine beds, d 0.11–0.31 mm, Θ ≥ 0.5), damps it past
    having a clear peak at the point (docs/MODEL.md §19: 11 % of random valid designs; 7 % had no
    half-power damping at all before)."""
    d, t, free, values, slopes, weights = sweep
    assert len(d) >= 1000
    assert np.isfinite(values).all(), (d[~np.isfinite(values).all(axis=1)], t[~np.isfinite(values).all(axis=1)])
    assert np.isfinite(slopes).all()
    assert np.abs(slopes).max() < 1e3, np.abs(slopes).max()
    assert np.all(weights[:, :4] == 1.0)
    handed = weights[:, 4] < 1.0
    assert 0.03 < handed[:free].mean() < 0.2, handed[:free].mean()
    assert np.all((d[handed] > 0.1e-3) & (d[handed] < 0.35e-3) & (t[handed] > 0.45)), (d[handed], t[handed])


@pytest.mark.slow
def test_visible_rows_use_the_point_fit_alone(log_zeta):
    """On the configurations the closure is calibrated on (0.1 and 0.5 mm × Θ = 0.5, 0.9, 1), every
    mode is the point's half-power fit alone (weight 1): the hand-over leaves the calibration as it was."""
    d = np.repeat([0.1e-3, 0.5e-3], 3)
    t = np.tile([0.5, 0.9, 1.0], 2)
    pad = BATCH - d.size  # the sweep's compiled batch
    _, weights = log_zeta[1](*(jnp.asarray(np.pad(a, (0, pad), mode="edge")) for a in (d, t, d, t)))[0]
    assert np.all(np.asarray(weights)[:d.size] == 1.0)


@pytest.mark.slow
def test_autodiff_matches_central_differences_at_two_steps(sweep, log_zeta):
    """On 12 designs inside the box, 3 where mode 5 is handed over (two partly, one fully) and one
    within 1e-3 of full packing: d ln ζ/dd and d ln ζ/dΘ by autodiff agree with central
    differences at steps 1e-4 and 1e-3 mm (d) and 1e-5 and 1e-4 (Θ) — the half-power fit no
    longer jumps as a peak crosses a line, so both steps give the slope. (Θ's steps are finer:
    the layers' C¹ weights, §2, bend the slope over ~1e-3 at low Θ.)"""
    d, t, _, _, _, weights = sweep
    one = jax.jit(lambda *a: log_zeta[0](*a)[0])
    partials = jax.jit(jax.jacfwd(one, argnums=(0, 1)))
    inside = (t < 0.99) & (d > 0.06e-3) & (d < 0.99e-3)
    partly = np.flatnonzero(inside & (weights[:, 4] > 0.05) & (weights[:, 4] < 0.95))[:2]
    fully = np.flatnonzero(inside & (weights[:, 4] == 0.0))[:1]
    pick = [*np.flatnonzero(inside & (weights[:, 4] == 1.0))[:12], *partly, *fully]
    assert len(pick) == 15
    d, t = np.append(d[pick], 0.5e-3), np.append(t[pick], 0.9995)
    for i in range(len(d)):
        grads = partials(jnp.asarray(d[i]), jnp.asarray(t[i]))
        for axis, steps in ((0, (1e-7, 1e-6)), (1, (1e-5, 1e-4))):
            for h in steps:
                up = [d[i] + h, t[i]] if axis == 0 else [d[i], t[i] + h]
                down = [d[i] - h, t[i]] if axis == 0 else [d[i], t[i] - h]
                fd = (np.asarray(one(*map(jnp.asarray, up))) - np.asarray(one(*map(jnp.asarray, down)))) / (2 * h)
                scale = 1e-3 if axis == 0 else 1.0  # compare per mm and per unit Θ
                np.testing.assert_allclose(fd * scale, np.asarray(grads[axis]) * scale, rtol=0.05, atol=0.05,
                                           err_msg=f"design {d[i] * 1e3:.4f} mm, Θ {t[i]:.4f}, step {h:g}")
