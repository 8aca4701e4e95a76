"""pdjax._linalg's LAPACK-free solves: still needed while jaxlib's batched LAPACK wedges the CPU
thread pool. A child process pinned to two CPUs (so XLA's intra-op pool has two workers on any
machine) runs a batched complex solve on two forced host devices under ``shard_map``, as
``tasks.scale`` does, with a watchdog: no progress for 3 s is the wedge (futex waits, no CPU)."""

import os
import signal
import subprocess
import sys

import pytest

PROBE = r"""
import os, sys, threading, time
os.sched_setaffinity(0, sorted(os.sched_getaffinity(0))[:2])
os.environ["XLA_FLAGS"] = "--xla_force_host_platform_device_count=2"
import jax, jax.numpy as jnp
import numpy as np
jax.config.update("jax_enable_x64", True)
from pdjax import _linalg
P = jax.sharding.PartitionSpec
mesh = jax.make_mesh((2,), ("batch",))
n = int(sys.argv[3])
shape = (2 * 32768, n, n)  # large enough for jaxlib to split each device's batch over the pool
rng = np.random.default_rng(0)
a = rng.standard_normal(shape) + 1j * rng.standard_normal(shape) + 4 * np.eye(n)
b = rng.standard_normal(shape[:-1]) + 0j
sharding = jax.sharding.NamedSharding(mesh, P("batch"))
a_dev, b_dev = jax.device_put(a, sharding), jax.device_put(b, sharding)
solve = {"lapack": lambda a, b: jnp.linalg.solve(a, b[..., None])[..., 0],
         "plain": lambda a, b: _linalg.solve(a, b, plain=True)}[sys.argv[1]]
solve = jax.jit(jax.shard_map(solve, mesh=mesh, in_specs=(P("batch"), P("batch")), out_specs=P("batch")))
solve = solve.lower(a_dev, b_dev).compile()
calls = [0]

def watchdog():
    last, since = -1, time.monotonic()
    while True:
        time.sleep(0.1)
        if calls[0] != last:
            last, since = calls[0], time.monotonic()
        elif time.monotonic() - since > 3.0:
            print(f"wedged after {calls[0]} calls", flush=True)
            os._exit(3)

threading.Thread(target=watchdog, daemon=True).start()
for _ in range(int(sys.argv[2])):
    x = solve(a_dev, b_dev).block_until_ready()
    calls[0] += 1
k = [0, 12345, shape[0] - 1]
error = np.max(np.abs(np.einsum("kij,kj->ki", a[k], np.asarray(x)[k]) - b[k]))
print(f"finished {calls[0]} calls, residual {error:.1e}", flush=True)
"""


class Wedged(Exception):
    """The batched solve stopped making progress."""


def _probe(which, calls, n, timeout=20):
    """Run ``PROBE`` (``calls`` solves of 65536 n×n systems); **returns** its output when it
    finished, **raises** ``Wedged`` when it hung."""
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    proc = subprocess.Popen([sys.executable, "-c", PROBE, which, str(calls), str(n)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:  # the watchdog should have ended it: end its whole group
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        raise Wedged(f"no result in {timeout} s") from None
    if proc.returncode == 3:
        raise Wedged(out.strip())
    assert proc.returncode == 0 and "finished" in out, f"the probe itself failed:\n{err[-3000:]}"
    return out


needs_two_cpus = pytest.mark.skipif(not hasattr(os, "sched_getaffinity") or len(os.sched_getaffinity(0)) < 2,
                                    reason="the wedge needs two CPUs (Linux affinity) for XLA's thread pool")


@needs_two_cpus
@pytest.mark.xfail(raises=Wedged, strict=True,
                   reason="jaxlib's batched LAPACK (ParallelBatchMap) wedges the CPU thread pool when two calls "
                          "overlap, so pdjax._linalg keeps LAPACK-free solves. An XPASS here means this jax no "
                          "longer hangs: drop _linalg's workaround (solve's plain LU, lstsq3) and this test")
def test_batched_lapack_on_two_devices_does_not_wedge():
    out = _probe("lapack", 20, 8)
    assert float(out.split("residual")[1]) < 1e-10


@needs_two_cpus
def test_the_lapack_free_solve_does_not_wedge():
    """The same probe through ``_linalg.solve(plain=True)`` finishes, with the right solution: the
    probe tells a wedge from a working solve (4×4 systems: the unrolled LU compiles in ~1 s)."""
    out = _probe("plain", 3, 4)
    assert float(out.split("residual")[1]) < 1e-10

