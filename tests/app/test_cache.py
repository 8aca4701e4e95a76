"""The command line's compilation cache: private folders, and a clean fallback when unusable."""

import os
import stat

import jax
import pytest

from pdjax.app import cache


@pytest.fixture
def restore_jax_cache_settings():
    before = {k: getattr(jax.config, k) for k in ("jax_enable_compilation_cache", "jax_compilation_cache_dir")}
    yield
    for k, v in before.items():
        jax.config.update(k, v)


def test_cache_folders_are_private_whatever_the_umask(tmp_path):
    old = os.umask(0)
    try:
        cache._private_folder(str(tmp_path / "a" / "b" / "jax"))
    finally:
        os.umask(old)
    for folder in (tmp_path / "a", tmp_path / "a" / "b", tmp_path / "a" / "b" / "jax"):
        assert stat.S_IMODE(folder.stat().st_mode) == 0o700, oct(folder.stat().st_mode)


def test_an_unusable_cache_folder_falls_back_with_one_warning(capsys, monkeypatch, tmp_path,
                                                             restore_jax_cache_settings):
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    monkeypatch.delenv("PDJAX_NO_CACHE", raising=False)
    monkeypatch.setenv("PDJAX_CACHE_DIR", str(blocker / "jax"))  # cannot be created: a file is in the way
    assert cache.enable() is None
    assert jax.config.jax_enable_compilation_cache is False
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not usable" in err[0] and str(blocker / "jax") in err[0], err


def test_a_usable_cache_folder_is_enabled(monkeypatch, tmp_path, restore_jax_cache_settings):
    monkeypatch.delenv("PDJAX_NO_CACHE", raising=False)
    monkeypatch.setenv("PDJAX_CACHE_DIR", str(tmp_path / "c" / "jax"))
    assert cache.enable() == str(tmp_path / "c" / "jax")
    assert jax.config.jax_compilation_cache_dir == str(tmp_path / "c" / "jax")
    assert cache.active() == str(tmp_path / "c" / "jax")  # where the command line's entries go
    assert stat.S_IMODE((tmp_path / "c").stat().st_mode) == 0o700
    assert cache.enable(no_cache=True) is None and cache.active() is None


def test_a_read_only_cache_folder_falls_back_with_one_warning(capsys, monkeypatch, tmp_path,
                                                             restore_jax_cache_settings):
    """An existing folder the process may not write (root ignores chmod, so the permission check
    itself answers no): one warning, no cache, nothing raised."""
    folder = tmp_path / "ro" / "jax"
    folder.mkdir(parents=True)
    monkeypatch.delenv("PDJAX_NO_CACHE", raising=False)
    monkeypatch.setenv("PDJAX_CACHE_DIR", str(folder))
    real_access = os.access
    monkeypatch.setattr(cache.os, "access", lambda p, mode: False if str(p) == str(folder) else real_access(p, mode))
    assert cache.enable() is None
    assert jax.config.jax_enable_compilation_cache is False
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not usable" in err[0] and "not a writable folder" in err[0], err
