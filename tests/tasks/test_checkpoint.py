"""The optimiser's checkpoint: a damaged file is one clear error, a sound one round-trips; the
optimiser's step skips a non-finite loss or gradient."""

import json
import zipfile

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pdjax._validate import PdjaxInputError
from pdjax.tasks.design.driver import CHECKPOINT_FORMAT, load_checkpoint, make_optimiser, make_step, save_checkpoint

DESIGN = {"d": jnp.array([0.1, 0.2, 0.3])}


def templates(method):
    state = make_optimiser(method, 0.1).init(DESIGN)
    return {"design": DESIGN, "state": state, "done0": DESIGN}, state


def write(path, method="lbfgs", meta=None, design=DESIGN):
    _, state = templates(method)
    meta = {"config_hash": "abc", "done": [], "current": {"index": 0, "history": [1.0]}} if meta is None else meta
    save_checkpoint(str(path), meta, {"design": design, "state": state})


def _stepped_state(method):
    """The optimiser's state after two steps on a quadratic (no longer its initial values)."""
    optimiser, state, design = make_optimiser(method, 0.1), templates(method)[1], DESIGN

    def f(d):
        return jnp.sum((d["d"] - 1.0) ** 2)

    for _ in range(2):
        value, grad = jax.value_and_grad(f)(design)
        updates, state = optimiser.update(grad, state, design, value=value, grad=grad, value_fn=f)
        design = jax.tree.map(lambda a, b: a + b, design, updates)
    return design, state


@pytest.mark.parametrize("method", ["adam", "lbfgs"])
def test_a_sound_checkpoint_round_trips(tmp_path, method):
    """Every leaf, shape and dtype comes back as written, after steps and before any (when
    L-BFGS's line-search state holds inf: that is not damage)."""
    path = tmp_path / "c.npz"
    meta = {"config_hash": "abc", "done": [{"loss": 0.5, "history": [1.0, float("nan")]}],
            "current": {"index": 1, "history": [2.0]}}
    for design, state in (_stepped_state(method), (DESIGN, templates(method)[1])):
        save_checkpoint(str(path), meta, {"design": design, "state": state, "done0": DESIGN})
        loaded_meta, trees = load_checkpoint(str(path), templates(method)[0])
        assert json.dumps(loaded_meta) == json.dumps(meta)
        assert sorted(trees) == ["design", "done0", "state"]
        for name, tree in (("design", design), ("state", state), ("done0", DESIGN)):
            assert jax.tree.structure(trees[name]) == jax.tree.structure(tree)
            for a, b in zip(jax.tree.leaves(trees[name]), jax.tree.leaves(tree)):
                assert np.asarray(a).dtype == np.asarray(b).dtype
                np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    if method == "lbfgs":
        assert any(np.any(np.isinf(np.asarray(a))) for a in jax.tree.leaves(trees["state"]))


def _truncated(path):
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _empty(path):
    path.write_bytes(b"")


def _text(path):
    path.write_text("not a checkpoint\n")


def _wrong_shape(path):
    write(path, design={"d": jnp.zeros(5)})


def _nan(path):
    write(path, design={"d": jnp.full(3, jnp.nan)})


def _no_meta(path):
    path.write_text(json.dumps({"format": CHECKPOINT_FORMAT, "trees": []}) + "\n")


def _other_format(path):
    data = path.read_bytes()
    path.write_bytes(data.replace(CHECKPOINT_FORMAT.encode(), b"pdjax-checkpoint-9", 1))


def _trailing_data(path):
    with open(path, "ab") as f:
        np.save(f, np.zeros(3))


def _wrong_dtype(path):
    write(path, design={"d": jnp.array([1, 2, 3], dtype=jnp.int32)})


def _other_method(path):
    write(path, method="adam")  # loaded with L-BFGS's templates: another state tree


def _unknown_tree(path):
    save_checkpoint(str(path), {"config_hash": "abc", "done": [], "current": None}, {"other": DESIGN})


def _foreign_meta(path):
    write(path, meta={"config_hash": "abc"})


def _missing_done(path):
    write(path, meta={"config_hash": "abc", "done": [{"loss": 1.0}], "current": None})


@pytest.mark.parametrize("damage", [_truncated, _empty, _text, _wrong_shape, _nan, _no_meta, _foreign_meta,
                                    _missing_done, _other_format, _trailing_data, _wrong_dtype, _other_method,
                                    _unknown_tree])
def test_a_damaged_checkpoint_is_one_clear_error(tmp_path, damage):
    path = tmp_path / "c.npz"
    write(path)
    damage(path)
    with pytest.raises(PdjaxInputError) as info:
        load_checkpoint(str(path), templates("lbfgs")[0])
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"checkpoint {path} is corrupt (") and message.endswith(
        "): remove it or drop --resume"), message


def test_an_earlier_npz_checkpoint_is_refused_clearly(tmp_path):
    path = tmp_path / "c.npz"
    meta = {"config_hash": "abc", "done": [], "current": None}
    np.savez(path, meta=np.asarray(json.dumps(meta)), **{"design/0": np.zeros(3)})
    assert zipfile.is_zipfile(path)
    with pytest.raises(PdjaxInputError, match=r"is an earlier pdjax's npz checkpoint, .*: remove it or drop --resume"):
        load_checkpoint(str(path), templates("lbfgs")[0])


class _Identity:
    """A design space whose outputs are the design itself (``make_step`` uses only ``evaluate``)."""

    def evaluate(self, design, material):
        return design["d"]


def _loss(x):
    """A quadratic, NaN with a zero (finite) gradient past x₀ = 1 and NaN with a NaN gradient
    past x₀ = 2."""
    value = jnp.sum((x - 0.5) ** 2) + jnp.sqrt(2.0 - x[0])
    return jnp.where(x[0] > 1.0, jnp.nan, value)


@pytest.mark.parametrize("method", ["adam", "lbfgs"])
@pytest.mark.parametrize("start", [1.5, 3.0], ids=["nan-loss", "nan-gradient"])
def test_a_non_finite_step_leaves_design_and_state_unchanged(method, start):
    """A finite step moves the design; one with a NaN loss (finite or NaN gradient) keeps the
    design and the optimiser's inner state bit for bit, reports NaN and counts the skip."""
    optimiser, step, _ = make_step(_Identity(), _loss, method, 0.1)
    design = {"d": jnp.array([0.1, 0.2, 0.3])}
    state = optimiser.init(design)
    moved, state, value = step(design, state, None)
    assert np.isfinite(value) and np.any(np.asarray(moved["d"]) != np.asarray(design["d"]))
    bad = {"d": moved["d"].at[0].set(start)}
    if method == "lbfgs":  # its state holds the loss and gradient at its own design: start afresh
        state = optimiser.init(bad)
    kept, new_state, value = step(bad, state, None)
    assert np.isnan(value)
    np.testing.assert_array_equal(np.asarray(kept["d"]), np.asarray(bad["d"]))
    for a, b in zip(jax.tree.leaves(new_state.inner_state), jax.tree.leaves(state.inner_state)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert int(new_state.total_notfinite) == 1 and not bool(new_state.last_finite)
