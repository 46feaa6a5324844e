"""The teaching's refit worker (issue 20): started and warmed up when the Teacher starts, so
that a refit -- the first included -- compiles nothing and loads no numba kernel: every
kernel it runs is in the worker's memory already.  Checked with numba's own accounting
(the worker reports, per refit, the ``numba:compile`` events and the overloads its
dispatchers gained: ``RefitResult.jit``), not with a clock."""

import time

import pytest
from taught import NEW, Frame, copy_of, four_gestures

from vplnet.data import SetAppender, Window
from vplnet.live import Teacher


@pytest.fixture(scope="module")
def known(tmp_path_factory):
    """A set of four gestures (59 x 81 frames: the window is the frame), the paper's model
    trained on it, and frames of a fifth gesture to teach."""
    return four_gestures(tmp_path_factory.mktemp("warm"), 120)


def _copy(known, tmp_path):
    return copy_of(known, tmp_path)


def _label(teacher, images, start=0):
    for i, im in enumerate(images, start):
        teacher.frame(Frame(im, i), None, None)
        teacher.label(gesture=NEW)


def _refit(teacher, timeout=300):
    teacher.request_refit()
    assert teacher.poll() is None and teacher.refitting
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        teacher.wait(1.0)
        got = teacher.poll()
        if not teacher.refitting:
            assert teacher.results, teacher.failures
            return teacher.results[-1], got
    raise AssertionError("no refit result in time")


@pytest.mark.slow
def test_after_the_warm_up_no_refit_compiles_or_loads_a_kernel(tmp_path, known, monkeypatch):
    """A fresh install: numba's cache empty (``NUMBA_CACHE_DIR`` an empty folder, which the
    spawned worker inherits).  The warm-up compiles the kernels; the first refit, and the
    next one in the same worker after the swap, then compile none and load none."""
    n0, ups = _copy(known, tmp_path)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "numba-cache"))
    logs = []
    with SetAppender(tmp_path / "set", window=Window()) as app, \
            Teacher(tmp_path / "hands.npz", app, every=0, trained_rows=n0,
                    log=logs.append) as teacher:
        assert teacher.status()["worker"] in ("warming up", "ready")
        report = teacher.wait_ready(600)
        assert report is not None and report["ok"], (report, logs)
        jit = report["jit"]
        assert jit["compiled"] > 0 and jit["loaded"] > 0, jit  # it compiled: the cache was empty
        assert "vplnet.nets._kernels.wta_pass" in jit["kernels_compiled"]
        assert teacher.status()["worker"] == "ready"
        worker = teacher._proc.pid
        _label(teacher, ups[:6])
        first, accepted = _refit(teacher)
        assert first.jit is not None
        assert (first.jit["compiled"], first.jit["loaded"]) == (0, 0), first.jit
        assert first.jit["compile_s"] == 0
        if accepted is not None:
            teacher.load_swap(accepted)
        _label(teacher, ups[6:10], start=6)
        second, _ = _refit(teacher)
        assert (second.jit["compiled"], second.jit["loaded"]) == (0, 0), second.jit
        assert teacher._proc.pid == worker  # one worker served both
    assert any("refit worker warmed up" in m and "kernels compiled" in m for m in logs)
    assert not any("numba kernels its worker did not hold" in m for m in logs)


@pytest.mark.slow
def test_without_the_warm_up_the_first_refit_loads_its_kernels(tmp_path, known):
    """The control, so that the zeros above mean something: a worker started only at the
    refit (``warm_up=False``) gains the kernels during it -- from numba's cache or compiled
    -- and the teacher logs them."""
    n0, ups = _copy(known, tmp_path)
    logs = []
    with SetAppender(tmp_path / "set", window=Window()) as app, \
            Teacher(tmp_path / "hands.npz", app, every=0, trained_rows=n0, warm_up=False,
                    log=logs.append) as teacher:
        assert teacher.status()["worker"] == "none" and teacher.wait_ready(0) is None
        _label(teacher, ups[:6])
        result, _ = _refit(teacher)
        assert result.jit["loaded"] > 0, result.jit
        assert "vplnet.nets._kernels.wta_pass" in result.jit["kernels_loaded"]
        assert teacher.warm_up_report is None
    assert any("numba kernels its worker did not hold" in m for m in logs)
