"""Ahead-of-time entries of the command line (``pdjax.app.aot``): keyed by options and source,
read back only whole, never written half."""

import os

import jax
import jax.numpy as jnp
import numpy as np

from pdjax.app import aot


def _f(x):
    return {"y": jnp.sin(x) * jnp.sum(x), "none": None}


def test_an_entry_round_trips_and_equals_the_jit_result(tmp_path):
    x = jnp.linspace(0.0, 1.0, 5)
    stem = aot.entry(str(tmp_path), "f", {"a": 1})
    exported = aot.save(stem, {"bands": [[1.0, 2.0]]}, _f, x)
    assert exported is not None
    record, loaded = aot.load(stem)
    assert record == {"bands": [[1.0, 2.0]]}
    out = loaded.call(x + 1.0)  # an input, not a constant: new values go through
    np.testing.assert_allclose(out["y"], jax.jit(_f)(x + 1.0)["y"], rtol=1e-15)
    assert out["none"] is None
    assert sorted(p.name for p in tmp_path.iterdir()) == [os.path.basename(stem) + s for s in (".jaxexport", ".json")]


def test_the_key_follows_options_and_source(tmp_path, monkeypatch):
    folder = str(tmp_path)
    assert aot.entry(folder, "damping", {"packing": 0.9}) == aot.entry(folder, "damping", {"packing": 0.9})
    assert aot.entry(folder, "damping", {"packing": 0.9}) != aot.entry(folder, "damping", {"packing": 1.0})
    assert aot.entry(folder, "damping", {"packing": 0.9}) != aot.entry(folder, "other", {"packing": 0.9})
    before = aot.entry(folder, "damping", {"packing": 0.9})
    monkeypatch.setattr(aot, "fingerprint", lambda: "other source")
    assert aot.entry(folder, "damping", {"packing": 0.9}) != before


def test_the_fingerprint_reads_pdjax_sources():
    digest = aot.fingerprint()
    assert len(digest) == 64 and digest == aot.fingerprint()


def test_a_damaged_or_partial_entry_is_not_used(tmp_path):
    x = jnp.ones(3)
    stem = aot.entry(str(tmp_path), "f", {})
    aot.save(stem, {}, _f, x)
    data = open(stem + ".jaxexport", "rb").read()
    open(stem + ".jaxexport", "wb").write(data[: len(data) // 2])  # truncated
    assert aot.load(stem) is None
    open(stem + ".jaxexport", "wb").write(b"\0" * 64)  # foreign bytes
    assert aot.load(stem) is None
    os.remove(stem + ".json")
    assert aot.load(stem) is None
    assert aot.load(str(tmp_path / "missing")) is None


def test_a_function_with_a_host_callback_is_not_exported(tmp_path):
    def noisy(x):
        jax.debug.print("x {}", x)
        return x * 2.0

    stem = aot.entry(str(tmp_path), "noisy", {})
    assert aot.save(stem, {}, noisy, jnp.ones(2)) is None
    assert list(tmp_path.iterdir()) == []


def test_an_unwritable_folder_still_returns_the_function(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    stem = str(blocker / "f-entry")  # its folder is a file: nothing can be written there
    exported = aot.save(stem, {}, _f, jnp.ones(2))
    assert exported is not None and blocker.read_text() == ""
