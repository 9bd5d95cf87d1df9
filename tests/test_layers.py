"""The import layers of ``progal``: no import cycles, and no module imports from a higher layer.

The graph is read statically (``ast``) from ``src/progal``, in two parts: *module-level* imports
(run when a module is imported: top-level and class-body statements, ``if`` / ``try`` blocks
included, ``if TYPE_CHECKING:`` blocks excluded) and *lazy* imports (inside functions, kept
there so that ``progal --help`` starts without torch), with the CLI's imports of the stage
modules it names in ``COMMAND_MODULES`` counted as lazy imports of ``progal.cli``.

Layers, lowest first; a module may import from its own layer or a lower one:

0. floor: errors, utils, the command registry, the profile (``config``), the seed protocol,
   the demo-build check (``builds``);
1. the stages below the models: envs, perception, planning;
2. models; 3. training; 4. evaluation and theory; 5. reporting and the workflow registry;
6. the modules that register ``progal`` subcommands (``cli.COMMAND_MODULES``), which wire the
   stages together and may call any of them; 7. the CLI itself.

Within a layer the order is whatever the imports make it, as long as there is no cycle.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path

from progal.cli import COMMAND_MODULES

SRC = Path(__file__).resolve().parents[1] / "src"
FLOOR, STAGES, MODELS, TRAINING, EVALUATION, PRODUCTS, COMMANDS, ENTRY = range(8)

#: Module (or package) -> layer; a module takes the entry of its longest listed prefix.
LAYERS: dict[str, int] = {
    "progal": FLOOR,  # the package itself (its __init__ imports nothing); exact match only
    "progal.errors": FLOOR,
    "progal.utils": FLOOR,
    "progal.command_registry": FLOOR,
    "progal.config": FLOOR,
    "progal.seeds": FLOOR,
    "progal.builds": FLOOR,
    "progal.envs": STAGES,
    "progal.perception": STAGES,
    "progal.planning": STAGES,
    "progal.models": MODELS,
    "progal.training": TRAINING,
    # the training arrays (demos through the GSM, as the policies' inputs): read by training
    "progal.perception.dataset": TRAINING,
    "progal.evaluation": EVALUATION,
    "progal.theory": EVALUATION,
    "progal.reporting": PRODUCTS,
    "progal.workflow": PRODUCTS,
    **dict.fromkeys(COMMAND_MODULES, COMMANDS),
    "progal.cli": ENTRY,
    "progal.__main__": ENTRY,
}

#: Lazy imports that go up a layer on purpose (importer, imported) -> why. Each is one-way:
#: the imported module reaches nothing that imports the importer (the cycle checks prove it).
LAZY_UPWARD: dict[tuple[str, str], str] = {
    ("progal.config", "progal.models.configuration"): (
        "a profile checks its variant names against the variant registry when it is "
        "constructed; the registry's configs read perception's constants, so the registry "
        "cannot sit on the floor, and it imports ConfigError from progal.errors"
    ),
    ("progal.command_registry", "progal.models.configuration"): (
        "--variant is checked against the same registry when the command line is parsed "
        "(an unknown name used to be answered as a missing checkpoint), for the same reason"
    ),
}

Graph = Mapping[str, Iterable[str]]


def module_names(src: Path, package: str) -> dict[str, Path]:
    """Dotted name -> file of every module of ``package`` under ``src``."""
    out = {}
    for path in sorted((src / package).rglob("*.py")):
        parts = list(path.relative_to(src).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def _targets(node: ast.Import | ast.ImportFrom, module: str, is_package: bool, known) -> set[str]:
    """The modules of ``known`` that an import statement imports (a name imported from a
    package counts as the submodule of that name when there is one)."""
    if isinstance(node, ast.Import):
        names = [a.name for a in node.names]
    else:
        base = node.module or ""
        if node.level:
            parts = module.split(".") if is_package else module.split(".")[:-1]
            parts = parts[: len(parts) - (node.level - 1)]
            base = ".".join([*parts, *([node.module] if node.module else [])])
        names = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names]
    out = set()
    for name in names:
        while name and name not in known:  # ``import a.b.c`` of an object: its module
            name = name.rpartition(".")[0]
        if name and name != module:
            out.add(name)
    return out


def _imports(
    body: list[ast.stmt], lazy: bool = False
) -> Iterator[tuple[ast.Import | ast.ImportFrom, bool]]:
    """Every import statement under ``body`` with whether it runs lazily (inside a function);
    an ``if TYPE_CHECKING:`` branch never runs and is skipped."""
    for node in body:
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node, lazy
            continue
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            yield from _imports(node.orelse, lazy)
            continue
        nested = lazy or isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
        for field in ("body", "orelse", "finalbody", "handlers", "cases"):
            for item in getattr(node, field, None) or ():
                if isinstance(item, ast.stmt):
                    yield from _imports([item], nested)
                elif hasattr(item, "body"):  # except handlers and match cases hold bodies
                    yield from _imports(item.body, nested)


def import_graphs(src: Path, package: str) -> tuple[dict[str, set[str]], dict[str, set[str]]]:
    """(module-level imports, lazy imports) of every module of ``package``: importer ->
    imported modules of the package."""
    known = module_names(src, package)
    eager: dict[str, set[str]] = {m: set() for m in known}
    lazy: dict[str, set[str]] = {m: set() for m in known}
    for module, path in known.items():
        is_package = path.name == "__init__.py"
        for node, is_lazy in _imports(ast.parse(path.read_text()).body):
            (lazy if is_lazy else eager)[module] |= _targets(node, module, is_package, known)
    return eager, lazy


def progal_graphs() -> tuple[dict[str, set[str]], dict[str, set[str]]]:
    eager, lazy = import_graphs(SRC, "progal")
    lazy["progal.cli"] |= set(COMMAND_MODULES)  # importlib.import_module in build_parser
    return eager, lazy


def union(*graphs: Graph) -> dict[str, set[str]]:
    out: dict[str, set[str]] = {}
    for graph in graphs:
        for a, bs in graph.items():
            out.setdefault(a, set()).update(bs)
    return out


def cycles(graph: Graph) -> list[list[str]]:
    """One cycle (``[a, b, ..., a]``) per strongly connected component that has one (Tarjan's
    algorithm, then a shortest path back to the component's first node)."""
    nodes = sorted(set(graph) | {b for bs in graph.values() for b in bs})
    succ = {n: sorted(graph.get(n, ())) for n in nodes}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []

    def connect(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in succ[v]:
            if w not in index:
                connect(w)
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
            components.append(sorted(component))

    for n in nodes:
        if n not in index:
            connect(n)
    found = []
    for component in components:
        start, inside = component[0], set(component)
        if len(component) == 1 and start not in succ[start]:
            continue
        paths, frontier = {start: [start]}, [start]
        while frontier and start not in {w for v in frontier for w in succ[v]}:
            nxt = []
            for v in frontier:
                for w in succ[v]:
                    if w in inside and w not in paths:
                        paths[w] = [*paths[v], w]
                        nxt.append(w)
            frontier = nxt
        last = next(v for v in frontier if start in succ[v])
        found.append([*paths[last], start])
    return found


def layer_of(module: str, layers: Mapping[str, int]) -> int | None:
    if module in layers:
        return layers[module]
    name = module
    while "." in name:
        name = name.rpartition(".")[0]
        if name in layers and "." in name:  # the bare package name matches itself only
            return layers[name]
    return None


def upward(graph: Graph, layers: Mapping[str, int]) -> set[tuple[str, str]]:
    """The imports (importer, imported) that go to a higher layer."""
    return {
        (a, b)
        for a, bs in graph.items()
        for b in bs
        if layer_of(b, layers) is not None
        and layer_of(a, layers) is not None
        and layer_of(b, layers) > layer_of(a, layers)
    }


def _show(edges: Iterable[tuple[str, str]], layers: Mapping[str, int]) -> str:
    return "\n".join(
        f"  {a} (layer {layer_of(a, layers)}) imports {b} (layer {layer_of(b, layers)})"
        for a, b in sorted(edges)
    )


def test_every_module_has_a_layer() -> None:
    missing = [m for m in module_names(SRC, "progal") if layer_of(m, LAYERS) is None]
    assert not missing, f"give these modules a layer in LAYERS: {missing}"


def test_no_import_cycle_at_module_level() -> None:
    eager, _ = progal_graphs()
    found = cycles(eager)
    assert not found, "module-level import cycles:\n" + "\n".join(" -> ".join(c) for c in found)


def test_no_import_cycle_counting_lazy_imports() -> None:
    """A cycle closed by an import inside a function still couples the modules (and breaks
    when the import is hoisted): none either."""
    found = cycles(union(*progal_graphs()))
    assert not found, "import cycles (lazy imports counted):\n" + "\n".join(
        " -> ".join(c) for c in found
    )


def test_module_level_imports_go_down_the_layers() -> None:
    eager, _ = progal_graphs()
    bad = upward(eager, LAYERS)
    assert not bad, "module-level imports from a higher layer:\n" + _show(bad, LAYERS)


def test_lazy_imports_go_down_the_layers_but_the_listed_ones() -> None:
    """The lazy imports that go up are exactly :data:`LAZY_UPWARD` (so that an entry cannot
    outlive its import either)."""
    _, lazy = progal_graphs()
    bad = upward(lazy, LAYERS)
    new, stale = bad - set(LAZY_UPWARD), set(LAZY_UPWARD) - bad
    assert not new, "lazy imports from a higher layer:\n" + _show(new, LAYERS)
    assert not stale, f"LAZY_UPWARD lists imports that no longer exist: {sorted(stale)}"


def test_the_checks_catch_a_planted_cycle_and_an_upward_import(tmp_path) -> None:
    """The same functions on a synthetic package: a module-level cycle a -> b -> c -> a, a
    lazy import that closes a second one (d <-> e), a TYPE_CHECKING import that is no edge,
    and an import from a higher layer."""
    pkg = tmp_path / "fake"
    (pkg / "sub").mkdir(parents=True)
    files = {
        "__init__.py": "",
        "a.py": "from fake import b\n",
        "b.py": "import fake.c\n",
        "c.py": "from fake.a import thing\n",
        "d.py": "def f():\n    from fake import e\n",
        "e.py": "from fake.d import f\n",
        "low.py": (
            "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from fake import high\n"
        ),
        "high.py": "from . import low\n",
        "sub/__init__.py": "from .x import y\n",
        "sub/x.py": "try:\n    from fake import high\nexcept ImportError:\n    pass\n",
    }
    for name, text in files.items():
        (pkg / name).write_text(text)
    eager, lazy = import_graphs(tmp_path, "fake")
    assert eager["fake.a"] == {"fake.b"} and eager["fake.c"] == {"fake.a"}
    assert eager["fake.low"] == set() and eager["fake.high"] == {"fake.low"}
    assert eager["fake.sub"] == {"fake.sub.x"} and lazy["fake.d"] == {"fake.e"}
    assert cycles(eager) == [["fake.a", "fake.b", "fake.c", "fake.a"]]
    assert sorted(map(tuple, cycles(union(eager, lazy)))) == [
        ("fake.a", "fake.b", "fake.c", "fake.a"),
        ("fake.d", "fake.e", "fake.d"),
    ]
    assert cycles({"s": {"s"}}) == [["s", "s"]] and cycles({"t": {"u"}}) == []
    layers = {"fake": 0, "fake.low": 0, "fake.sub": 0, "fake.high": 1}
    assert upward(eager, layers) == {("fake.sub.x", "fake.high")}
    assert layer_of("fake.sub.x", layers) == 0 and layer_of("fake.other", layers) is None
