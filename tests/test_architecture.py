"""The package's layout rules, checked on its source (no import of the package needed):
no import cycle between modules, package-to-package imports (lazy ones included) only along
the allowed edges of :data:`ALLOWED`, no private name crossing a module boundary, modules and
functions of a readable size (the documented hot loops excepted), stable-baselines3 and
torch only where learning lives, scripts importing the installed package."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "fdm_explorer"
#: Sizes in statements (``ast.stmt`` nodes), not lines: ``ruff format`` puts one argument a
#: line, so a line count would measure the formatter. These are the largest a module and a
#: function had when the limits were 500 and 80 lines of the compact style.
MAX_MODULE_STATEMENTS = 320
MAX_FUNCTION_STATEMENTS = 64
#: Hot loops that stay one function, each with a comment in its docstring saying why.
HOT_LOOPS = {
    "fdm_explorer.dynamics.autopilot.loop:FastLoop.fly": "stays one function",
    "fdm_explorer.dynamics.envelope:roll_pull_rows": "One function on purpose",
}
#: Where stable-baselines3 and torch may be imported: learning, and loading a trained agent.
SB3_PLACES = ("fdm_explorer.learning", "fdm_explorer.policies.agents")
#: The package-to-package imports allowed (a unit is a subpackage or a top-level module;
#: ``fdm_explorer`` is the package's own ``__init__``: version and env ids). Imports inside
#: functions count too. Any import along an edge not listed fails; the list is a DAG, so
#: two packages never depend on each other (e.g. experiments use sweeps, never the reverse).
ALLOWED = {
    "fdm_explorer": set(),
    "config": set(),
    "core": {"config"},
    "dynamics": {"config", "core"},
    "sim": {"config", "core", "dynamics"},
    "envs": {"fdm_explorer", "config", "dynamics", "sim"},
    "policies": {"config", "core", "envs", "sim"},
    "files": {"fdm_explorer"},
    "portable": set(),
    "zoo": {"fdm_explorer"},
    "evaluation": {"config", "core", "dynamics", "envs", "files", "policies", "sim"},
    "protocol": {"evaluation"},
    "reports": {"config", "evaluation", "files", "policies", "sim"},
    "learning": {"config", "envs", "files", "policies", "protocol"},
    "ground": {"fdm_explorer", "config", "core", "files"},
    "sweeps": {"config", "evaluation", "files", "learning", "policies", "protocol", "reports"},
    "experiments": {
        *("config", "evaluation", "files", "learning", "policies", "portable", "protocol"),
        *("reports", "sim", "sweeps"),
    },
    # the steps that make the shipped data and the docs' tables: a top floor, used by none
    "studies": {
        *("fdm_explorer", "config", "core", "dynamics", "evaluation", "experiments", "files"),
        *("learning", "policies", "portable", "protocol", "reports", "sim"),
    },
    "cli": {
        *("fdm_explorer", "config", "dynamics", "envs", "evaluation", "experiments", "files"),
        *("ground", "learning", "policies", "reports", "sweeps"),
    },
}


def module_name(path: Path) -> str:
    parts = ("fdm_explorer", *path.relative_to(PKG).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for p in sorted(PKG.rglob("*.py"))}
TREES = {name: ast.parse(p.read_text(), str(p)) for name, p in MODULES.items()}


def imports(name: str) -> list[tuple[str, list[str], int]]:
    """``(module, names, line)`` of every import of a package module in ``name`` (function
    bodies included: a lazy import is still a dependency)."""
    out = []
    package = name if MODULES[name].name == "__init__.py" else name.rpartition(".")[0]
    for node in ast.walk(TREES[name]):
        if isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            if node.level:
                base = package.split(".")
                mod = ".".join(base[: len(base) - node.level + 1] + ([mod] if mod else []))
            if mod.startswith("fdm_explorer"):
                names = [a.name for a in node.names]
                # "from fdm_explorer.x import y" where y is a module: a dependency on x.y
                subs = [f"{mod}.{n}" for n in names if f"{mod}.{n}" in MODULES]
                out += [(s, [], node.lineno) for s in subs]
                rest = [n for n in names if f"{mod}.{n}" not in MODULES]
                if rest or not subs:
                    out.append((mod, rest, node.lineno))
        elif isinstance(node, ast.Import):
            out += [
                (a.name, [], node.lineno) for a in node.names if a.name.startswith("fdm_explorer")
            ]
    return out


def test_no_import_cycle():
    graph = {
        name: {m for m, _, _ in imports(name) if m in MODULES and m != name and m != "fdm_explorer"}
        for name in MODULES
    }
    # a package's __init__ importing its own submodules is how it exports them, not a cycle
    for name in graph:
        graph[name] = {
            m
            for m in graph[name]
            if not (MODULES[name].name == "__init__.py" and m.startswith(name + "."))
        }
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> None:
        state[node] = 1
        stack.append(node)
        for dep in sorted(graph[node]):
            if state.get(dep) == 1:
                cycle = stack[stack.index(dep) :] + [dep]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if dep not in state:
                visit(dep)
        stack.pop()
        state[node] = 2

    for name in sorted(graph):
        if name not in state:
            visit(name)


def unit(module: str) -> str:
    """The package unit of a module: its subpackage or top-level module (``fdm_explorer``
    for the package's ``__init__``)."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


def package_edges() -> dict[tuple[str, str], list[str]]:
    """``(from unit, to unit)`` -> the ``module:line`` of each import along it."""
    edges: dict[tuple[str, str], list[str]] = {}
    for name in MODULES:
        for mod, _, line in imports(name):
            a, b = unit(name), unit(mod)
            if a != b:
                edges.setdefault((a, b), []).append(f"{name}:{line}")
    return edges


def test_packages_import_only_along_the_allowed_edges():
    units = {unit(m) for m in MODULES}
    assert units == set(ALLOWED), f"units without a row in ALLOWED: {units ^ set(ALLOWED)}"
    bad = [
        f"{a} -> {b} ({', '.join(where)})"
        for (a, b), where in sorted(package_edges().items())
        if b not in ALLOWED[a]
    ]
    assert not bad, "package imports outside ALLOWED:\n" + "\n".join(bad)


def test_the_allowed_package_graph_is_one_way():
    """ALLOWED is a DAG: no unit may reach itself, so no two packages use each other."""
    done: set[str] = set()

    def visit(node: str, path: tuple[str, ...]) -> None:
        if node in path:
            pytest.fail("ALLOWED has a cycle: " + " -> ".join((*path[path.index(node) :], node)))
        if node in done:
            return
        for dep in sorted(ALLOWED[node]):
            assert dep in ALLOWED, f"ALLOWED[{node!r}] names {dep!r}, not a unit"
            visit(dep, (*path, node))
        done.add(node)

    for node in sorted(ALLOWED):
        visit(node, ())


#: Where :func:`fdm_explorer.evaluation.runner.evaluate` is called: the one wrapper every
#: experiment, sweep trial and training validation flies through (protocol.evaluate_spec),
#: the ``evaluate`` command's options (cli.common) and the check of shipped data.
EVALUATE_PLACES = {
    "fdm_explorer.evaluation",
    "fdm_explorer.evaluation.runner",
    "fdm_explorer.protocol",
    "fdm_explorer.cli.common",
    "fdm_explorer.reports.regenerate",
}


def test_evaluate_is_wrapped_in_one_place():
    runner = "fdm_explorer.evaluation.runner"
    bad = []
    for name, tree in TREES.items():
        if name in EVALUATE_PLACES:
            continue
        bad += [
            f"{name}:{line} imports evaluate"
            for mod, names, line in imports(name)
            if mod in (runner, "fdm_explorer.evaluation") and "evaluate" in names
        ]
        aliases = {
            a.asname or a.name
            for node in ast.walk(tree)
            if isinstance(node, ast.ImportFrom) and node.module == "fdm_explorer.evaluation"
            for a in node.names
            if a.name == "runner"
        }
        bad += [
            f"{name}:{node.lineno} calls runner.evaluate"
            for node in ast.walk(tree)
            if isinstance(node, ast.Attribute)
            and node.attr == "evaluate"
            and isinstance(node.value, ast.Name)
            and node.value.id in aliases
        ]
    assert not bad, "evaluate() called outside EVALUATE_PLACES:\n" + "\n".join(bad)


def test_no_private_name_crosses_a_module():
    bad = []
    for name, tree in TREES.items():
        aliases = {}
        for mod, names, line in imports(name):
            bad += [
                f"{name}:{line} imports {mod}.{n}"
                for n in names
                if n.startswith("_") and not n.startswith("__")
            ]
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("fdm_explorer"):
                for a in node.names:
                    if f"{node.module}.{a.name}" in MODULES:
                        aliases[a.asname or a.name] = f"{node.module}.{a.name}"
            elif isinstance(node, ast.Import):
                for a in node.names:
                    if a.name.startswith("fdm_explorer") and a.asname:
                        aliases[a.asname] = a.name
        for node in ast.walk(tree):
            if (
                isinstance(node, ast.Attribute)
                and isinstance(node.value, ast.Name)
                and node.value.id in aliases
                and node.attr.startswith("_")
                and not node.attr.startswith("__")
            ):
                bad.append(f"{name}:{node.lineno} uses {aliases[node.value.id]}.{node.attr}")
    assert not bad, "private names across modules:\n" + "\n".join(bad)


def statements(node: ast.AST) -> int:
    """The statements in ``node``, itself left out."""
    return sum(isinstance(n, ast.stmt) for n in ast.walk(node)) - isinstance(node, ast.stmt)


def test_modules_and_functions_stay_readable():
    long_modules = [
        f"{name}: {statements(tree)} statements"
        for name, tree in TREES.items()
        if statements(tree) > MAX_MODULE_STATEMENTS
    ]
    long_functions = []
    for name, tree in TREES.items():

        def walk(node: ast.AST, prefix: str, name: str = name) -> None:
            for child in ast.iter_child_nodes(node):
                if isinstance(child, ast.ClassDef):
                    walk(child, f"{prefix}{child.name}.")
                elif isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    key = f"{name}:{prefix}{child.name}"
                    size = statements(child)
                    if key in HOT_LOOPS:
                        assert HOT_LOOPS[key] in (ast.get_docstring(child) or ""), (
                            f"{key}: a hot loop says in its docstring why it stays whole"
                        )
                    elif size > MAX_FUNCTION_STATEMENTS:
                        long_functions.append(f"{key}: {size} statements")
                    walk(child, f"{prefix}{child.name}.")

        walk(tree, "")
    assert not long_modules, f"modules over {MAX_MODULE_STATEMENTS} statements: {long_modules}"
    assert not long_functions, (
        f"functions over {MAX_FUNCTION_STATEMENTS} statements: {long_functions}"
    )


def test_hot_loops_exist():
    """The exceptions name real functions (a rename must update them)."""
    for key in HOT_LOOPS:
        mod, _, qual = key.partition(":")
        node = TREES[mod]
        for part in qual.split("."):
            node = next(
                n
                for n in ast.iter_child_nodes(node)
                if isinstance(n, (ast.ClassDef, ast.FunctionDef)) and n.name == part
            )


#: The longest module or class docstring, in lines: a docstring says what the module or
#: class is for and how to use it; reference tables, measurements and history live in docs/.
MAX_DOCSTRING_LINES = 19
#: Docstrings that are a manual on purpose: Gymnasium documents an env in its class
#: docstring (``help(env)``), and tests/test_config.py checks the numbers it quotes.
DOCSTRING_MANUALS = {"fdm_explorer.envs.explorer:ExplorerEnv"}


def docstring_lines() -> dict[str, int]:
    """Lines of every module and class docstring of the package, by ``module[:Class]``."""
    found = {}
    for mod, tree in TREES.items():
        nodes = [(mod, tree)]
        nodes += [(f"{mod}:{n.name}", n) for n in ast.walk(tree) if isinstance(n, ast.ClassDef)]
        for key, node in nodes:
            doc = ast.get_docstring(node)
            if doc:
                found[key] = len(doc.splitlines())
    return found


def test_module_and_class_docstrings_stay_short():
    found = docstring_lines()
    assert DOCSTRING_MANUALS <= set(found), "a docstring manual names a real class"
    long = {
        k: n for k, n in found.items() if n > MAX_DOCSTRING_LINES and k not in DOCSTRING_MANUALS
    }
    assert not long, f"docstrings over {MAX_DOCSTRING_LINES} lines (move detail to docs/): {long}"


def test_sb3_and_torch_only_where_learning_lives():
    bad = []
    for name, tree in TREES.items():
        if name.startswith(SB3_PLACES):
            continue
        for node in ast.walk(tree):
            mods = (
                [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else [node.module or ""]
                if isinstance(node, ast.ImportFrom)
                else []
            )
            bad += [
                f"{name}:{node.lineno} imports {m}"
                for m in mods
                if m.split(".")[0] in ("stable_baselines3", "torch")
            ]
    assert not bad, "\n".join(bad)


def test_scripts_import_the_installed_package():
    bad = [
        p.name
        for p in sorted((ROOT / "scripts").rglob("*.py"))
        if "sys.path.insert" in p.read_text()
    ]
    assert not bad, f"scripts that edit sys.path: {bad}"
