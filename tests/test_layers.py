"""The package's layers point down: a contract on every import of every module.

The layers, bottom up (a module may import from its own layer and the ones below)::

    0  base: vplnet._version, _text, _atomic (atomic writes), _files (bounded reads)
    1  nets, features, data
    2  io, evaluation, _presets
    3  plots, sim
    4  report, live
    5  cli
    6  the root package (the facade) and __main__

Every ``import`` is read from the source with :mod:`ast` -- at module top and inside
functions alike -- so a lazy import cannot hide an upward one.  Also: no module inside the
package imports the root facade (``from vplnet import X``: the facade imports everything,
so a module that uses it depends on every layer), no private name (``_x``) is imported
from another package, and every import of vplnet sits at module top (one inside a function
hides a dependency from the reader; only the optional extras -- matplotlib, MuJoCo, OpenCV,
roslibpy, Dask, mcap -- are imported where they are used).
"""

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "vplnet"

LAYERS = {
    "_version": 0, "_text": 0, "_atomic": 0, "_files": 0,
    "nets": 1, "features": 1, "data": 1,
    "io": 2, "evaluation": 2, "_presets": 2,
    "plots": 3, "sim": 3,
    "report": 4, "live": 4,
    "cli": 5,
    "": 6, "__main__": 6,
}

def _modules():
    for path in sorted(SRC.rglob("*.py")):
        parts = path.relative_to(SRC.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        yield ".".join(parts), path


def _package(module):
    """The top-level part a module belongs to: ``vplnet.nets._vpl`` -> ``nets``."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def _imports(module, path, *, nested=False):
    """``(line, imported module, [names])`` of every import of vplnet in the file (with
    `nested`, only those inside a function or class body)."""
    is_package = path.name == "__init__.py"
    here = module.split(".") if is_package else module.split(".")[:-1]
    tree = ast.parse(path.read_text(encoding="utf-8"))
    top = {id(n) for n in _top_level(tree.body)}
    for node in ast.walk(tree):
        if nested and id(node) in top:
            continue
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[:len(here) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target == "vplnet" or target.startswith("vplnet."):
                yield node.lineno, target, [a.name for a in node.names]
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name == "vplnet" or a.name.startswith("vplnet."):
                    yield node.lineno, a.name, []


def _top_level(body):
    """The statements at module level, also those under ``if``/``try`` at module level."""
    for node in body:
        yield node
        if isinstance(node, (ast.If, ast.Try)):
            for part in (node.body, node.orelse, getattr(node, "finalbody", []),
                         *(h.body for h in getattr(node, "handlers", []))):
                yield from _top_level(part)


MODULES = list(_modules())


def test_every_package_has_a_layer():
    missing = sorted({_package(m) for m, _ in MODULES} - set(LAYERS))
    assert not missing, f"packages without a layer in tests/test_layers.py: {missing}"


@pytest.mark.parametrize("module,path", MODULES, ids=[m for m, _ in MODULES])
def test_imports_point_down_and_not_at_the_facade(module, path):
    mine = LAYERS[_package(module)]
    bad = []
    for line, target, names in _imports(module, path):
        if target == "vplnet" and _package(module) not in ("", "__main__"):
            bad.append(f"line {line}: imports the root facade ({', '.join(names) or target})")
            continue
        theirs = LAYERS.get(_package(target))
        if theirs is not None and theirs > mine:
            bad.append(f"line {line}: {target} is layer {theirs}, above this module's {mine}")
    assert not bad, f"{module}:\n  " + "\n  ".join(bad)


def _private_across():
    found = set()
    for module, path in MODULES:
        for _, target, names in _imports(module, path):
            if _package(target) == _package(module):
                continue
            found |= {(module, target, n) for n in names
                      if n.startswith("_") and not n.startswith("__")}
    return found


def test_no_private_name_is_taken_across_packages():
    found = sorted(_private_across())
    assert not found, ("private names imported from another package (make the name public "
                       f"in its module, or move the code): {found}")


def _lazy():
    return {(module, target) for module, path in MODULES
            for _, target, _ in _imports(module, path, nested=True)}


def test_imports_of_vplnet_are_at_module_top():
    found = sorted(_lazy())
    assert not found, f"imports of vplnet inside a function (move them to the top): {found}"
