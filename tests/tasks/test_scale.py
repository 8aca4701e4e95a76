"""Scale-out (pdjax.tasks.scale): chunked == unchunked, sharded over two forced host devices ==
one device, and two processes under jax.distributed == one process."""

import json
import os
import socket
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import helpers

from pdjax.tasks import calibration, scale

ROOT = str(helpers.ROOT)
#: Reduced grid (mode 1 only, ~630 lines) keeps these tests to seconds.
TOP_HZ = 800.0
DIAMETERS = [1e-4, 3e-4, 5e-4]
PACKINGS = [0.5, 0.9, 1.0]
#: A batch's size changes how XLA vectorises it, so results agree to rounding (~1e-12), not bitwise.
RTOL = 1e-10


@pytest.fixture(scope="module")
def problem():
    return scale.Problem.paper(top_hz=TOP_HZ)


@pytest.fixture(scope="module")
def unchunked(problem):
    """One jit(vmap) over all designs on the default device."""
    return np.asarray(scale.predict_batch(calibration.load(), problem, DIAMETERS, PACKINGS))


def _env():
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env.pop("XLA_FLAGS", None)
    return env


def test_reduced_problem_keeps_only_whole_bands(problem):
    assert len(problem.bands[0]) == 1 and problem.bands[1][0] <= TOP_HZ
    assert scale.Problem.paper(top_hz=TOP_HZ) is problem  # cached: compiled functions are reused


def test_chunked_equals_unchunked(problem, unchunked):
    assert unchunked.shape == (3, 3, 1) and np.all(np.isfinite(unchunked)) and np.all(unchunked > 0)
    for chunk in (1, 2, 8):  # 8 > designs: one padded chunk
        z = scale.evaluate(DIAMETERS, PACKINGS, problem=problem, chunk=chunk, sharded=False)
        np.testing.assert_allclose(z, unchunked, rtol=RTOL, atol=0)
    z = scale.evaluate(DIAMETERS, PACKINGS, problem=problem, chunk=2)  # sharded over this process's device(s)
    np.testing.assert_allclose(z, unchunked, rtol=RTOL, atol=0)


def test_evaluate_rejects_bad_designs(problem):
    with pytest.raises(ValueError, match="particle diameter"):
        scale.evaluate([1e-2], [0.9], problem=problem)
    with pytest.raises(ValueError, match="equal-length"):
        scale.evaluate([1e-4, 2e-4], [0.9], problem=problem)


SHARDED = textwrap.dedent(f"""
    import json, os
    os.environ["XLA_FLAGS"] = "--xla_force_host_platform_device_count=2"
    import jax
    import numpy as np
    import pdjax
    from pdjax.tasks import calibration, scale
    assert len(jax.devices()) == 2, jax.devices()
    problem = scale.Problem.paper(top_hz={TOP_HZ})
    d, p = {DIAMETERS}, {PACKINGS}
    closure = calibration.load()
    # spies on public names: where evaluate places the designs, and the designs each shard's
    # batched call sees (traced once, inside the sharded function)
    placed, shards, device_put, batched = [], [], jax.device_put, scale.batched
    def put(x, *args, **kwargs):
        y = device_put(x, *args, **kwargs)
        placed.append(len(y.sharding.device_set))
        return y
    def spy(c, problem, d, p):
        shards.append(list(d.shape))
        return batched(c, problem, d, p)
    jax.device_put, scale.batched = put, spy
    sharded = scale.evaluate(d, p, closure, problem, chunk=2)  # 2 chunks of 2 designs, one per device
    jax.device_put, scale.batched = device_put, batched
    single = np.asarray(scale.predict_batch(closure, problem, d, p))
    print(json.dumps({{"devices": len(jax.devices()), "placed_on": placed, "shards": shards,
                      "sharded": sharded.tolist(), "single": single.tolist()}}))
""")


def test_sharded_over_two_forced_devices_equals_single_device(unchunked):
    run = subprocess.run([sys.executable, "-c", SHARDED], capture_output=True, text=True, env=_env(), timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    out = json.loads(run.stdout.strip().splitlines()[-1])
    # each chunk's designs and packings placed over both devices; one design per shard
    assert out["devices"] == 2 and out["placed_on"] == [2] * 4 and out["shards"] == [[1]], out
    np.testing.assert_allclose(out["sharded"], out["single"], rtol=RTOL, atol=0)
    np.testing.assert_allclose(out["sharded"], unchunked, rtol=RTOL, atol=0)


WORKER = textwrap.dedent(f"""
    import json, sys
    import jax
    pid, port = int(sys.argv[1]), sys.argv[2]
    jax.distributed.initialize(coordinator_address="127.0.0.1:" + port, num_processes=2, process_id=pid)
    import pdjax
    from pdjax.tasks import scale
    assert jax.process_count() == 2 and len(jax.devices()) == 2 and len(jax.local_devices()) == 1
    z = scale.evaluate({DIAMETERS}, {PACKINGS}, problem=scale.Problem.paper(top_hz={TOP_HZ}), chunk=2)
    print(json.dumps(z.tolist()))
    jax.distributed.shutdown()
""")


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_two_processes_with_jax_distributed_equal_one_process(unchunked):
    port = str(_free_port())
    procs = [subprocess.Popen([sys.executable, "-c", WORKER, str(i), port], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, env=_env()) for i in range(2)]
    outs = []
    try:
        for proc in procs:
            stdout, stderr = proc.communicate(timeout=600)
            assert proc.returncode == 0, stderr[-3000:]
            outs.append(np.array(json.loads(stdout.strip().splitlines()[-1])))
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
    np.testing.assert_array_equal(outs[0], outs[1])  # every process gets every result
    np.testing.assert_allclose(outs[0], unchunked, rtol=RTOL, atol=0)


def test_plain_lu_solve_equals_lapack_with_gradients():
    import jax
    import jax.numpy as jnp

    from pdjax import _linalg

    rng = np.random.default_rng(1)
    a = jnp.asarray(rng.normal(size=(50, 8, 8)) + 1j * rng.normal(size=(50, 8, 8)))
    b = jnp.asarray(rng.normal(size=(50, 8)) + 0j)
    ref = jnp.linalg.solve(a, b[..., None])[..., 0]
    np.testing.assert_allclose(_linalg.solve(a, b, plain=True), ref, rtol=1e-10, atol=1e-13)
    lu, perm = _linalg.lu_factor(a)
    np.testing.assert_allclose(_linalg.lu_solve(lu, perm, b, transpose=True),
                               jnp.linalg.solve(jnp.swapaxes(a, 1, 2), b[..., None])[..., 0], rtol=1e-10, atol=1e-13)

    def loss(solver):
        return lambda a, b: jnp.sum(jnp.abs(solver(a, b)) ** 2)

    plain = jax.grad(loss(lambda a, b: _linalg.solve(a, b, plain=True)), argnums=(0, 1))(a, b)
    lapack = jax.grad(loss(lambda a, b: jnp.linalg.solve(a, b[..., None])[..., 0]), argnums=(0, 1))(a, b)
    for p, q in zip(plain, lapack):
        np.testing.assert_allclose(p, q, rtol=1e-9, atol=1e-12 * float(jnp.max(jnp.abs(q))))
    m, y = jnp.asarray(rng.normal(size=(40, 3))), jnp.asarray(rng.normal(size=40))
    np.testing.assert_allclose(_linalg.lstsq3(m, y), jnp.linalg.lstsq(m, y)[0], rtol=1e-12, atol=1e-14)
