"""Helpers of the hostile-input suites (tests/test_hostile_files.py,
tests/io/test_model_file_hostile.py, the output-path tests): a time and memory bound around
a block, a probe interpreter in which readers that hang or eat memory cannot hang or
exhaust the test run, and a hash of a folder tree (to show an input left unchanged)."""

import hashlib
import json
import os
import subprocess
import sys
import time
import tracemalloc
from contextlib import contextmanager
from pathlib import Path


def tree_hash(root):
    """Every path under ``root`` with its kind and bytes (links by their target)."""
    h = hashlib.sha256()
    root = Path(root)
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames.sort()
        for name in sorted(dirnames + filenames):
            p = Path(dirpath) / name
            rel = str(p.relative_to(root)).encode()
            if p.is_symlink():
                h.update(b"L" + rel + os.readlink(p).encode())
            elif p.is_file():
                h.update(b"F" + rel + p.read_bytes())
            else:
                h.update(b"D" + rel)
    return h.hexdigest()


@contextmanager
def bounded(seconds, megabytes):
    """Fail unless the block ends within ``seconds`` with a traced peak under ``megabytes``."""
    tracemalloc.start()
    t0 = time.perf_counter()
    try:
        yield
    finally:
        elapsed = time.perf_counter() - t0
        peak = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
    assert elapsed < seconds, f"took {elapsed:.2f} s; expected under {seconds} s"
    assert peak < megabytes, f"peak memory {peak:.0f} MiB; expected under {megabytes} MiB"


def memory_limit(memory_mb):
    """A ``preexec_fn`` that caps the child's address space at ``memory_mb`` MiB."""
    def limit():
        import resource

        resource.setrlimit(resource.RLIMIT_AS, (memory_mb * 2**20, memory_mb * 2**20))

    return limit


PROBE = r"""
import contextlib, io, json, os, sys, threading, time
import vplnet.cli, vplnet.data, vplnet.evaluation, vplnet.io  # imported before the timing
cases, out = json.loads(sys.stdin.read()), {}
for case in cases:
    box = {}
    def run(code=case["code"], box=box):
        o, e = io.StringIO(), io.StringIO()
        t0 = time.perf_counter()
        try:
            with contextlib.redirect_stdout(o), contextlib.redirect_stderr(e):
                ns = {}
                exec(code, ns)
            box["result"] = ns.get("result")
        except BaseException as exc:
            box["error"] = f"{type(exc).__name__}: {exc}"
        box.update(seconds=time.perf_counter() - t0, out=o.getvalue(), err=e.getvalue())
    t = threading.Thread(target=run, daemon=True)
    t.start()
    t.join(case["timeout"])
    if t.is_alive():
        box = {"hung": True}
        for fifo in case["unblock"]:  # let a reader blocked on a FIFO go
            try:
                os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
            except OSError:
                pass
    out[case["id"]] = box
sys.__stdout__.write(json.dumps(out, default=repr))
sys.__stdout__.flush()
os._exit(0)
"""


def probe(cases, *, memory_mb=2000):
    """Every case (``id``, ``code`` setting ``result``, ``timeout``, ``unblock``: FIFOs to
    open for writing if it hangs) in one fresh interpreter under a memory limit, each in a
    thread with its own time limit: {id: {result | error | hung, seconds, out, err}}.  A
    reader that hangs or eats memory (the defects guarded against) can neither hang nor
    exhaust the test run, and one interpreter start serves every case."""
    cases = [{"timeout": 10, "unblock": [], **c} for c in cases]
    p = subprocess.run([sys.executable, "-c", PROBE], input=json.dumps(cases),
                       capture_output=True, text=True, preexec_fn=memory_limit(memory_mb),
                       timeout=sum(c["timeout"] for c in cases) + 60)
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads(p.stdout)
