"""The architecture's rules, checked on the source: layers, no import circle, type names.

- the direction of imports is ``sim`` <- ``learners`` <- ``experiments`` / ``app``
  (``experiments`` never imports ``app``): nothing imports back up, counting imports
  inside functions;
- no import circle between modules of ours, counting imports inside functions and
  ``importlib.import_module("...")`` calls;
- inside ``app`` the units (its sub-packages and top-level modules) import one way, in
  the order ``APP_ORDER`` names: no two of them import each other (``app.contracts`` at
  the bottom holds what the guidance types, services, workers and analysis share);
- the guidance types' names appear as string literals only in their modules
  (``app/guidance/``), the catalog (``learners/catalog.py``), template partial names
  and migrations: the server asks the type object instead of comparing names.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("sim", "learners", "experiments", "app")
#: what each package may import of ours (experiments: users of the library, never of app)
ALLOWED = {
    "sim": {"sim"},
    "learners": {"sim", "learners"},
    "experiments": {"sim", "learners", "experiments"},
    "app": {"sim", "learners", "experiments", "app"},
}
NAMES = ("evaluative", "preference")


def _modules() -> dict[str, Path]:
    out = {}
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


def _imports(path: Path, name: str, known: dict[str, Path]) -> set[str]:
    """Modules of ours that ``path`` imports anywhere (top level or inside functions)."""
    found: set[str] = set()
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text())):
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*up, base] if base else up)
            targets = [base] + [f"{base}.{a.name}" for a in node.names]
        elif (  # importlib.import_module("app.x"): an import all the same
            isinstance(node, ast.Call)
            and getattr(node.func, "attr", getattr(node.func, "id", "")) == "import_module"
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
        ):
            targets = [node.args[0].value]
        for target in targets:
            while target and target not in known:
                target = target.rpartition(".")[0]
            if target and target != name:
                found.add(target)
    return found


def _graph() -> dict[str, set[str]]:
    known = _modules()
    return {name: _imports(path, name, known) for name, path in known.items()}


def test_layers_import_only_downwards() -> None:
    wrong = [
        f"{module} imports {target}"
        for module, targets in _graph().items()
        for target in targets
        if target.split(".")[0] not in ALLOWED[module.split(".")[0]]
    ]
    assert wrong == []


def test_no_import_circle() -> None:
    graph = _graph()
    # a package's __init__ importing its own submodules is not a circle of design
    edges = {
        m: {t for t in ts if not (t.startswith(m + ".") or m.startswith(t + "."))}
        for m, ts in graph.items()
    }
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    circles: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                circles.append(sorted(component))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    assert circles == []


#: app's units, lowest first: a unit imports only units before it (and itself)
APP_ORDER = (
    "_build_info",
    "status",
    "models",
    "core",
    "db",
    "contracts",
    "deps",
    "guidance",
    "services",
    "analysis",
    "workers",
    "routes",
    "bot",
    "main",
    "cli",
)


def _app_unit(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if parts[0] == "app" and len(parts) > 1 else None


def test_app_units_import_one_way() -> None:
    known_units = {u for m in _modules() if (u := _app_unit(m))}
    assert known_units <= set(APP_ORDER), f"units not in APP_ORDER: {known_units - set(APP_ORDER)}"
    rank = {u: i for i, u in enumerate(APP_ORDER)}
    upward = sorted(
        f"{module} imports {target}"
        for module, targets in _graph().items()
        if (a := _app_unit(module))
        for target in targets
        if (b := _app_unit(target)) and a != b and rank[b] > rank[a]
    )
    assert upward == []


def _allowed_place(path: Path) -> bool:
    rel = path.relative_to(ROOT).as_posix()
    return rel.startswith(("app/guidance/", "migrations/")) or rel == "learners/catalog.py"


def _python_literals(path: Path) -> list[str]:
    hits = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Constant) and node.value in NAMES:
            hits.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.value!r}")
    return hits


_QUOTED = re.compile(r"""(["'`])(""" + "|".join(NAMES) + r""")\1""")


def test_guidance_type_names_only_in_their_modules_and_the_catalog() -> None:
    hits: list[str] = []
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            if not _allowed_place(path):
                hits += _python_literals(path)
    for folder, pattern in (("templates", "*.html"), ("static", "*.js")):
        for path in (ROOT / folder).rglob(pattern):
            for n, line in enumerate(path.read_text().splitlines(), 1):
                if _QUOTED.search(line):
                    hits.append(f"{path.relative_to(ROOT)}:{n} {line.strip()}")
    assert hits == []
    # and the partials are named after the types, one each
    partials = {p.stem for p in (ROOT / "templates" / "guidance").glob("[!_]*.html")}
    assert partials == set(NAMES)
