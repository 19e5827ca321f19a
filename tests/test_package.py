"""The package's shape: its import graph has no cycle, imports sit at module top, errors derive from one base."""

from __future__ import annotations

import ast
import importlib
import inspect
import os
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

import codesign_nlp
from codesign_nlp.exceptions import CodesignError

PACKAGE = Path(codesign_nlp.__file__).resolve().parent
# Function-local imports allowed only where they guard an optional dependency (module: imported names).
OPTIONAL_IMPORTS: dict[str, set[str]] = {}
# ... or defer a heavy SciPy module to the code paths that need it: scipy.interpolate imports scipy.special and
# scipy.optimize, ~0.3 s of every command's start-up (README, "Whole commands"); fixed-base shape tasks need none
# of them (test_solve_command_imports_no_heavy_scipy_module).
# The same for two start-up costs of the solve command that only some paths need: tqdm (its live bar on a
# terminal) and example-robot-data (its models).
DEFERRED_IMPORTS: dict[str, set[str]] = {
    "codesign_nlp.app.console": {"tqdm"},
    "codesign_nlp.nlp.trunk": {"minimize"},
    "codesign_nlp.problem.gait": {"linprog"},
    "codesign_nlp.problem.spec": {"example_robot_data"},
    "codesign_nlp.problem.trajectories": {"CubicSpline", "Rotation", "RotationSpline"},
}
HEAVY_SCIPY = ("scipy.interpolate", "scipy.optimize", "scipy.spatial", "scipy.special")
DEFERRED_MODULES = HEAVY_SCIPY + ("tqdm", "example_robot_data", "numba")


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in PACKAGE.rglob("*.py")}


def _resolve(module: str, node: ast.ImportFrom) -> str:
    if node.level == 0:
        return node.module or ""
    base = module.split(".")
    package = base if _modules()[module].name == "__init__.py" else base[:-1]
    package = package[: len(package) - (node.level - 1)]
    return ".".join(package + ([node.module] if node.module else []))


def _import_graph() -> dict[str, set[str]]:
    """Module -> package modules it imports at module level (``from a import b`` counts a.b if it is a module)."""
    modules = _modules()
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        tree = ast.parse(path.read_text())
        edges = set()
        for node in tree.body:
            targets = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                source = _resolve(name, node)
                targets = [source] + [f"{source}.{alias.name}" for alias in node.names]
            elif isinstance(node, ast.If):  # `if TYPE_CHECKING:` blocks are typing only
                continue
            for target in targets:
                if target in modules and target != name:
                    edges.add(target)
        graph[name] = edges
    return graph


def test_import_graph_has_no_cycle():
    """No module of the package imports itself back through other modules (package faces excluded as targets of their own children)."""
    graph = _import_graph()
    # A package's __init__ re-exports its children: an edge child -> its own package is a real cycle,
    # an edge package -> child is not, so keep both and search for cycles.
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(node: str) -> None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                cycles.append(stack[stack.index(nxt):] + [nxt])
            elif nxt not in state:
                visit(nxt)
        stack.pop()
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node)
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


def test_imports_are_at_module_level():
    """Every import inside a function or class is listed in OPTIONAL_IMPORTS or DEFERRED_IMPORTS."""
    offenders = []
    for name, path in _modules().items():
        tree = ast.parse(path.read_text())
        for outer in ast.walk(tree):
            if isinstance(outer, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                for node in ast.walk(outer):
                    if isinstance(node, (ast.Import, ast.ImportFrom)):
                        names = {alias.name for alias in node.names}
                        if not names <= OPTIONAL_IMPORTS.get(name, set()) | DEFERRED_IMPORTS.get(name, set()):
                            offenders.append(f"{name}:{node.lineno} {sorted(names)}")
    assert not offenders, "function-local imports: " + ", ".join(sorted(set(offenders)))


def test_solve_command_imports_no_deferred_module():
    """Importing the CLI and its solve pipeline (a fresh interpreter) loads none of the deferred modules (nor numba)."""
    code = ("import sys, codesign_nlp.app.cli, codesign_nlp.app.pipeline, codesign_nlp.app.commands; "
            f"print([m for m in sys.modules if m.startswith({DEFERRED_MODULES!r})])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_every_exception_class_derives_from_codesign_error():
    """Every exception class defined in the package derives from CodesignError."""
    offenders = []
    for info in pkgutil.walk_packages([str(PACKAGE)], prefix="codesign_nlp."):
        module = importlib.import_module(info.name)
        for _, cls in inspect.getmembers(module, inspect.isclass):
            if cls.__module__ == module.__name__ and issubclass(cls, BaseException):
                if not issubclass(cls, CodesignError):
                    offenders.append(f"{module.__name__}.{cls.__name__}")
    assert not offenders, f"exceptions outside the hierarchy: {offenders}"


@pytest.mark.parametrize("name", sorted(_modules()))
def test_all_is_sorted(name):
    """Every module's __all__, where it has one, is sorted."""
    module = importlib.import_module(name)
    names = list(getattr(module, "__all__", []))
    assert names == sorted(names), f"{name}.__all__ is not sorted"


def test_public_names_are_loaded_from_their_modules():
    """Every name of codesign_nlp.__all__ but __version__ has an entry in the lazy-export table and resolves
    to the object its module defines."""
    exports = codesign_nlp._EXPORTS
    assert set(exports) == set(codesign_nlp.__all__) - {"__version__"}
    for name, module in exports.items():
        assert getattr(codesign_nlp, name) is getattr(importlib.import_module(module), name)
    with pytest.raises(AttributeError, match="no attribute 'no_such_name'"):
        getattr(codesign_nlp, "no_such_name")


def test_importing_the_package_loads_no_heavy_dependency():
    """`import codesign_nlp` imports neither NumPy nor Pinocchio, CasADi, MuJoCo, Matplotlib or Dask."""
    code = ("import sys, codesign_nlp; heavy = ('numpy', 'pinocchio', 'casadi', 'mujoco', 'matplotlib', "
            "'distributed', 'dask'); print(sorted(m for m in heavy if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={**os.environ, "PYTHONPATH": str(PACKAGE.parent)}).stdout
    assert out.strip() == "[]"
