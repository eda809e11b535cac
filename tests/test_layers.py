"""The package's layers: data flows one way. Read from the imports the code actually makes (every
``import`` statement in every module, at module level, inside functions and under TYPE_CHECKING)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "offroad_sim"

# Lowest first; a module may import its own layer and the ones below, never one above. Within
# perception the sub-packages have their own order: data and models, then runtime, metrics, training.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("errors", "io", "resources", "classes", "geometry", "vehicle"),
    ("world",),
    ("sim",),
    ("sensors",),
    ("perception.data", "perception.models"),
    ("perception.runtime",),
    ("perception.metrics",),
    ("perception.training",),
    ("perception",),  # the package docstring and the deprecated aliases of moved modules
    ("traversability",),
    ("control",),
    ("envs",),
    ("viz",),
    ("rollout",),
    ("learn",),
    ("eval",),
    ("cli",),  # the command line, a module per command group
)
# Function-level imports of optional heavy libraries, by module: the only ones allowed.
LAZY_HEAVY = {"ray", "stable_baselines3", "sb3_contrib"}
LAZY_HEAVY_IMPORTS = {
    ("offroad_sim.rollout.pool", "ray"),
    ("offroad_sim.learn.policy", "stable_baselines3"),
    ("offroad_sim.learn.policy", "sb3_contrib"),  # RecurrentPPO, only for --algo recurrent_ppo
    ("offroad_sim.learn.train", "stable_baselines3"),
    ("offroad_sim.eval.bench", "stable_baselines3"),
}


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path
    return out


MODULES = _modules()


def layer_of(module: str) -> int:
    """Index in LAYERS of an ``offroad_sim.*`` module (longest matching prefix)."""
    rel = module.removeprefix("offroad_sim.")
    best, depth = None, -1
    for i, names in enumerate(LAYERS):
        for name in names:
            if (rel == name or rel.startswith(name + ".")) and name.count(".") > depth:
                best, depth = i, name.count(".")
    if best is None:
        raise AssertionError(f"{module} is in no layer; add it to LAYERS in {__file__}")
    return best


def _target(module: str, node: ast.ImportFrom, alias: str) -> str:
    """The module an ``from X import name`` reaches: ``X.name`` when that is a module, else ``X``."""
    base = node.module or ""
    if node.level:
        package = module if MODULES[module].name == "__init__.py" else module.rsplit(".", 1)[0]
        for _ in range(node.level - 1):
            package = package.rsplit(".", 1)[0]
        base = f"{package}.{base}" if base else package
    return f"{base}.{alias}" if f"{base}.{alias}" in MODULES else base


def imports(module: str) -> list[tuple[str, int, bool]]:
    """(imported module, line, inside a function) for every import statement of ``module``."""
    tree = ast.parse(MODULES[module].read_text())
    nested: set[int] = set()
    for fn in ast.walk(tree):
        if isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef):
            nested |= {id(n) for n in ast.walk(fn) if n is not fn}
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno, id(node) in nested) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            out += [(_target(module, node, a.name), node.lineno, id(node) in nested) for a in node.names]
    return out


def internal_edges() -> list[tuple[str, str, int]]:
    """(importer, imported, line) between offroad_sim modules; the package root (its version and the
    facade of public names) is left out on both ends."""
    edges = []
    for module in MODULES:
        if module == "offroad_sim":
            continue
        for target, line, _ in imports(module):
            if target.startswith("offroad_sim.") and target != module:
                edges.append((module, target, line))
    return edges


def test_every_module_is_in_a_layer():
    for module in MODULES:
        if module != "offroad_sim":
            layer_of(module)


def test_no_module_imports_a_higher_layer():
    upward = [
        f"{src} (line {line}) imports {dst}: layer {LAYERS[layer_of(dst)]} is above {LAYERS[layer_of(src)]}"
        for src, dst, line in internal_edges()
        if layer_of(dst) > layer_of(src)
    ]
    assert not upward, "\n".join(upward)


def test_no_import_cycle():
    graph: dict[str, set[str]] = {m: set() for m in MODULES}
    for src, dst, _ in internal_edges():
        if dst in graph:
            graph[src].add(dst)
    # Tarjan's strongly connected components, iteratively.
    index, low, on, stack, cycles, counter = {}, {}, set(), [], [], [0]

    def visit(root: str) -> None:
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter[0]
        counter[0] += 1
        stack.append(root)
        on.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = counter[0]
                    counter[0] += 1
                    stack.append(child)
                    on.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                elif child in on:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    cycles.append(sorted(component))

    for module in sorted(graph):
        if module not in index:
            visit(module)
    assert not cycles, f"import cycles: {cycles}"


def test_lazy_imports_of_heavy_optional_libraries_are_the_listed_ones():
    found = {
        (module, target.split(".")[0])
        for module in MODULES
        for target, _, lazy in imports(module)
        if lazy and target.split(".")[0] in LAZY_HEAVY
    }
    assert found == LAZY_HEAVY_IMPORTS


def test_the_checker_sees_function_level_and_relative_imports(tmp_path):
    """The test's own parser: an upward import inside a function is found, with its layer."""
    fake = "offroad_sim.world._probe"
    MODULES[fake] = tmp_path / "_probe.py"
    MODULES[fake].write_text(
        "def f():\n    from offroad_sim.rollout import run_driver\n    from . import types\n"
    )
    try:
        found = imports(fake)
    finally:
        del MODULES[fake]
    assert ("offroad_sim.rollout", 2, True) in found and ("offroad_sim.world.types", 3, True) in found
    assert layer_of("offroad_sim.rollout") > layer_of(fake)


@pytest.mark.parametrize(
    "name",
    ["ENV_ID", "TraversalScore", "SegmentationObservation", "VecSegmentation", "ObservationSpec", "policy_kwargs",
     "load_policy", "case_world", "load_segmenter", "Segmenter", "Segmentation"],
)  # fmt: skip
def test_public_names_import_from_the_package(name):
    import offroad_sim

    assert getattr(offroad_sim, name) is not None and name in offroad_sim.__all__


@pytest.mark.parametrize(
    ("old", "new", "name"),
    [
        ("offroad_sim.perception.segmenter", "offroad_sim.perception.runtime.segmenter", "Segmentation"),
        ("offroad_sim.perception.inference", "offroad_sim.perception.runtime.load", "load_segmenter"),
        ("offroad_sim.perception.palettes", "offroad_sim.perception.data.palettes", "load_palette"),
        ("offroad_sim.eval.episode", "offroad_sim.rollout.runner", "run_driver"),
        ("offroad_sim.eval.pool", "offroad_sim.rollout.pool", "run_jobs"),
    ],
)
def test_moved_module_paths_still_import_with_a_deprecation_warning(old, new, name):
    import importlib
    import sys

    sys.modules.pop(old, None)
    with pytest.warns(DeprecationWarning, match=new.rsplit(".", 1)[0]):
        module = importlib.import_module(old)
    assert getattr(module, name) is getattr(importlib.import_module(new), name)
