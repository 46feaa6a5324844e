"""The public API is what ``__all__`` says: sorted, complete, defined, importable, documented.

Covered: the root package and every public subpackage or module of ``vplnet`` that defines
``__all__``, found with ``pkgutil.walk_packages`` (a module is public when no part of its
dotted name starts with ``_``).  Every extra is installed for the suite (``.[test]``), so a
module that needs one is imported and checked like any other; an import error fails its tests.
"""

import __future__
import collections
import importlib
import inspect
import pkgutil
import re
import types

import pytest

import vplnet

_DISCOVERY_ERRORS = []


def _public_modules():
    names = ["vplnet"]
    packages = {"vplnet"}
    for info in pkgutil.walk_packages(vplnet.__path__, "vplnet.", onerror=_DISCOVERY_ERRORS.append):
        if any(part.startswith("_") for part in info.name.split(".")):
            continue
        names.append(info.name)
        if info.ispkg:
            packages.add(info.name)
    return names, packages


_NAMES, _PACKAGES = _public_modules()
_SUBPACKAGES = sorted(_PACKAGES - {"vplnet"})


def _exporting():
    """The modules with ``__all__`` (every package, which ``test_package_defines_all`` checks)."""
    found = []
    for name in _NAMES:
        try:
            module = importlib.import_module(name)
        except Exception:  # noqa: BLE001 -- reported by test_public_modules_import
            found.append(name)
            continue
        if name in _PACKAGES or hasattr(module, "__all__"):
            found.append(name)
    return found


_EXPORTING = _exporting()

# the modules whose ``__all__`` does not list every public name, where the fix lies in a file
# being edited elsewhere; strict, so the fix turns the xfail into a failure to remove it
_INCOMPLETE = {}  # module -> why its __all__ is knowingly incomplete (strict xfail)


def _all(name):
    module = importlib.import_module(name)
    assert hasattr(module, "__all__"), f"{name} defines no __all__"
    return module, list(module.__all__)


def _params(names, xfails=None):
    xfails = xfails or {}
    return [pytest.param(n, marks=pytest.mark.xfail(strict=True, reason=xfails[n]))
            if n in xfails else n for n in names]


def test_discovery_found_every_package():
    assert not _DISCOVERY_ERRORS, f"walk_packages could not import {_DISCOVERY_ERRORS}"
    # the layout the README names; a package that is not found is not checked
    for expected in ("cli", "data", "evaluation", "features", "io", "live", "nets", "plots",
                     "report", "sim"):
        assert f"vplnet.{expected}" in _PACKAGES


@pytest.mark.parametrize("name", _NAMES)
def test_public_modules_import(name):
    importlib.import_module(name)


@pytest.mark.parametrize("name", _SUBPACKAGES)
def test_package_defines_all(name):
    module = importlib.import_module(name)
    assert isinstance(getattr(module, "__all__", None), (list, tuple)), \
        f"{name} defines no __all__ list"


@pytest.mark.parametrize("name", _EXPORTING)
def test_all_names_are_strings_listed_once_and_sorted(name):
    _, names = _all(name)
    bad = [n for n in names if not isinstance(n, str)]
    assert not bad, f"{name}.__all__ holds non-strings {bad}"
    twice = sorted(n for n, count in collections.Counter(names).items() if count > 1)
    assert not twice, f"{name}.__all__ lists {twice} more than once"
    assert names == sorted(names), f"{name}.__all__ is not sorted"


@pytest.mark.parametrize("name", _params(_EXPORTING, _INCOMPLETE))
def test_all_is_complete(name):
    module, names = _all(name)
    public = {n for n, v in vars(module).items()
              if not n.startswith("_")
              and not isinstance(v, (types.ModuleType, __future__._Feature))}
    if module is vplnet:
        public.add("__version__")
    assert not public - set(names), f"{name}: public names missing from __all__: " \
                                    f"{sorted(public - set(names))}"
    assert not set(names) - public, f"{name}.__all__ lists non-public names or modules: " \
                                    f"{sorted(set(names) - public)}"


@pytest.mark.parametrize("name", _EXPORTING)
def test_all_names_are_defined(name):
    module, names = _all(name)
    missing = [n for n in names if not hasattr(module, n)]
    assert not missing, f"{name}.__all__ names undefined attributes {missing}"


@pytest.mark.parametrize("name", _EXPORTING)
def test_all_names_are_importable(name):
    _, names = _all(name)
    failed = []
    for member in names:
        try:
            exec(f"from {name} import {member}", {})  # noqa: S102 -- names come from __all__
        except Exception as exc:  # noqa: BLE001
            failed.append(f"{member} ({type(exc).__name__}: {exc})")
    assert not failed, f"cannot import from {name}: {failed}"
    exec(f"from {name} import *", {})  # noqa: S102


def _undocumented(obj):
    """Why ``obj``'s docstring does not count, or ``None`` if it does."""
    if not (inspect.getdoc(obj) or "").strip():
        return "no docstring"
    if inspect.isclass(obj) and (obj.__module__ or "").split(".")[0] == "vplnet":
        own = (obj.__dict__.get("__doc__") or "").strip()
        if not own:
            return "only an inherited docstring"
        # dataclasses and named tuples write their signature as the docstring
        if re.fullmatch(rf"{re.escape(obj.__name__)}\(.*\)", own, re.S):
            return "only the generated signature as docstring"
    return None


@pytest.mark.parametrize("name", _EXPORTING)
def test_exported_classes_and_functions_are_documented(name):
    module, names = _all(name)
    problems = []
    for member in names:
        obj = getattr(module, member, None)
        if inspect.isclass(obj) or inspect.isroutine(obj):
            why = _undocumented(obj)
            if why:
                problems.append(f"{name}.{member}: {why}")
    assert not problems, "\n".join(problems)


def test_version():
    assert vplnet.__version__.count(".") == 2
