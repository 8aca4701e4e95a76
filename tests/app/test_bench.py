"""``pdjax bench`` (quick mode writes the documented JSON) and the CLI's persistent
compilation cache (location, switch, and that the calibrated route's executable is stored)."""

import json
import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import helpers

from pdjax.app import cache
from pdjax._validate import check_range, traced_checks
from pdjax.app.bench import PORTS
from pdjax.app.cli import main

ROOT = str(helpers.ROOT)
SECTIONS = {"single": {"compile_s", "run_s"}, "sweep": {"configurations", "predictions", "compile_s", "run_s"},
            "gradient": {"forward_s", "gradient_s", "ratio", "ratio_blocks", "lu_route"},
            "memory": {"plain", "checkpoint"}, "numpy": {*PORTS, "best_straightforward"},
            "time_domain": {"steps_per_s", "sim_s_per_wall_s"}, "cli": {"bare_jax_s", "damping"},
            "scaling": {"rows"}}


def test_cache_dir_location(monkeypatch):
    monkeypatch.delenv("PDJAX_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", "/x/cache")
    assert cache.cache_dir() == os.path.join("/x/cache", "pdjax", "jax")
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", "/home/u")
    assert cache.cache_dir() == os.path.join("/home/u", ".cache", "pdjax", "jax")
    monkeypatch.setenv("PDJAX_CACHE_DIR", "/elsewhere")
    assert cache.cache_dir() == "/elsewhere"


def test_cache_switch(monkeypatch):  # PDJAX_NO_CACHE: the CLI's cache.enable asks this
    monkeypatch.delenv("PDJAX_NO_CACHE", raising=False)
    assert not cache.disabled() and cache.disabled(True)
    for value, off in (("1", True), ("yes", True), ("0", False), ("", False)):
        monkeypatch.setenv("PDJAX_NO_CACHE", value)
        assert cache.disabled() is off
    monkeypatch.setenv("PDJAX_NO_CACHE", "1")
    assert cache.enable() is None  # what the CLI calls first: no cache folder is set up


def test_traced_checks_nan_mode_has_no_callback_and_is_restored():
    def f(x):
        return check_range(x, "x", 0.0, 1.0)

    with pytest.raises(Exception, match="x is outside the allowed range"):
        jax.block_until_ready(jax.jit(f)(jnp.asarray(2.0)))
    assert traced_checks() == "default"
    try:
        traced_checks("nan")
        g = jax.jit(lambda x: check_range(x, "x", 0.0, 1.0))
        assert np.isnan(float(g(jnp.asarray(2.0)))) and float(g(jnp.asarray(0.5))) == 0.5
        assert "callback" not in g.lower(jnp.asarray(0.5)).as_text()
    finally:
        traced_checks("default")
    with pytest.raises(ValueError, match="traced_checks mode"):
        traced_checks("off")


def _cli(args, env_extra):
    env = {k: v for k, v in os.environ.items() if k not in ("PDJAX_NO_CACHE", "PDJAX_CACHE_DIR")}
    env.update(env_extra, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "pdjax.app.cli", *args], capture_output=True, text=True, env=env,
                          timeout=600)


def test_cli_cache_is_used_and_switched_off(tmp_path):
    used, off = tmp_path / "used", tmp_path / "off"
    args = ["damping", "--diameter-mm", "0.3", "--packing", "0.9", "--json"]
    first = _cli(args, {"PDJAX_CACHE_DIR": str(used)})
    assert first.returncode == 0, first.stderr[-2000:]
    names = os.listdir(used)
    # the calibrated route is exported ahead of time (pdjax.app.aot) and its executable stored:
    # no host callback blocks either
    entries = [n for n in names if n.startswith("damping-") and n.endswith(".jaxexport")]
    assert len(entries) == 1, names
    assert any(n.startswith("jit_call_exported") for n in names), names
    second = _cli(args, {"PDJAX_CACHE_DIR": str(used)})  # from the entry, not traced
    assert second.returncode == 0
    assert sorted(os.listdir(used)) == sorted(names)  # nothing new was made
    with open(used / entries[0], "r+b") as f:  # a damaged entry is rebuilt, not used
        f.truncate(100)
    third = _cli(args, {"PDJAX_CACHE_DIR": str(used)})
    assert third.returncode == 0 and (used / entries[0]).stat().st_size > 100
    plain = _cli(["--no-cache", *args], {"PDJAX_CACHE_DIR": str(off)})
    assert plain.returncode == 0
    assert not off.exists() or not os.listdir(off)
    records = [json.loads(r.stdout) for r in (first, second, third, plain)]
    assert all(r == records[0] for r in records[1:3])  # the whole output, provenance included
    for key in ("zeta", "zeta_std", "frequency_hz"):
        assert np.allclose([m[key] for m in records[3]["modes"]], [m[key] for m in records[0]["modes"]],
                           rtol=1e-10, atol=0)
    assert records[3]["particle_mass_kg"] == records[0]["particle_mass_kg"]


def test_cli_keeps_clear_errors_with_the_cache_on(tmp_path):
    run = _cli(["damping", "--packing", "1.5"], {"PDJAX_CACHE_DIR": str(tmp_path)})
    assert run.returncode == 2
    assert "packing" in run.stderr and "allowed range" in run.stderr and "Traceback" not in run.stderr


def test_bench_quick_writes_the_documented_json(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["bench", "--quick", "--quiet", "--json", str(out)]) == 0
    record = json.loads(out.read_text())
    assert record["schema"] == "pdjax-bench/1" and record["quick"] is True
    assert {"cpu_model", "cores", "jax", "devices"} <= set(record["machine"])
    for section, fields in SECTIONS.items():
        assert fields <= set(record["results"][section]), section
    for section in ("single", "sweep", "gradient", "memory", "numpy", "time_domain", "cli"):
        assert len(record["results"][section]["load_average"]) == 3
    assert record["results"]["sweep"]["predictions"] == 27
    for port in PORTS:  # the ports give the same numbers
        assert record["results"]["numpy"][port]["max_abs_diff_zeta"] < 1e-9, port
    assert record["results"]["numpy"]["best_straightforward"] in PORTS[:3]
    assert "numpy_port_over_pdjax_single" in record["targets"]
    assert [r["designs"] for r in record["results"]["scaling"]["rows"]] == [1, 8]
    assert all(r["finite"] for r in record["results"]["scaling"]["rows"])
    assert {"target", "value", "met"} <= set(record["targets"]["gradient_over_forward"])
    cli = record["results"]["cli"]  # fresh processes: the cold run traces and compiles, the warm one loads
    assert 0 < cli["bare_jax_s"] < cli["damping"]["warm_s"] < cli["damping"]["cold_s"]
    assert cli["damping"]["warm_over_bare_jax"] == pytest.approx(cli["damping"]["warm_s"] / cli["bare_jax_s"])
    assert {"cli_warm_over_bare_jax", "cli_cold_s", "gradient_over_forward_blocks"} <= set(record["targets"])
    g = record["results"]["gradient"]  # both routes differentiate the same objective
    assert g["ratio_blocks"] == pytest.approx(g["gradient_block_s"] / g["forward_block_s"])
    for name in ("value", "d_diameter", "d_packing"):
        assert abs(g[name] / g["lu_route"][name] - 1) < 1e-7, (name, g[name], g["lu_route"][name])
    table = (tmp_path / "bench.md").read_text()
    assert "| target | value | met |" in table and table in capsys.readouterr().out
