"""What numba did in a stretch of code: the kernels it compiled, those it loaded from its cache.

:class:`JitActivity` is how the teaching's refit worker (:mod:`vplnet.live._refit`) shows that
its warm-up left nothing for a refit to compile: every compiled kernel of vplnet is a numba
dispatcher in one of its modules, and each signature a dispatcher has in memory is one
*overload*.  A call of a signature the process does not hold yet adds one: loaded from
numba's on-disk cache (``cache=True``) when it is there, else compiled (a ``numba:compile``
event, numba's own instrumentation).  So over a stretch of code:

* ``loaded`` -- the overloads added to vplnet's dispatchers (from the cache or compiled):
  zero when everything it ran was already in memory;
* ``compiled`` -- the ``numba:compile`` events of vplnet's kernels (nested ones included:
  a kernel that calls another compiles both); ``compile_s`` the wall time of the
  outermost compilations (numba's own helpers included);
* ``from_cache = loaded - compiled`` (per kernel, at least 0).

Kernels are counted by their qualified name (``vplnet.nets._kernels.wta_pass``).  Only the
calling process is seen (numba's caches are per process).
"""

from __future__ import annotations

import sys
import threading
import time
from collections import Counter

from numba.core import event as _event
from numba.core.dispatcher import Dispatcher

__all__ = ["JitActivity", "vplnet_dispatchers"]


def vplnet_dispatchers():
    """``{qualified name: dispatcher}`` of the numba kernels in vplnet's imported modules."""
    found = {}
    for name, mod in list(sys.modules.items()):
        if mod is None or not (name == "vplnet" or name.startswith("vplnet.")):
            continue
        for value in list(vars(mod).values()):
            if isinstance(value, Dispatcher):
                py = value.py_func
                found.setdefault(f"{py.__module__}.{py.__qualname__}", value)
    return found


def _overloads():
    return {k: len(d.overloads) for k, d in vplnet_dispatchers().items()}


def _kernel_name(dispatcher):
    py = getattr(dispatcher, "py_func", None)
    if py is None:
        return None
    return f"{py.__module__}.{py.__qualname__}"


class _Listener(_event.Listener):
    def __init__(self, owner):
        self.owner = owner
        self.depth = 0
        self.t0 = 0.0

    def on_start(self, ev):
        if threading.get_ident() != self.owner._thread:
            return
        if self.depth == 0:
            self.t0 = time.perf_counter()
        self.depth += 1
        name = _kernel_name(ev.data.get("dispatcher")) if isinstance(ev.data, dict) else None
        if name is not None and name.startswith("vplnet."):
            self.owner._compiled[name] += 1

    def on_end(self, ev):
        if threading.get_ident() != self.owner._thread or self.depth == 0:
            return
        self.depth -= 1
        if self.depth == 0:
            self.owner.compile_s += time.perf_counter() - self.t0


class JitActivity:
    """Count what numba compiles and loads inside a ``with`` block (see the module).

    Attributes (after the block; read as :meth:`summary`)
    ----------
    compiled : dict of str to int
        ``numba:compile`` events per vplnet kernel.
    loaded : dict of str to int
        Overloads added per vplnet kernel (compiled or from the cache).
    compile_s : float
        Wall seconds in the outermost compilations.
    seconds : float
        Wall seconds of the block.
    """

    def __init__(self):
        self._compiled = Counter()
        self.loaded = {}
        self.compile_s = 0.0
        self.seconds = 0.0
        self._thread = None
        self._listener = None
        self._before = None
        self._t0 = 0.0

    def __enter__(self):
        self._thread = threading.get_ident()
        self._before = _overloads()
        self._listener = _Listener(self)
        _event.register("numba:compile", self._listener)
        self._t0 = time.perf_counter()
        return self

    def __exit__(self, *exc):
        self.seconds = time.perf_counter() - self._t0
        _event.unregister("numba:compile", self._listener)
        after = _overloads()
        self.loaded = {k: n - self._before.get(k, 0) for k, n in after.items()
                       if n > self._before.get(k, 0)}
        return False

    @property
    def compiled(self):
        return dict(self._compiled)

    def summary(self):
        """Plain values (JSON; what the refit worker sends): ``compiled``, ``from_cache``,
        ``loaded`` (counts), ``compile_s``, ``seconds``, ``kernels_compiled`` and
        ``kernels_loaded`` (sorted names)."""
        compiled = self.compiled
        loaded = sum(self.loaded.values())
        from_cache = sum(max(0, n - compiled.get(k, 0)) for k, n in self.loaded.items())
        return {"compiled": sum(compiled.values()), "from_cache": from_cache, "loaded": loaded,
                "compile_s": round(self.compile_s, 4), "seconds": round(self.seconds, 4),
                "kernels_compiled": sorted(compiled), "kernels_loaded": sorted(self.loaded)}
