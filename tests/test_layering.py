"""The layering rule of the README's architecture section, checked on the source (ast).

Every ``import`` in ``mctp/`` (module level or inside a function) must point to a module
of the same layer or a lower one; no name starting with ``_`` may be imported from, or
read off, another mctp module; and the module import graph has no cycle.
"""

from __future__ import annotations

import ast
from pathlib import Path

import networkx as nx
import pytest

ROOT = Path(__file__).resolve().parent.parent / "mctp"

#: Layers from the bottom up, each a set of folders (or the one root module
#: ``mctp.errors``); a module's layer is that of the folder it is in.
#: ``mctp`` itself (``__init__``, the lazy public API) and ``mctp.__main__`` sit on top.
LAYERS = (
    ("support", ("mctp.errors", "mctp.support")),
    ("domain", ("mctp.domain",)),
    ("geometry", ("mctp.geometry",)),
    ("scenario", ("mctp.scenario",)),
    ("models", ("mctp.models",)),
    ("plans", ("mctp.plans",)),
    ("solvers", ("mctp.solvers",)),
    ("pipeline", ("mctp.pipeline",)),
    ("applications", ("mctp.export", "mctp.figures", "mctp.experiments")),
    ("cli", ("mctp.cli", "mctp.__main__")),
    ("api", ("mctp",)),
)
#: The only modules allowed directly in ``mctp/``.
ROOT_MODULES = {"mctp", "mctp.errors", "mctp.__main__"}
RANK = {prefix: rank for rank, (_, prefixes) in enumerate(LAYERS) for prefix in prefixes}


def module_name(path: Path) -> str:
    """``mctp.x.y`` of a file under ``mctp/``."""
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


MODULES = {module_name(p): p for p in sorted(ROOT.rglob("*.py"))}


def layer_of(module: str) -> int:
    """The rank of ``module``'s layer: the folder (or root module) it is in, exactly."""
    if module in RANK:
        return RANK[module]
    parts = module.split(".")
    if len(parts) < 3 and module not in ROOT_MODULES:
        raise AssertionError(f"{module} is a loose module in mctp/: move it into a layer's "
                             "folder (see LAYERS)")
    folder = ".".join(parts[:2])
    if folder not in RANK:
        raise AssertionError(f"{module} is in no layer: add its folder {folder} to LAYERS")
    return RANK[folder]


def resolve(name: str) -> str | None:
    """The mctp module ``name`` refers to (a module, or the package it is in)."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def imports(module: str) -> list[tuple[str, int, str | None]]:
    """``(target module, line, imported name)`` for every mctp import in ``module``."""
    path = MODULES[module]
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(resolve(a.name), node.lineno, None) for a in node.names
                    if a.name.split(".")[0] == "mctp"]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package.split(".")[:len(package.split(".")) - node.level + 1]
                                + ([node.module] if node.module else []))
            if base.split(".")[0] != "mctp":
                continue
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                if sub in MODULES:
                    out.append((sub, node.lineno, None))
                else:
                    out.append((resolve(base), node.lineno, alias.name))
    return out


def private_attribute_reads(module: str) -> list[tuple[int, str]]:
    """``(line, 'alias._name')`` where an imported mctp module's private name is read."""
    tree = ast.parse(MODULES[module].read_text(encoding="utf-8"))
    aliases: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            aliases |= {a.asname for a in node.names if a.asname and a.name.startswith("mctp")}
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("mctp"):
            aliases |= {a.asname or a.name for a in node.names
                        if f"{node.module}.{a.name}" in MODULES}
    return [(node.lineno, f"{node.value.id}.{node.attr}") for node in ast.walk(tree)
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
            and node.value.id in aliases and node.attr.startswith("_")
            and not node.attr.startswith("__")]


def test_every_module_is_in_a_layer():
    """Every module is in a layer's folder: a new folder or a loose root module fails."""
    for module in MODULES:
        layer_of(module)


@pytest.mark.parametrize(("module", "message"), [
    ("mctp.helpers", "loose module"),
    ("mctp.gadgets.widget", "no layer"),
])
def test_a_misplaced_module_fails(monkeypatch, module, message):
    """A module planted in ``mctp/`` root, or in a folder that is no layer, is reported."""
    monkeypatch.setitem(MODULES, module, ROOT / "x.py")
    with pytest.raises(AssertionError, match=message):
        test_every_module_is_in_a_layer()


def test_imports_point_down_only():
    """No module imports a module of a higher layer."""
    wrong = []
    for module in MODULES:
        for target, line, _ in imports(module):
            if target is not None and layer_of(target) > layer_of(module):
                wrong.append(f"{MODULES[module].relative_to(ROOT.parent)}:{line}: {module} "
                             f"({LAYERS[layer_of(module)][0]}) imports {target} "
                             f"({LAYERS[layer_of(target)][0]})")
    assert not wrong, "\n".join(wrong)


def test_no_private_name_crosses_modules():
    """``from mctp.x import _y`` and ``x._y`` on an imported mctp module are refused."""
    wrong = []
    for module in MODULES:
        for target, line, name in imports(module):
            if name is not None and name.startswith("_") and target != module:
                wrong.append(f"{module}:{line}: imports {name} from {target}")
        for line, attribute in private_attribute_reads(module):
            wrong.append(f"{module}:{line}: reads {attribute}")
    assert not wrong, "\n".join(wrong)


def test_no_import_cycle():
    """The graph of imports between mctp modules is acyclic."""
    graph = nx.DiGraph()
    graph.add_nodes_from(MODULES)
    for module in MODULES:
        graph.add_edges_from((module, target) for target, _, _ in imports(module)
                             if target is not None and target != module)
    cycles = [c for c in nx.simple_cycles(graph)][:5]
    assert not cycles, cycles


@pytest.mark.parametrize(("source", "check", "message"), [
    ("from mctp.cli import main\n", test_imports_point_down_only, "imports mctp.cli"),
    ("from mctp.geometry.flight.kinematics import _x\n", test_no_private_name_crosses_modules,
     "imports _x"),
    ("from mctp.geometry.flight import kinematics\nkinematics._x\n",
     test_no_private_name_crosses_modules, "reads kinematics._x"),
    ("import mctp.geometry._layering_probe\n", test_no_import_cycle, "_layering_probe"),
])
def test_the_checks_catch_a_bad_module(monkeypatch, source, check, message):
    """A geometry module importing the CLI, a private name, or itself is reported."""
    bad = ROOT / "geometry" / "_layering_probe.py"
    name = "mctp.geometry._layering_probe"
    monkeypatch.setitem(MODULES, name, bad)
    if "import mctp.geometry._layering_probe" in source:  # a cycle through a second module
        other = ROOT / "geometry" / "_layering_probe_b.py"
        monkeypatch.setitem(MODULES, name + "_b", other)
        texts = {bad: "import mctp.geometry._layering_probe_b\n", other: source}
    else:
        texts = {bad: source}
    real = Path.read_text
    monkeypatch.setattr(Path, "read_text", lambda self, encoding=None: texts[self]
                        if self in texts else real(self, encoding=encoding))
    with pytest.raises(AssertionError, match=message):
        check()
