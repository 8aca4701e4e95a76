"""The optimiser's checkpoint: a damaged file is one clear error, a sound one round-trips."""

import zipfile

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pdjax._validate import PdjaxInputError
from pdjax.tasks.design.driver import load_checkpoint, make_optimiser, save_checkpoint

DESIGN = {"d": jnp.array([0.1, 0.2, 0.3])}


def templates(method):
    state = make_optimiser(method, 0.1).init(DESIGN)
    return {"design": DESIGN, "state": state, "done0": DESIGN}, state


def write(path, method="lbfgs", meta=None, design=DESIGN):
    _, state = templates(method)
    meta = {"config_hash": "abc", "done": [], "current": {"index": 0, "history": [1.0]}} if meta is None else meta
    save_checkpoint(str(path), meta, {"design": design, "state": state})


@pytest.mark.parametrize("method", ["adam", "lbfgs"])
def test_a_sound_checkpoint_round_trips(tmp_path, method):
    """L-BFGS keeps inf in its line-search state: that is not damage."""
    path = tmp_path / "c.npz"
    write(path, method)
    meta, trees = load_checkpoint(str(path), templates(method)[0])
    assert meta["current"]["history"] == [1.0]
    for a, b in zip(jax.tree.leaves(trees["state"]), jax.tree.leaves(templates(method)[1])):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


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
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("other.npy", b"")


def _foreign_meta(path):
    write(path, meta={"config_hash": "abc"})


def _missing_done(path):
    write(path, meta={"config_hash": "abc", "done": [{"loss": 1.0}], "current": None})


@pytest.mark.parametrize("damage", [_truncated, _empty, _text, _wrong_shape, _nan, _no_meta, _foreign_meta,
                                    _missing_done])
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
