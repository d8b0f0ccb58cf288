"""The package's layers, read from every import of its code (module level or inside a function):

- no import cycle, among the package's modules and the command lines';
- no module imports one of a layer above its own, nor a sub-package of its own layer (they stand side by
  side); inside a sub-package its modules may import each other (without a cycle);
- no module of the package imports the package's facade (`orbital_jax/__init__.py`, what users import);
- an import inside a function only where it defers a heavy dependency from a command's start (Numba,
  matplotlib, or the package's modules that import them at their top): each is listed in DEFERRED;
- ruff finds nothing over the whole tree (pyproject.toml's [tool.ruff]).

`import_graph` and `violations` are run here on a copy of the package with one upward import added, so
that the check is seen to fail on what it forbids.
"""

from __future__ import annotations

import ast
import pathlib
import shutil
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
# Lowest first. A module may import from its own sub-package and from the layers below its own.
LAYERS = (
    ("orbital_jax.core", "orbital_jax.timeline"),
    ("orbital_jax.method",),
    ("orbital_jax.planners",),
    ("orbital_jax.sim",),
    ("orbital_jax.worlds", "orbital_jax.oracle"),
    ("orbital_jax.reference",),
    ("orbital_jax.survey",),
    ("orbital_jax.outputs",),
    ("orbital_jax.campaign",),
    ("orbital_jax.viz",),
    ("orbital_jax.studies",),
    ("orbital_jax",),  # the facade: `import orbital_jax as oj`
    ("experiments",),
)
HEAVY = ("numba", "matplotlib", "IPython")
# The package's modules that import a heavy dependency at their top, so that importing them inside a
# function defers it.
HEAVY_MODULES = ("orbital_jax.oracle.search", "orbital_jax.core.float_text", "orbital_jax.viz")


def _module_name(path: pathlib.Path, root: pathlib.Path) -> str:
    parts = path.relative_to(root).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph(root: pathlib.Path = ROOT) -> tuple[dict, list]:
    """{module: {imported module of the project: [line, ...]}} over orbital_jax/ and experiments/ under
    `root`, and the imports made inside a function, as (module, line, imported name)."""
    paths = sorted([*root.glob("orbital_jax/**/*.py"), *root.glob("experiments/*.py")])
    modules = {_module_name(p, root): p for p in paths}
    graph, inner = {m: {} for m in modules}, []
    for module, path in modules.items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        in_function = {id(n) for f in ast.walk(tree) if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef))
                       for n in ast.walk(f)}
        package = module if path.name == "__init__.py" else module.rpartition(".")[0]
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[:len(package.split(".")) - node.level + 1]
                    base = ".".join(up + ([node.module] if node.module else []))
                # `from pkg import sub` imports the module pkg.sub; `from pkg import name` imports pkg
                names = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names]
            else:
                continue
            for name in names:
                if id(node) in in_function:
                    inner.append((module, node.lineno, name))
                while name and name not in modules:  # `import a.b.c` of a project module, or a name in one
                    name = name.rpartition(".")[0]
                if name and name != module:
                    graph[module].setdefault(name, []).append(node.lineno)
    return graph, inner


def _layer(module: str) -> tuple[int, str]:
    """(layer index, the sub-package's name) of a module: its longest match in LAYERS."""
    best = max(((i, prefix) for i, layer in enumerate(LAYERS) for prefix in layer
                if module == prefix or module.startswith(prefix + ".")), key=lambda ip: len(ip[1]))
    return best


def _cycles(graph: dict) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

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
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def violations(root: pathlib.Path = ROOT) -> list[str]:
    """Every breach of the rules of this module's docstring, one line each."""
    graph, inner = import_graph(root)
    found = [f"import cycle: {' -> '.join(c)}" for c in _cycles(graph)]
    for module, imported in graph.items():
        mine, my_package = _layer(module)
        for target, lines in imported.items():
            theirs, their_package = _layer(target)
            where = f"{module}:{lines[0]} imports {target}"
            if target == "orbital_jax" and module.startswith("orbital_jax."):
                found.append(f"{where}: the facade; import the module that defines the name")
            elif theirs > mine:
                found.append(f"{where}: a layer above its own")
            elif theirs == mine and their_package != my_package:
                found.append(f"{where}: another sub-package of its own layer")
    for module, line, name in inner:
        deferred = name.startswith(HEAVY) or (name.startswith(HEAVY_MODULES) and not module.startswith(HEAVY_MODULES))
        if not deferred:
            found.append(f"{module}:{line} imports {name} inside a function: import it at the top "
                         "(only Numba, matplotlib and the modules that import them are deferred)")
    return found


def test_the_package_keeps_its_layers():
    assert violations() == []


def test_every_module_is_in_a_layer():
    graph, _ = import_graph()
    assert {m: _layer(m) for m in graph}  # _layer raises on a module outside LAYERS
    assert len([m for m in graph if m.startswith("orbital_jax.")]) > 40


@pytest.mark.parametrize("module, line, expect", [
    ("orbital_jax/core/types.py", "from orbital_jax.sim import motion", "a layer above its own"),
    ("orbital_jax/worlds/scenarios.py", "from orbital_jax.oracle import tangent_graph",
     "another sub-package of its own layer"),
    ("orbital_jax/method/control.py", "from orbital_jax.method import orbit", "import cycle"),
    ("orbital_jax/survey/stats.py", "from orbital_jax import Params", "the facade"),
    ("orbital_jax/sim/motion.py", "def _later():\n    import csv\n    return csv", "inside a function"),
])
def test_the_check_fails_on_what_it_forbids(tmp_path, module, line, expect):
    for folder in ("orbital_jax", "experiments"):
        shutil.copytree(ROOT / folder, tmp_path / folder, ignore=shutil.ignore_patterns("__pycache__"))
    path = tmp_path / module
    path.write_text(path.read_text(encoding="utf-8") + "\n" + line + "\n", encoding="utf-8")
    found = violations(tmp_path)
    assert found and all(expect in f or "import cycle" in f for f in found), found
    assert any(expect in f for f in found)


def test_ruff_finds_nothing():
    ruff = shutil.which("ruff", path=str(pathlib.Path(sys.executable).parent)) or shutil.which("ruff")
    if ruff is None:
        pytest.skip("ruff is not installed (pip install -e '.[test]' installs it)")
    result = subprocess.run([ruff, "check", "--no-cache", "."], cwd=ROOT, capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
