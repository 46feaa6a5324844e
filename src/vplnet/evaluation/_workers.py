"""How every fit of the fold runner runs: with one BLAS thread (:class:`LimitedBlas`), and in
joblib worker processes that die with the process that started them.

joblib's default backend (loky) keeps its worker processes for reuse and ends them after
``idle_worker_timeout`` (300 s) without work.  A parent that is SIGKILLed (or dies of the
out-of-memory killer) cannot tell them to go, and they have no watch on their parent: a
killed ``vplnet sweep`` left its workers for 334 s (measured: 300 s idle timeout after
the tasks they held).  :func:`workers_die_with_parent` starts loky's workers with an
initializer that watches the parent: a thread in each worker checks every
``_POLL_S`` seconds that its parent is still the process that started it and, if not,
ends the worker (``os._exit``).  A worker busy in compiled code that holds the GIL exits
when that task returns the GIL; an idle one within ``_POLL_S``.

Only joblib's default backend is changed, and only inside the block; a backend the
caller chose (``joblib.parallel_config(backend=...)``, Dask) is left as it is.
"""

from __future__ import annotations

import contextlib
import os
import threading
import time

from joblib import parallel_config
from joblib.parallel import get_active_backend
from sklearn.base import BaseEstimator, clone
from threadpoolctl import threadpool_limits

__all__ = ["LimitedBlas", "workers_die_with_parent"]

_POLL_S = 0.5


def _watch_parent(parent_pid):
    """The loky initializer: end this worker when ``parent_pid`` is no longer its parent."""
    def watch():
        while True:
            if os.getppid() != parent_pid:
                os._exit(1)  # the parent is gone: nothing will ever collect our results
            time.sleep(_POLL_S)

    if os.getppid() != parent_pid:  # the parent died while this worker started
        os._exit(1)
    threading.Thread(target=watch, name="vplnet-parent-watch", daemon=True).start()


@contextlib.contextmanager
def workers_die_with_parent():
    """Within the block, joblib's default (loky) workers exit when this process dies."""
    backend, _ = get_active_backend()
    if type(backend).__name__ != "LokyBackend" or getattr(backend, "backend_kwargs", None):
        yield  # not the default backend (or one configured by the caller): leave it
        return
    with parallel_config(backend="loky", initializer=_watch_parent,
                         initargs=(os.getpid(),)):
        yield


class LimitedBlas(BaseEstimator):
    """Fit and predict `estimator` with at most `threads` BLAS threads.

    A fold is a small problem (a few hundred windows); multi-threaded BLAS gains nothing
    there, can slow it down many times over when the threads compete for the cores, and
    changes the floating-point summation order -- and so, rarely, a prediction -- with the
    thread count.  One thread per fit, in the main process or in a worker alike, makes the
    result independent of ``n_jobs``.

    Parameters
    ----------
    estimator : estimator object
        Cloned by ``fit``.
    threads : int, default=1
        BLAS threads of ``fit`` and ``predict``.
    """

    def __init__(self, estimator, threads=1):
        self.estimator = estimator
        self.threads = threads

    def fit(self, X, Y):
        """Fit a clone of `estimator` on ``(X, Y)`` within the thread limit."""
        with threadpool_limits(limits=self.threads, user_api="blas"):
            self.estimator_ = clone(self.estimator).fit(X, Y)
        return self

    def predict(self, X):
        """The fitted clone's prediction of `X`, within the thread limit."""
        with threadpool_limits(limits=self.threads, user_api="blas"):
            return self.estimator_.predict(X)
