"""The package reads as layers: imports flow one way, and there are no import circles.

Every ``import`` in src/kinrel (module level and inside functions) is read with ``ast``.
A module may import from its own layer or the layers below it, never from a layer above;
the module graph has no cycles (a cycle through a package's ``__init__`` counts).
"""
import ast
import pathlib

import pytest

SRC = pathlib.Path(__file__).resolve().parents[1] / "src"

#: Layers from the bottom up (a prefix match on the dotted module name, the longest wins).
LAYERS = [
    "kinrel._core",
    "kinrel._numba",
    "kinrel.geometry",
    "kinrel.uncertainty",
    "kinrel.domains",
    "kinrel.reliability.problem",
    "kinrel.reliability.registry",
    "kinrel.reliability",  # the package __init__
    "kinrel.reliability.analytic",
    "kinrel.reliability.montecarlo",
    "kinrel.workspace",
    "kinrel.measurement",
    "kinrel.lifetime",
    "kinrel.study",
    "kinrel.report",
    "kinrel.fleet",
    "kinrel.cli",
]
#: Names a layer may take from the root package itself (everything else from its home layer).
ROOT_NAMES = {"__version__", "KinrelError", "KinrelWarning"}


def _module_name(path: pathlib.Path) -> str:
    rel = path.relative_to(SRC).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(path: pathlib.Path):
    """(line, imported module, names) of every kinrel import in a file."""
    mod = _module_name(path)
    is_pkg = path.name == "__init__.py"
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == "kinrel":
                    yield node.lineno, a.name, ()
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = mod.split(".") if is_pkg else mod.split(".")[:-1]
                base = base[: len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] == "kinrel":
                yield node.lineno, target, tuple(a.name for a in node.names)


def _files():
    return sorted((SRC / "kinrel").rglob("*.py"))


def _rank(module: str) -> int:
    best, rank = -1, None
    for i, layer in enumerate(LAYERS):
        if (module == layer or module.startswith(layer + ".")) and len(layer) > best:
            best, rank = len(layer), i
    return rank


def _all_modules():
    return {_module_name(f) for f in _files()}


def test_every_module_has_a_layer():
    missing = sorted(m for m in _all_modules() if m != "kinrel" and _rank(m) is None)
    assert not missing, f"modules outside every layer: {missing}"


def test_no_import_runs_up_a_layer():
    bad = []
    modules = _all_modules()
    for f in _files():
        mod = _module_name(f)
        if mod == "kinrel":
            continue  # the root's lazy entry-point table names every layer by string only
        for line, target, names in _imports(f):
            if target == "kinrel":
                extra = [n for n in names if n not in ROOT_NAMES and f"kinrel.{n}" not in modules]
                if extra:
                    bad.append(f"{f.relative_to(SRC)}:{line} takes {extra} from the root package; import them from their layer")
                continue
            # `from kinrel.x import y` where y is a submodule: the submodule is what is imported
            targets = [target] + [f"{target}.{n}" for n in names if f"{target}.{n}" in modules]
            for t in targets[-1:] if len(targets) > 1 else targets:
                if _rank(t) is None:
                    bad.append(f"{f.relative_to(SRC)}:{line} imports {t}, which is no module of kinrel")
                elif _rank(t) > _rank(mod):
                    bad.append(f"{f.relative_to(SRC)}:{line} ({LAYERS[_rank(mod)]}) imports {t} ({LAYERS[_rank(t)]}), a higher layer")
    assert not bad, "\n".join(bad)


def test_no_import_cycles():
    modules = _all_modules()
    graph = {m: set() for m in modules}
    for f in _files():
        mod = _module_name(f)
        if mod == "kinrel":
            continue
        for _, target, names in _imports(f):
            subs = [f"{target}.{n}" for n in names if f"{target}.{n}" in modules]
            # `from pkg import submodule` imports the submodule (a parent package's own
            # __init__ runs for every submodule import, so that edge is not counted)
            for t in subs if subs and len(subs) == len(names) else [target] + subs:
                if t in modules and t != mod:
                    graph[mod].add(t)
    # Tarjan's strongly connected components
    index, low, stack, on, sccs, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                sccs.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    assert not sccs, f"import cycles: {sccs}"


def test_the_checker_sees_a_violation(tmp_path):
    """The rule itself can fail: a geometry module importing the study layer is caught."""
    fake = tmp_path / "kinrel" / "geometry"
    fake.mkdir(parents=True)
    (tmp_path / "kinrel" / "__init__.py").write_text("")
    (fake / "__init__.py").write_text("")
    (fake / "bad.py").write_text("def f():\n    from kinrel.study.files import load_study\n")
    (tmp_path / "kinrel" / "study").mkdir()
    (tmp_path / "kinrel" / "study" / "__init__.py").write_text("")
    (tmp_path / "kinrel" / "study" / "files.py").write_text("import kinrel.geometry.bad\n")
    global SRC
    old = SRC
    SRC = tmp_path
    try:
        with pytest.raises(AssertionError, match="higher layer"):
            test_no_import_runs_up_a_layer()
        with pytest.raises(AssertionError, match="import cycles"):
            test_no_import_cycles()
    finally:
        SRC = old


def _packages():
    return sorted(_module_name(f) for f in (SRC / "kinrel").rglob("__init__.py"))


@pytest.mark.parametrize("package", _packages())
def test_public_api_resolves_and_no_name_is_also_a_submodule(package):
    """Every name a sub-package exports imports, and none is also the name of a submodule.

    A function exported under the name of a sibling module (``geometry.ik`` the function and
    ``geometry/ik.py``) would be replaced by the module as soon as anything imports the module.
    """
    import importlib
    import pkgutil

    pkg = importlib.import_module(package)
    subs = {m.name for m in pkgutil.iter_modules(pkg.__path__)}
    names = list(getattr(pkg, "__all__", []))
    assert not subs & set(names), f"{package} exports names that are also submodules: {sorted(subs & set(names))}"
    for name in names:
        assert getattr(pkg, name) is not None, f"{package}.{name}"


def test_import_kinrel_and_the_cli_stay_light():
    """``import kinrel`` and ``kinrel --help`` load neither Numba nor SciPy (lazy sub-package APIs)."""
    import subprocess
    import sys

    code = ("import sys, kinrel, kinrel.cli, kinrel.study, kinrel.workspace, kinrel.report, kinrel.lifetime, "
            "kinrel.measurement; kinrel.cli.build_parser(); "
            "print(sorted(m for m in ('numba', 'scipy', 'matplotlib') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "[]", f"heavy modules imported by the package/CLI set-up: {out}"
