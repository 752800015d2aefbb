"""The import graph of the packages: every import (function-level ones included) points down the
layers below, and no module reaches itself through imports. landmark/ is a library of its own: it
never imports iris_vision."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("iris_common", "landmark", "iris_vision")
# Lowest first. A module may import its own component and those of lower layers, nothing beside or above.
LAYERS = [
    ["iris_common"],
    ["landmark"],
    ["iris_vision.gl_backend", "iris_vision.interrupts", "iris_vision.cli", "iris_vision.worker_process",
     "iris_vision.config_files"],
    ["iris_vision.workers"],
    ["iris_vision.render"],
    ["iris_vision.envs"],
    ["iris_vision.data"],
    ["iris_vision.demos", "iris_vision.algos", "iris_vision.datasets", "iris_vision.viz"],
    ["iris_vision.training", "iris_vision.eval"],
    ["iris_vision.experiment"],
    ["iris_vision.scripts"],
]
LAYER = {component: i for i, layer in enumerate(LAYERS) for component in layer}


def modules() -> dict[str, Path]:
    found = {}
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            parts = path.relative_to(ROOT).with_suffix("").parts
            found[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return found


def imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The project modules `name` imports anywhere in its file (from-imports of a package's names count as the package)."""
    out = set()
    is_package = path.name == "__init__.py"
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: from the module's own package
                package = name.split(".") if is_package else name.split(".")[:-1]
                base = ".".join(package[:len(package) - node.level + 1] + ([base] if base else []))
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names]
        else:
            continue
        for target in targets:
            while target and target not in known:
                target = target.rpartition(".")[0]
            if target and target != name:
                out.add(target)
    return out


def component(module: str) -> str:
    parts = module.split(".")
    for n in (2, 1):
        if ".".join(parts[:n]) in LAYER:
            return ".".join(parts[:n])
    if module == "iris_vision":  # the package's own __init__
        return LAYERS[2][0]
    raise AssertionError(f"{module} is in no layer of tests/test_layers.py: add its package to LAYERS")


def graph() -> dict[str, set[str]]:
    found = modules()
    return {name: imports(name, path, set(found)) for name, path in found.items()}


def test_imports_point_down_the_layers():
    wrong = []
    for module, targets in graph().items():
        mine = component(module)
        for target in targets:
            theirs = component(target)
            if theirs != mine and LAYER[theirs] >= LAYER[mine]:
                wrong.append(f"{module} -> {target}")
    assert not wrong, "imports beside or up the layers:\n" + "\n".join(sorted(wrong))


def test_no_import_cycles():
    edges = graph()
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    cycles = []

    def visit(module: str, path: list[str]) -> None:
        state[module] = 1
        for target in sorted(edges[module]):
            if state.get(target) == 1:
                cycles.append(" -> ".join(path[path.index(target):] + [target]))
            elif target not in state:
                visit(target, path + [target])
        state[module] = 2

    for module in sorted(edges):
        if module not in state:
            visit(module, [module])
    assert not cycles, "import cycles:\n" + "\n".join(cycles)
