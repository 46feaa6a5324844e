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
so a module that uses it depends on every layer), and no private name (``_x``) is imported
from another package, except the few listed in ``PRIVATE_ACROSS`` with the part of issue 10
that removes them (the list must only shrink: an entry that no longer occurs fails too).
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

# (importing module, imported module, name): why it is still there
PRIVATE_ACROSS = {
    ("vplnet.cli.demo", "vplnet.evaluation._protocols", "_LimitedBlas"):
        "issue 10 item 1: one fold runner owns its BLAS limit",
    ("vplnet.cli.sweep", "vplnet.evaluation._sweep", "_check_writable"):
        "issue 10 item 1/4: the sweep's plan + run, a thin CLI",
    ("vplnet.io._model_file", "vplnet.nets._vpl", "_Packed"):
        "issue 10 item 3: the nets own their saved state",
    ("vplnet.plots._common", "vplnet.nets._vpl", "_BaseVPL"):
        "issue 10 item 3: a public base class or protocol of the fitted nets",
    ("vplnet.report._build", "vplnet.evaluation._splits", "_table"):
        "issue 10 item 1: the target-table reader in its own module",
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


def _imports(module, path):
    """``(line, imported module, [names])`` of every import of vplnet in the file."""
    is_package = path.name == "__init__.py"
    here = module.split(".") if is_package else module.split(".")[:-1]
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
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


def test_no_new_private_name_is_taken_across_packages():
    found = _private_across()
    new = sorted(found - set(PRIVATE_ACROSS))
    assert not new, f"private names imported from another package: {new}"


def test_the_list_of_private_names_across_packages_only_shrinks():
    gone = sorted(set(PRIVATE_ACROSS) - _private_across())
    assert not gone, f"no longer imported, remove from PRIVATE_ACROSS: {gone}"
