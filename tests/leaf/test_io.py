"""Result files are written atomically: a run killed part-way leaves the old file or the
new one, never a torn one."""

import json
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from pdjax import io

WRITER = textwrap.dedent("""
    import sys
    from pdjax import io
    path, size = sys.argv[1], int(sys.argv[2])
    print("ready", flush=True)
    io.write_text(path, "x" * size)
""")


def test_atomic_write_survives_a_kill_mid_write(tmp_path):
    target = tmp_path / "result.txt"
    io.write_text(target, "old\n")
    for delay in (0.05, 0.2, 0.5):
        proc = subprocess.Popen([sys.executable, "-c", WRITER, str(target), str(400_000_000)], stdout=subprocess.PIPE,
                                text=True)
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(delay)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        content = target.read_bytes()
        assert content == b"old\n" or content == b"x" * 400_000_000, f"torn file after kill at {delay} s"
    for leftover in tmp_path.glob(".tmp-*"):  # a killed writer may leave its hidden temporary file
        leftover.unlink()


def test_json_results_carry_version_config_and_hash(tmp_path):
    config = {"a": 1, "b": [1, 2]}
    io.write_json(tmp_path / "r.json", {**io.provenance(config), "value": 3})
    data = json.loads((tmp_path / "r.json").read_text())
    assert data["pdjax_version"] and data["config"] == config
    assert data["config_hash"] == io.config_hash({"b": [1, 2], "a": 1})  # order-independent
    assert io.config_hash(config) != io.config_hash({"a": 2, "b": [1, 2]})


@pytest.mark.slow
def test_killed_cli_run_leaves_no_torn_result(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "pdjax.app.cli", "simulate", "--empty", "--num-modes", "3", "--duration", "0.2",
           "--quiet", "--out", str(out)]
    start = time.time()
    subprocess.run(cmd, check=True, capture_output=True)
    runtime = time.time() - start
    old = {p.name: p.read_bytes() for p in out.iterdir()}
    for fraction in (0.7, 0.9):
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(fraction * runtime)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        for name, before in old.items():
            now = (out / name).read_bytes()
            if name.endswith(".json"):
                json.loads(now)  # complete JSON, old or new
            elif name.endswith(".csv"):
                assert now.count(b"\n") == before.count(b"\n"), f"{name} has a different row count: torn"
            assert len(now) > 0


def test_provenance_version_is_the_installed_distributions():
    import importlib.metadata

    assert io.provenance({})["pdjax_version"] == io.version() == importlib.metadata.version("pdjax")


@pytest.mark.parametrize("text, needle", [
    ("a = " + "[" * 5000 + "]" * 5000 + "\n", "nested too deeply"),
    ("a = " + "{b = " * 5000 + "1" + "}" * 5000 + "\n", "nested too deeply"),
    ("a = [\n", "malformed TOML"),
])
def test_read_toml_errors_are_one_input_error(tmp_path, text, needle):
    from pdjax._validate import PdjaxInputError

    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(PdjaxInputError) as info:
        io.read_toml(path)
    assert needle in str(info.value) and str(path) in str(info.value) and "\n" not in str(info.value)
    with pytest.raises(PdjaxInputError, match="cannot read"):
        io.read_toml(tmp_path / "missing.toml")


def test_staged_files_wait_for_the_folder_lock_and_appear_together(tmp_path):
    """Two writers of one folder: the later set replaces the earlier whole, never file by file."""
    import threading

    out = tmp_path / "out"
    done = threading.Event()

    def writer():
        with io.staged_folder(str(out)) as stage:
            for name in ("a.txt", "b.txt"):
                io.write_text(f"{stage}/{name}", "new")
        done.set()

    with io.folder_lock(str(out)):  # another process moving its set in
        thread = threading.Thread(target=writer)
        thread.start()
        time.sleep(0.3)
        assert not done.is_set() and not (out / "a.txt").exists()
    thread.join(10)
    assert done.is_set() and (out / "a.txt").read_text() == (out / "b.txt").read_text() == "new"
    assert sorted(p.name for p in out.iterdir()) == ["a.txt", "b.txt"]  # no staging left


def test_a_failed_stage_leaves_nothing(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(OSError):
        with io.staged_folder(str(out)) as stage:
            io.write_text(f"{stage}/a.txt", "x")
            raise OSError(28, "No space left on device")
    assert list(out.iterdir()) == []
