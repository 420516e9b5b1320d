"""The package structure of ``docs/architecture.md``, checked on the source itself.

Every import statement counts, at module level, inside functions and under
``TYPE_CHECKING`` alike: a lazy import that closes a cycle is still a cycle.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("thor_sim", "predictors", "envs", "agents")
LAYER = {"thor_sim": 0, "predictors": 1, "envs": 2, "agents": 3}
MAX_LINES = 450
# The rooms of agents/, in import order: a room imports nothing from a room after it.
AGENTS_ROOMS = (
    "agents.protocol",
    "agents.planners",
    "agents.models",
    "agents.policy_files",
    "agents.registry",
    "agents.episodes",
    "agents.training",
    "agents.experiments",
)
# Modules kept importable at their former location so that policy files pickled by earlier
# versions load with --trust-pickle; each only re-exports, and nothing of ours imports it.
AGENTS_SHIMS = ("agents.prior_policy", "agents.extractor", "agents.recipe")
MAX_AGENTS_TOP_LEVEL = 6
MAX_FMT_SKIP = 5


def _modules() -> dict[str, Path]:
    """Dotted module name → file, for every source file of the packages."""
    out = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


def _resolve(name: str, modules: dict[str, Path]) -> str | None:
    """The longest known module that ``name`` (a module or ``module.attribute``) names."""
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def import_graph() -> dict[str, set[str]]:
    """Module → the project modules it imports anywhere in its source."""
    modules = _modules()
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for module, path in modules.items():
        package = module if path.name == "__init__.py" else module.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    anchor = package.split(".")
                    anchor = anchor[: len(anchor) - (node.level - 1)]
                    base = ".".join([*anchor, base] if base else anchor)
                targets = [f"{base}.{alias.name}" for alias in node.names]
            for target in targets:
                found = _resolve(target, modules)
                if found is not None and found != module:
                    graph[module].add(found)
    return graph


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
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
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(found)


def test_the_cycle_finder_finds_a_lazy_cycle() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert import_cycles(graph) == [["a", "b", "c"]]


def test_no_import_cycles() -> None:
    assert import_cycles(import_graph()) == []


def test_dependencies_point_down() -> None:
    """agents → envs → predictors → thor_sim; nothing imports thor_sim.cli."""
    wrong = []
    for module, targets in import_graph().items():
        if module.startswith("thor_sim.cli"):
            continue  # the command line wires everything
        layer = LAYER[module.split(".")[0]]
        wrong += [
            (module, target)
            for target in targets
            if target.startswith("thor_sim.cli") or LAYER[target.split(".")[0]] > layer
        ]
    assert wrong == []


def test_no_source_file_over_the_limit() -> None:
    long = {
        str(path.relative_to(ROOT)): n
        for path in _modules().values()
        if (n := len(path.read_text(encoding="utf-8").splitlines())) > MAX_LINES
    }
    assert long == {}


def _room(module: str) -> int | None:
    """Index of ``module``'s room in :data:`AGENTS_ROOMS` (None: not in a room)."""
    for i, room in enumerate(AGENTS_ROOMS):
        if module == room or module.startswith(room + "."):
            return i
    return None


def test_agents_rooms_import_in_order() -> None:
    """Inside agents/: protocol < planners < models < policy files < registry < episodes <
    training < experiments."""
    graph = import_graph()
    unplaced = [
        m for m in graph if m.startswith("agents.") and _room(m) is None and m not in AGENTS_SHIMS
    ]
    assert unplaced == []
    wrong = [
        (module, target)
        for module, targets in graph.items()
        if (mine := _room(module)) is not None
        for target in targets
        if (theirs := _room(target)) is not None and theirs > mine
    ]
    assert wrong == []


def test_agents_shims_only_reexport_and_nothing_imports_them() -> None:
    graph = import_graph()
    assert [m for m, targets in graph.items() if targets & set(AGENTS_SHIMS)] == []
    for shim in AGENTS_SHIMS:
        path = _modules()[shim]
        body = [n for n in ast.parse(path.read_text(encoding="utf-8")).body]
        kinds = {type(n).__name__ for n in body}
        assert kinds <= {"Expr", "ImportFrom", "Assign"}, (shim, kinds)


def test_agents_top_level_is_small() -> None:
    """agents/ holds a few modules at its top level; everything else lives in a room."""
    top = sorted(
        p.name for p in (ROOT / "agents").glob("*.py") if f"agents.{p.stem}" not in AGENTS_SHIMS
    )
    assert len(top) <= MAX_AGENTS_TOP_LEVEL, top


def test_every_package_states_its_idea() -> None:
    """Each package's ``__init__`` opens with a docstring."""
    missing = [
        str(path.relative_to(ROOT))
        for path in _modules().values()
        if path.name == "__init__.py" and ast.get_docstring(ast.parse(path.read_text())) is None
    ]
    assert missing == []


def test_no_line_packing() -> None:
    """ruff formats everything: at most a handful of skip markers in the whole tree."""
    skips = {
        str(path.relative_to(ROOT)): n
        for path in sorted(ROOT.rglob("*.py"))
        if not any(
            part.startswith(".") or part in ("build", "site")
            for part in path.relative_to(ROOT).parts
        )
        and (n := path.read_text(encoding="utf-8").count("# fmt: " + "skip"))
    }
    assert sum(skips.values()) <= MAX_FMT_SKIP, skips


def test_every_module_has_its_line_in_the_architecture_page() -> None:
    """docs/architecture.md names every source module (by its path inside its package)."""
    doc = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    missing = [
        str(path.relative_to(ROOT))
        for module, path in sorted(_modules().items())
        if path.name != "__init__.py"
        and module not in AGENTS_SHIMS
        and path.relative_to(ROOT / module.split(".")[0]).as_posix() not in doc
        and f"`{path.name}`" not in doc
        and f", {path.name}" not in doc
        and f"{path.name}`" not in doc
    ]
    assert missing == []
