"""The optimiser driver: optax Adam or L-BFGS over any design space, from seeded starts per
material, with atomic checkpoints, exact resume and progress lines.

Everything here takes an ``AbstractDesignSpace`` and uses only its interface
(``evaluate``, ``starts``, ``check_budget``), so one driver serves the beam and the plate.
"""

import json
import math
import os
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from pdjax import io
from pdjax._validate import PdjaxInputError
from pdjax.tasks.design.objectives import loss_from
from pdjax.tasks.design.space import AbstractDesignSpace, as_material

#: ``optax.apply_if_finite``'s patience: an update whose gradient is not finite is never applied.
_NEVER = 2**31 - 1


def make_optimiser(method, learning_rate):
    """optax Adam at ``learning_rate`` ("adam") or optax L-BFGS with its line search ("lbfgs"),
    inside ``optax.apply_if_finite``: an update whose gradient holds inf or NaN is skipped
    (the parameters and the inner state stay as they were), however many come in a row."""
    if method == "adam":
        return optax.apply_if_finite(optax.adam(learning_rate), _NEVER)
    if method == "lbfgs":
        return optax.apply_if_finite(optax.lbfgs(), _NEVER)
    raise PdjaxInputError(f"method = {method!r} is not one of 'adam', 'lbfgs'")


_STEPS = {}


def make_step(space: AbstractDesignSpace, loss_fn, method, learning_rate, key=None):
    """**Returns** ``(optimiser, step, final_loss)``: a jitted ``step(design, state, material)
    -> (design, state, loss)`` (a step whose loss or gradient is not finite leaves the design
    and the optimiser's inner state unchanged, ``optax.apply_if_finite``; its loss is reported
    as NaN) and a jitted ``final_loss(design, material)``.
    With a hashable ``key`` the compiled functions are reused by later calls with the same
    key, space, method and learning rate."""
    if key is not None and (key, space, method, learning_rate) in _STEPS:
        return _STEPS[key, space, method, learning_rate]
    optimiser = make_optimiser(method, learning_rate)

    def loss(design, material):
        return loss_fn(space.evaluate(design, material))

    @eqx.filter_jit
    def step(design, state, material):
        def f(d):
            return loss(d, material)

        if method == "lbfgs":  # the value and gradient its line search found at ``design``
            value, grad = optax.value_and_grad_from_state(f)(design, state=state)
        else:
            value, grad = jax.value_and_grad(f)(design)
        grad = jax.tree.map(lambda g: jnp.where(jnp.isfinite(value), g, jnp.nan), grad)  # a non-finite loss skips too
        updates, new_state = optimiser.update(grad, state, design, value=value, grad=grad, value_fn=f)
        return optax.apply_updates(design, updates), new_state, jnp.where(new_state.last_finite, value, jnp.nan)

    final_loss = eqx.filter_jit(loss)
    if key is not None:
        _STEPS[key, space, method, learning_rate] = optimiser, step, final_loss
    return optimiser, step, final_loss


#: The first line of a checkpoint names its format; an earlier pdjax wrote npz files (zip: "PK").
CHECKPOINT_FORMAT = "pdjax-checkpoint-2"


def save_checkpoint(path, meta, trees):
    """Atomically write ``meta`` (JSON-able) and ``trees`` {name: pytree}: one JSON line (the
    format, ``meta`` and the trees' names), then the trees' leaves
    (``equinox.tree_serialise_leaves``)."""
    header = {"format": CHECKPOINT_FORMAT, "meta": meta, "trees": sorted(trees)}
    with io.atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(json.dumps(header).encode() + b"\n")
            eqx.tree_serialise_leaves(f, trees)


def load_checkpoint(path, templates):
    """Inverse of ``save_checkpoint``: ``(meta, {name: pytree})`` rebuilt on ``templates``
    (``equinox.tree_deserialise_leaves``: each leaf's shape and dtype checked against its
    template's), each leaf checked for NaN. **Raises** ``PdjaxInputError`` ("checkpoint PATH
    is corrupt (...): remove it or drop --resume") for a truncated, empty, foreign or damaged
    file, and says so for an earlier pdjax's npz checkpoint, which cannot be resumed."""
    try:
        with open(path, "rb") as f:
            first = f.readline()
            if first.startswith(b"PK"):  # a zip file: an earlier pdjax's npz checkpoint
                raise PdjaxInputError(f"checkpoint {path} is an earlier pdjax's npz checkpoint, which this version "
                                      "cannot resume: remove it or drop --resume")
            header = json.loads(first)
            if not isinstance(header, dict) or header.get("format") != CHECKPOINT_FORMAT:
                raise ValueError("not a pdjax checkpoint")
            meta, names = header["meta"], header["trees"]
            if not isinstance(meta, dict) or not {"config_hash", "done", "current"} <= set(meta):
                raise ValueError("its record lacks config_hash, done or current")
            if not isinstance(names, list) or not set(names) <= set(templates):
                raise ValueError(f"it holds trees {names}, not a subset of {sorted(templates)}")
            trees = eqx.tree_deserialise_leaves(f, {name: templates[name] for name in names})
            if f.read(1):
                raise ValueError("data follows its last leaf")
        for name, tree in trees.items():
            for leaf in jax.tree.leaves(tree):
                a = np.asarray(leaf)
                if a.dtype.kind in "fc" and np.any(np.isnan(a)):  # (L-BFGS keeps inf in its state)
                    raise ValueError(f"{name} holds NaN")
        if not isinstance(meta["done"], list) or any(f"done{i}" not in trees for i in range(len(meta["done"]))):
            raise ValueError("a finished run's design is missing")
        current = meta["current"]
        if current is not None and not ({"design", "state"} <= set(trees) and isinstance(current, dict)
                                        and isinstance(current.get("index"), int)
                                        and isinstance(current.get("history"), list)):
            raise ValueError("the run in progress is incomplete")
    except PdjaxInputError:
        raise
    except (OSError, EOFError, KeyError, ValueError, TypeError, RuntimeError) as exc:
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise PdjaxInputError(f"checkpoint {path} is corrupt ({reason}): remove it or drop --resume") from None
    return meta, trees


def run(space: AbstractDesignSpace, objective, materials=("tungsten_carbide",), method="adam", steps=30,
        num_starts=2, seed=0, learning_rate=0.1, start_scale=1.0, checkpoint=None, checkpoint_every=5,
        resume=False, config=None, progress=print, stop_after=None):
    """Optimise ``objective`` = ``(value_fn, sense)`` over ``space`` for every material in
    ``materials``, from ``num_starts`` starts each (``space.starts``), ``steps`` iterations
    of ``method`` ("adam" or "lbfgs").

    With ``checkpoint`` (a file path) the whole study state is written atomically every
    ``checkpoint_every`` steps and at the end of each run; ``resume=True`` continues from it
    (its ``config`` hash must match) and reaches the same result as an uninterrupted run.
    ``stop_after`` (total steps, for tests) stops early as an interruption would.
    **Returns** ``{"runs": [...], "best": {...}}`` where each run has ``material``, ``start``,
    ``history`` (loss per step), ``design`` (the space's unconstrained design), ``loss``;
    ``None`` when ``stop_after`` stopped it.
    """
    value_fn, sense = objective
    loss_fn = loss_from(value_fn, sense)
    optimiser, step, final_loss = make_step(space, loss_fn, method, learning_rate, key=objective)
    for name in materials:
        space.check_budget(name)
    plan = [(name, k) for name in materials for k in range(num_starts)]
    inits = space.starts(num_starts, seed, start_scale)
    chash = io.config_hash(config or {})
    done, current = [], None  # finished runs; (index, design, state, history) of the one in progress
    if resume and checkpoint and os.path.exists(checkpoint):
        template = inits[0]
        templates = {"design": template, "state": optimiser.init(template)}
        templates.update({f"done{i}": template for i in range(len(plan))})
        meta, trees = load_checkpoint(checkpoint, templates)
        if meta["config_hash"] != chash:
            raise PdjaxInputError(f"checkpoint {checkpoint} was written by another configuration "
                                  f"(hash {meta['config_hash']} != {chash}): remove it or drop --resume")
        done = [dict(r, design=trees[f"done{i}"]) for i, r in enumerate(meta["done"])]
        if meta["current"] is not None:
            current = (meta["current"]["index"], trees["design"], trees["state"], meta["current"]["history"])
        progress(f"resumed from {checkpoint}: {len(done)} run(s) done"
                 + (f", run {current[0] + 1} at step {len(current[3])}" if current else ""))
    elif resume:
        progress(f"no checkpoint at {checkpoint}: starting from the beginning")
    total = 0
    clock = time.time()

    def write(cur):
        if not checkpoint:
            return
        meta = {"config_hash": chash, "done": [{k: v for k, v in r.items() if k != "design"} for r in done],
                "current": None if cur is None else {"index": cur[0], "history": cur[3]}}
        trees = {f"done{i}": r["design"] for i, r in enumerate(done)}
        if cur is not None:
            trees.update(design=cur[1], state=cur[2])
        save_checkpoint(checkpoint, meta, trees)

    for index in range(len(done), len(plan)):
        name, k = plan[index]
        material = as_material(name)
        if current is not None and current[0] == index:
            _, design, state, history = current
        else:
            design, history = inits[k], []
            state = optimiser.init(design)
        while len(history) < steps:
            if stop_after is not None and total >= stop_after:
                write((index, design, state, history))
                return None
            design, state, value = step(design, state, material)
            history.append(float(value))
            total += 1
            progress(f"[{name} start {k + 1}/{num_starts}] step {len(history):3d}/{steps}  loss {history[-1]:+.6f}  "
                     f"{time.time() - clock:6.1f} s")
            if len(history) % checkpoint_every == 0 and len(history) < steps:
                write((index, design, state, history))
        final = float(final_loss(design, material))
        done.append({"material": name, "start": k, "history": history, "loss": final, "design": design})
        current = None
        write(None)
    best = min(done, key=lambda r: r["loss"] if math.isfinite(r["loss"]) else math.inf)
    return {"runs": done, "best": best}


__all__ = ["CHECKPOINT_FORMAT", "load_checkpoint", "make_optimiser", "make_step", "run", "save_checkpoint"]
