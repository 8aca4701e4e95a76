"""The package's layout rules, read from its source (no import of pdjax in this process).

* no import cycle among pdjax modules (lazy imports inside functions included);
* no single-underscore name of one pdjax module used from another;
* each subpackage imports only its own layer or lower ones:
  private leaf modules (``pdjax._*``, ``pdjax.io``) < ``bed`` < ``structures`` < ``model``
  < ``paper`` < ``tasks`` < ``app``;
* the dependencies pdjax imports are declared and pinned;

and, in fresh subprocesses: ``import pdjax`` changes no global state (float64 off, no
``OPENBLAS_NUM_THREADS``, neither JAX nor NumPy loaded), the library refuses to compute
without float64 with one error naming the fix, the command line switches both settings on
itself, and the API reference builds from the docstrings without a warning.
"""

import ast
import json
import os
import pathlib
import subprocess
import sys
import textwrap

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1] / "pdjax"
#: Layer of each top-level part of the package (a module or a subpackage).
LAYERS = {"bed": 1, "structures": 2, "model": 3, "paper": 4, "tasks": 5, "app": 6}


def module_name(path):
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules():
    return {module_name(p): p for p in sorted(ROOT.rglob("*.py"))}


def layer(name):
    """Layer of a pdjax module: 0 for the package's own leaf modules, None for ``pdjax`` itself."""
    parts = name.split(".")
    if len(parts) == 1:
        return None
    return LAYERS.get(parts[1], 0)


def resolve(name, known):
    """The pdjax module ``name`` denotes (a module, or the module defining an imported name)."""
    while name and name not in known:
        name = name.rpartition(".")[0]
    return name or None


def imports(path, known):
    """(imported module, names used from it, line) for every pdjax import in ``path``.

    ``from pdjax.a import b`` imports module ``pdjax.a.b`` if it exists, else name ``b`` of
    ``pdjax.a``; attribute uses ``alias._x`` of an imported module count as names used."""
    tree = ast.parse(path.read_text(), str(path))
    found, aliases = [], {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0 and (
                node.module == "pdjax" or node.module.startswith("pdjax.")):
            for a in node.names:
                sub = f"{node.module}.{a.name}"
                if sub in known:
                    found.append((sub, (), node.lineno))
                    aliases[a.asname or a.name] = sub
                else:
                    found.append((resolve(node.module, known), (a.name,), node.lineno))
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("pdjax"):
                    found.append((resolve(a.name, known), (), node.lineno))
                    if a.asname:
                        aliases[a.asname] = a.name
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases:
            found.append((aliases[node.value.id], (node.attr,), node.lineno))
    return found


@pytest.fixture(scope="module")
def graph():
    known = modules()
    return known, {name: imports(path, known) for name, path in known.items()}


def test_the_package_has_its_layers(graph):
    known, _ = graph
    assert {n.split(".")[1] for n in known if n.count(".") >= 1} >= set(LAYERS)


def test_no_import_cycle(graph):
    known, edges = graph
    deps = {m: {t for t, _, _ in e if t and t != m and t != "pdjax"} for m, e in edges.items()}
    state, stack, cycles = {}, [], []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for d in sorted(deps.get(m, ())):
            if state.get(d) == 1:
                cycles.append(stack[stack.index(d):] + [d])
            elif d not in state:
                visit(d)
        stack.pop()
        state[m] = 2

    for m in sorted(deps):
        if m not in state:
            visit(m)
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


def test_no_private_name_across_modules(graph):
    _, edges = graph
    bad = [f"{m}:{line} uses {t}.{n}" for m, e in edges.items() for t, names, line in e for n in names
           if t != m and n.startswith("_") and not n.startswith("__")]
    assert not bad, "private names used across modules:\n" + "\n".join(bad)


def test_lower_layers_never_import_higher_ones(graph):
    _, edges = graph
    bad = []
    for m, e in edges.items():
        here = layer(m)
        for t, _, line in e:
            there = None if t is None else layer(t)
            if here is not None and there is not None and there > here:
                bad.append(f"{m}:{line} (layer {here}) imports {t} (layer {there})")
            if here is not None and t == "pdjax":  # the package root re-exports: only the app may use it
                bad.append(f"{m}:{line} imports the package root; import the module that defines the name")
    assert not bad, "\n".join(bad)


def test_the_checks_can_fail(tmp_path):
    """The reader finds a private name, a cycle and an upward import in a planted package."""
    pkg = tmp_path / "pdjax"
    (pkg / "bed").mkdir(parents=True)
    (pkg / "app").mkdir()
    for f in ("__init__.py", "bed/__init__.py", "app/__init__.py"):
        (pkg / f).write_text("")
    (pkg / "bed" / "a.py").write_text("from pdjax.app.b import _hidden\n")
    (pkg / "app" / "b.py").write_text("import pdjax.bed.a\n")
    global ROOT
    saved, ROOT = ROOT, pkg
    try:
        known = modules()
        edges = {name: imports(path, known) for name, path in known.items()}
    finally:
        ROOT = saved
    assert ("pdjax.app.b", ("_hidden",)) in {(t, n) for t, n, _ in edges["pdjax.bed.a"]}
    assert layer("pdjax.bed.a") < layer("pdjax.app.b")
    assert "pdjax.bed.a" in {t for t, _, _ in edges["pdjax.app.b"]}


def _distribution(module):
    """The distribution that provides top-level ``module`` (its import name, normalised)."""
    return {"jaxlib": "jaxlib"}.get(module, module).lower().replace("_", "-")


def test_every_imported_package_is_declared_with_a_range_and_pinned():
    """Each third-party package pdjax imports (lazy imports included) is a dependency in
    pyproject.toml with a compatible range (no exact pin), and pinned exactly in requirements.lock;
    the test tools are pinned in requirements-dev.lock, which includes the runtime pins."""
    import sys
    import tomllib

    top = ROOT.parent
    project = tomllib.loads((top / "pyproject.toml").read_text())["project"]
    declared = {}
    for spec in project["dependencies"]:
        name = spec.split(">")[0].split("<")[0].split("=")[0].split("!")[0].strip().lower()
        declared[name] = spec
    assert not [s for s in declared.values() if "==" in s], "pyproject pins exactly: use ranges, pins go in the lock"
    used = set()
    for path in ROOT.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                used |= {alias.name.split(".")[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                used.add(node.module.split(".")[0])
    third_party = {m for m in used if m != "pdjax" and m not in sys.stdlib_module_names}
    missing = sorted(m for m in third_party if _distribution(m) not in declared)
    assert not missing, f"imported but not declared in pyproject.toml: {missing}"
    pins = {}
    for line in (top / "requirements.lock").read_text().splitlines():
        if "==" in line:
            name, version = line.split("==")
            pins[name.strip().lower().replace("_", "-")] = version
    assert set(declared) <= set(pins), sorted(set(declared) - set(pins))
    dev = (top / "requirements-dev.lock").read_text().splitlines()
    assert "-r requirements.lock" in dev
    dev_pins = {line.split("==")[0].lower() for line in dev if "==" in line}
    tools = {s.split(">")[0].split("<")[0].split("=")[0].strip().lower()
             for s in project["optional-dependencies"]["dev"]}
    assert tools <= dev_pins | set(pins), sorted(tools - dev_pins - set(pins))


def _bare_python(code, extra_env=None, timeout=300):
    """Run ``code`` in a fresh interpreter without the suite's process settings (float64 and
    ``OPENBLAS_NUM_THREADS``, which tests/conftest.py sets); **returns** the completed process."""
    env = {k: v for k, v in os.environ.items() if k not in ("JAX_ENABLE_X64", "OPENBLAS_NUM_THREADS")}
    env.update(extra_env or {})
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, env=env,
                          timeout=timeout, cwd=ROOT.parent)


def _last_json(proc):
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_import_pdjax_changes_no_global_state():
    """``import pdjax`` (and its version) switches nothing: float64 stays off, OpenBLAS's
    thread count unset, JAX and NumPy not even loaded; a subpackage loads on first access."""
    out = _last_json(_bare_python("""
        import json, os, sys
        import pdjax
        loaded = sorted(m for m in ("jax", "numpy", "scipy") if m in sys.modules)
        version = pdjax.__version__
        import jax
        print(json.dumps({"loaded": loaded, "x64": bool(jax.config.jax_enable_x64), "version": version,
                          "openblas": os.environ.get("OPENBLAS_NUM_THREADS"),
                          "lazy_subpackage": pdjax.io.__name__, "all": sorted(pdjax.__all__)}))
    """))
    assert out["loaded"] == [] and out["x64"] is False and out["openblas"] is None, out
    assert out["version"] not in ("", "unknown") and out["lazy_subpackage"] == "pdjax.io", out
    assert {"ParticleBed", "TUNGSTEN_CARBIDE", "PdjaxInputError", "paper", "model"} <= set(out["all"])


def test_the_library_refuses_float32_with_one_error_naming_the_fix():
    """Without float64, the first pdjax name that builds arrays (a material on import, a bed,
    ``modal_system`` on a structure built before float64 went off) raises ``PdjaxInputError``
    with the fix; with ``JAX_ENABLE_X64=1`` the same code computes in float64."""
    code = """
        import json
        import jax
        import pdjax
        errors = []
        try:
            from pdjax import ParticleBed  # pdjax.bed.material builds its materials on import
        except pdjax.PdjaxInputError as exc:
            errors.append(str(exc))
        jax.config.update("jax_enable_x64", True)
        from pdjax.model.system import modal_system
        from pdjax.paper.specimens import paper_beam
        beam = paper_beam()
        jax.config.update("jax_enable_x64", False)
        try:
            modal_system(beam, None, num_modes=3)
        except pdjax.PdjaxInputError as exc:
            errors.append(str(exc))
        print(json.dumps({"errors": errors, "dtype": str(beam.length.dtype)}))
    """
    out = _last_json(_bare_python(code))
    fix = "call jax.config.update('jax_enable_x64', True) (or set JAX_ENABLE_X64=1)"
    assert len(out["errors"]) == 2 and all(e.startswith("pdjax needs float64: ") and fix in e
                                           for e in out["errors"]), out
    assert out["dtype"] == "float64"
    ok = _bare_python("""
        import json
        from pdjax.paper.specimens import paper_beam
        print(json.dumps({"dtype": str(paper_beam().length.dtype)}))
    """, {"JAX_ENABLE_X64": "1"})
    assert _last_json(ok) == {"dtype": "float64"}


def test_the_command_line_switches_float64_and_one_openblas_thread_on():
    """``pdjax.app.cli`` loads no NumPy on import (so OPENBLAS_NUM_THREADS, which OpenBLAS reads
    when NumPy loads, can still be set); ``main`` sets it to 1 unless given and switches float64
    on; a user's own value is kept."""
    code = """
        import json, os, sys
        from pdjax.app import cli
        loaded = sorted(m for m in ("jax", "numpy", "scipy") if m in sys.modules)
        code = cli.main(["modes", "--count", "2", "--json"])
        import jax
        print(json.dumps({"loaded": loaded, "code": code, "x64": bool(jax.config.jax_enable_x64),
                          "openblas": os.environ.get("OPENBLAS_NUM_THREADS")}))
    """
    out = _last_json(_bare_python(code))
    assert out == {"loaded": [], "code": 0, "x64": True, "openblas": "1"}, out
    assert _last_json(_bare_python(code, {"OPENBLAS_NUM_THREADS": "2"}))["openblas"] == "2"


def _public_modules():
    """pdjax's public modules as pdoc documents them: no ``_`` part; below a package whose
    ``__all__`` names its members (pdjax.paper, pdjax.tasks.design), only the package."""
    names = {name for name in modules() if not any(part.startswith("_") for part in name.split("."))}
    grouped = {n for n in names for pkg in ("pdjax.paper.", "pdjax.tasks.design.") if n.startswith(pkg)}
    return names - grouped


def test_the_api_reference_builds_from_the_docstrings(tmp_path):
    """``python -m pdoc -o DIR pdjax`` (the README's command) writes a page per public module and
    warns about nothing of pdjax's (third-party annotations pdoc cannot evaluate are not ours)."""
    proc = subprocess.run([sys.executable, "-m", "pdoc", "-o", str(tmp_path), "pdjax"], capture_output=True,
                          text=True, timeout=300, cwd=ROOT.parent, env={**os.environ, "JAX_ENABLE_X64": "1"})
    assert proc.returncode == 0, proc.stderr[-3000:]
    warnings = [w for w in proc.stderr.split("\nWarn") if "pdjax" in w or "Error" in w]
    assert not warnings, "\n".join(warnings)[-3000:]
    pages = {str(p.relative_to(tmp_path).with_suffix("")).replace(os.sep, ".") for p in tmp_path.rglob("*.html")}
    missing = sorted(_public_modules() - pages)
    assert not missing, f"no API page for {missing}"
    root = (tmp_path / "pdjax.html").read_text()
    assert "jax_enable_x64" in root and "ParticleBed" in root
