"""The package's folders are its layers: an import may only point to an earlier layer (or to its
own), and no two modules may import each other, directly or round a longer cycle.

The imports are read from the source with :mod:`ast` — every ``import`` statement, at module
level or inside a function — so a lazy import cannot hide an upward dependency.
"""
import ast
from pathlib import Path

import pytest

PACKAGE = "nutrunner_lib"
ROOT = Path(__file__).resolve().parent.parent / PACKAGE

#: The layers in dependency order; a module may import from its own layer and those before it.
LAYERS = (("checks", "_lazy"), ("models",), ("controllers",), ("params",), ("sim",),
          ("studies",), ("display",), ("workbook",))
#: The package's front door (``import nutrunner_lib``, ``python -m nutrunner_lib``) may import
#: from any layer.
FACADE = (PACKAGE, f"{PACKAGE}.__main__")


def layer_of(module: str) -> int:
    """Index of the layer of ``nutrunner_lib.<part>...``."""
    part = module.split(".")[1]
    for k, names in enumerate(LAYERS):
        if part in names:
            return k
    raise AssertionError(f"{module}: its folder {part!r} is in no layer of {LAYERS}; add it to "
                         f"tests/test_layers.py in its place")


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports_of(module: str, source: str, is_package: bool, known=()) -> set[str]:
    """The package modules that ``source`` (the text of ``module``) imports: for ``from X
    import a, b`` the modules ``X.a``, ``X.b`` where they are modules, else ``X``."""
    base = module.split(".") if is_package else module.split(".")[:-1]
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.split(".")[0] == PACKAGE}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                anchor = base[:len(base) - node.level + 1]
                target = ".".join(anchor + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] != PACKAGE:
                continue
            # ``from . import motor``: the names may be modules themselves
            subs = {f"{target}.{a.name}" for a in node.names} & set(known)
            found |= subs or {target}
    return found


def package_sources() -> dict[str, tuple[str, bool]]:
    return {module_name(p): (p.read_text(encoding="utf-8"), p.name == "__init__.py")
            for p in sorted(ROOT.rglob("*.py"))}


def violations(sources: dict[str, tuple[str, bool]]) -> list[str]:
    """Every import that points to a later layer, and every import cycle, as messages."""
    known = set(sources)
    graph, out = {}, []
    for module, (source, is_package) in sources.items():
        targets = {t for t in imports_of(module, source, is_package, known) if t in known}
        graph[module] = targets - {module}
        if module in FACADE:
            continue
        for t in sorted(targets):
            if t == PACKAGE:
                out.append(f"{module} imports the package front door {t}")
            elif t not in FACADE and layer_of(t) > layer_of(module):
                out.append(f"{module} (layer {layer_of(module)}, "
                           f"{'/'.join(LAYERS[layer_of(module)])}) imports {t} (layer "
                           f"{layer_of(t)}, {'/'.join(LAYERS[layer_of(t)])}): an upward import")
    # cycles: a depth-first search over the module graph (a sub-package's __init__ counts as
    # its own module; importing ``pkg.sub.mod`` also runs ``pkg.sub``)
    state = {}

    def visit(m, path):
        state[m] = "open"
        for t in sorted(graph.get(m, ())):
            if t in FACADE:
                continue
            if state.get(t) == "open":
                cycle = path[path.index(t):] + [t]
                out.append("import cycle: " + " -> ".join(cycle))
            elif t not in state:
                visit(t, path + [t])
        state[m] = "done"

    for m in sorted(graph):
        if m not in state and m not in FACADE:
            visit(m, [m])
    return out


def test_every_module_sits_in_a_layer():
    for module in package_sources():
        if module not in FACADE:
            layer_of(module)


def test_no_upward_import_and_no_cycle():
    found = violations(package_sources())
    assert not found, "\n".join(found)


@pytest.mark.parametrize("module, source, expected", [
    ("nutrunner_lib.models.motor", "from ..sim import solver", "upward import"),
    ("nutrunner_lib.models.motor", "def f():\n    from ..studies.tightening import clamp_run",
     "upward import"),
    ("nutrunner_lib.controllers.pd", "import nutrunner_lib.display.widgets", "upward import"),
    ("nutrunner_lib.sim.loop", "from .. import params", None),        # an earlier layer: fine
])
def test_the_check_catches_an_upward_import(module, source, expected):
    """The checker itself: an upward import, even one hidden in a function, is found."""
    sources = package_sources()
    sources[module] = (sources[module][0] + "\n" + source + "\n", False)
    found = [v for v in violations(sources) if v.startswith(module + " ")]
    if expected is None:
        assert not found
    else:
        assert any(expected in v for v in found), found


def test_the_check_catches_a_cycle():
    sources = package_sources()
    a, b = "nutrunner_lib.sim.exact", "nutrunner_lib.sim.batch"
    sources[a] = (sources[a][0] + "\nfrom . import batch\n", False)
    assert any(v.startswith("import cycle") and a in v and b in v
               for v in violations(sources))
