"""The fold runner: every protocol's fits, on joblib workers or a Dask cluster.

The unit of work is one fit on a fold's training part and the prediction of its test part.
Every fit runs on a fresh :func:`~sklearn.base.clone` with at most ``blas_threads`` BLAS
threads and compiled-kernel (numba) threads, in the main process, a joblib worker or a Dask
worker alike, so the predictions do not depend on ``n_jobs`` or on where the fits ran.
:func:`cross_validate_predict` runs one estimator under a protocol on it; the sweep runs the
folds of all its configurations through :func:`run_folds`.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Mapping

import numba
import numpy as np
from joblib import Parallel, delayed
from sklearn.base import clone

from vplnet.evaluation._checks import target_table
from vplnet.evaluation._protocols import make_folds, warn_absent_classes
from vplnet.evaluation._workers import LimitedBlas, workers_die_with_parent

__all__ = ["cross_validate_predict", "dask_client", "leave_one_out_predict", "run_folds"]

DASK_EXTRA = 'pip install "vplnet[dask]"'


def _fit_predict(estimator, X, Y, train, test, blas_threads):
    """Fit a clone of `estimator` on ``X[train]`` and predict ``X[test]``; the seconds.

    With `blas_threads`, BLAS and the compiled (numba) kernels use at most that many
    threads: joblib's workers get that from joblib already (``NUMBA_NUM_THREADS``), a
    Dask worker process does not, and two workers' kernels each running one thread per
    core would share the cores.  numba's thread count is per calling thread, so this
    leaves the worker's other threads alone; the kernels' results do not depend on it.
    """
    start = time.perf_counter()
    if blas_threads is None:
        model = clone(estimator).fit(X[train], Y[train])
        pred = model.predict(X[test])
        return pred, time.perf_counter() - start
    before = numba.get_num_threads()
    numba.set_num_threads(min(blas_threads, before))
    try:
        model = clone(LimitedBlas(estimator, threads=blas_threads)).fit(X[train], Y[train])
        pred = model.predict(X[test])
    finally:
        numba.set_num_threads(before)
    return pred, time.perf_counter() - start


def _indexed(i, func, *args):
    return i, func(*args)


def run_folds(tasks, X, Y, *, n_jobs=None, client=None, blas_threads=1):
    """Run fits and yield their predictions as they finish.

    Parameters
    ----------
    tasks : sequence of (estimator, train, test)
        One fit each: a clone of ``estimator`` on ``X[train], Y[train]``, predicting
        ``X[test]``.
    X, Y : ndarray
        Windows and targets, indexed by the tasks' rows.
    n_jobs : int or None, default=None
        joblib workers; None means 1, -1 all cores.  Ignored with `client`.
    client : distributed.Client, optional
        Run the fits on this Dask cluster instead (``X`` and ``Y`` are scattered once).
    blas_threads : int or None, default=1
        BLAS and compiled-kernel threads per fit; None leaves them.

    Yields
    ------
    (int, (ndarray, float))
        The task's index into `tasks`, its prediction of ``X[test]`` and the seconds its
        fit and prediction took, in the order the fits finish.  Closing the generator
        cancels the fits not started.
    """
    if client is not None:
        yield from _run_dask(tasks, X, Y, client, blas_threads)
    else:
        yield from _run_joblib(tasks, X, Y, n_jobs if len(tasks) > 1 else None,
                               blas_threads)


def _run_joblib(tasks, X, Y, n_jobs, blas_threads):
    with workers_die_with_parent():  # the backend is chosen and started in here
        parallel = Parallel(n_jobs=n_jobs, return_as="generator_unordered")
        # The task function is looked up at call time, so tests can count the calls.
        gen = parallel(delayed(_indexed)(i, _fit_predict, est, X, Y, train, test,
                                         blas_threads)
                       for i, (est, train, test) in enumerate(tasks))
    try:
        for item in gen:  # not ``yield from``: that would close `gen` outside the filter
            yield item
    finally:
        with warnings.catch_warnings():  # "N tasks ... have been cancelled": we asked for it
            warnings.filterwarnings("ignore", message=".*have been cancelled",
                                    category=UserWarning)
            gen.close()


def _run_dask(tasks, X, Y, client, blas_threads):
    from distributed import as_completed

    futures = []
    try:
        X_f, Y_f = client.scatter([X, Y], broadcast=True)
        futures = [client.submit(_indexed, i, _fit_predict, est, X_f, Y_f, train, test,
                                 blas_threads, pure=False)
                   for i, (est, train, test) in enumerate(tasks)]
        for fut in as_completed(futures, loop=client.loop):
            yield fut.result()
    finally:
        pending = [f for f in futures if not f.done()]
        if pending:
            client.cancel(pending)


def dask_client(address, timeout):
    """A Dask ``Client`` of the scheduler at `address`, or a clear error.

    Raises
    ------
    ImportError
        dask.distributed is not installed.
    ValueError
        `address` is not a scheduler address (``tcp://HOST:PORT``).
    ConnectionError
        The scheduler cannot be reached within `timeout` seconds.
    """
    try:
        from distributed import Client
    except ImportError as exc:
        raise ImportError(
            f"scheduler={address!r} needs dask.distributed, which is not installed; "
            f"{DASK_EXTRA}") from exc
    scheme, sep, rest = address.partition("://")
    if not sep or scheme not in ("tcp", "tls", "ws", "wss", "ucx", "inproc") or not rest:
        # before a Client exists: one that fails to start hangs in its shutdown
        raise ValueError(f"scheduler={address!r} is not a Dask scheduler address; expected "
                         "tcp://HOST:PORT")
    try:
        return Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise ConnectionError(
            f"cannot reach the Dask scheduler at {address} within {timeout:g} s: {exc}; "
            "check that it runs (dask scheduler) and the address (tcp://HOST:PORT)") from None
    except ValueError as exc:
        raise ValueError(f"scheduler={address!r} is not a Dask scheduler address "
                         f"(tcp://HOST:PORT): {exc}") from None


def _is_table(Y):
    """A target table (parsed), as opposed to the 1-D labels or the numbers of any other
    estimator (passed on as they are)."""
    if hasattr(Y, "columns") or isinstance(Y, Mapping):
        return True
    Y = np.asarray(Y)
    return Y.ndim == 2 and Y.dtype.kind not in "fciub"


def _check_blas_threads(blas_threads):
    if blas_threads is not None and (isinstance(blas_threads, bool)
                                     or not isinstance(blas_threads, int) or blas_threads < 1):
        raise ValueError(f"blas_threads={blas_threads!r} should be a positive int or None.")


def cross_validate_predict(estimator, X, Y, *, protocol="loo", n_splits=5, groups=None,
                           poses=None, every=4, random_state=None, test_rows=None,
                           n_jobs=None, blas_threads=1):
    """Predict the targets under a protocol; every fold fits a fresh clone.

    Parameters
    ----------
    estimator : estimator object
        Unfitted estimator with ``fit(X, Y)`` and ``predict(X)``, e.g.
        :class:`vplnet.HandCameraClassifier` or :class:`TableClassifier`.  It is cloned,
        never fitted in place.
    X : array-like of shape (n_samples, n_features)
    Y : table, or array-like of shape (n_samples,)
        A target table (gesture, object, stability; a 2-D array of labels, a mapping or a
        DataFrame, as accepted by :func:`vplnet.parse_targets`) is passed on as an
        (n_samples, 3) array; 1-D labels, or numbers, are passed on as they are (for any
        other estimator, e.g. :class:`vplnet.VPLClassifier`).
    protocol, n_splits, groups, poses, every, random_state
        See :func:`make_splitter`.  ``"loo"`` is the paper's "leaving one out"
        (Heidemann & Ritter 2003, section 4.2): ``n`` fits, each on ``n - 1`` windows.
    test_rows : array-like of int, optional
        ``"loo"`` only: leave out just these rows (each predicted by the model trained on
        all the other windows), e.g. the object windows when only the stability rate is
        wanted.  Default: every row.
    n_jobs : int or None, default=None
        Folds fitted in parallel (joblib); None means 1, -1 all cores.
    blas_threads : int or None, default=1
        BLAS (and compiled-kernel) threads per fit.  With the default, and a fixed
        ``random_state`` in `estimator`, the predictions do not depend on `n_jobs`, and
        small folds do not oversubscribe the cores; None leaves the libraries' setting.

    Returns
    -------
    Y_pred : ndarray of shape (n_samples, 3) or (n_samples,)
        For ``"loo"``, ``"stratified"`` and ``"group"``, where every window is tested
        exactly once: the prediction of every window by the model that did not see it
        (dtype object for a target table; else the estimator's).  With `test_rows`: the
        predictions of those rows, in their order.
    (Y_pred, test_index) : tuple
        For ``"view"``: the predictions of the test windows only, shape (n_test, 3), and
        their row indices into `X`.

    Raises
    ------
    ValueError
        As :func:`make_splitter`; also `X` and `Y` of different lengths, fewer than 2
        windows for ``"loo"``, `test_rows` with another protocol or out of range, or a
        ``"stratified"`` protocol with a scene class of fewer than `n_splits` windows.

    Examples
    --------
    >>> from sklearn.neighbors import KNeighborsClassifier
    >>> from vplnet.evaluation import cross_validate_predict
    >>> X = [[0.0], [0.1], [1.0], [1.1]]
    >>> cross_validate_predict(KNeighborsClassifier(1), X, ["a", "a", "b", "b"]).tolist()
    ['a', 'a', 'b', 'b']
    """
    table = _is_table(Y)
    Y = target_table(Y) if table else np.asarray(Y)
    X = np.asarray(X)
    n = X.shape[0]
    if n != len(Y):
        raise ValueError(f"X has {n} rows but Y has {len(Y)}; one target row per window.")
    for name, v in (("groups", groups), ("poses", poses)):
        if v is not None and len(v) != n:
            raise ValueError(f"{name} has {len(v)} entries but X has {n} rows.")
    _check_blas_threads(blas_threads)
    if protocol == "loo" and n < 2:
        raise ValueError(f"leave-one-out needs at least 2 windows, got n_samples={n}.")
    if test_rows is not None:
        folds = _left_out(test_rows, n, protocol)
    else:
        folds = make_folds(X, Y, protocol, n_splits=n_splits, groups=groups, poses=poses,
                           every=every, random_state=random_state, warn=False)
    if table or Y.dtype.kind not in "fc":  # labels (not a regression target)
        try:
            warn_absent_classes(Y, None if protocol == "loo" and test_rows is None
                                else folds, protocol)
        except (ValueError, TypeError):
            if table:
                raise
            # labels that are not a target table: their classes are the estimator's business
    if not folds:  # test_rows=[]
        return np.empty((0, *Y.shape[1:]), dtype=object if table else Y.dtype)
    preds = [None] * len(folds)
    runner = run_folds([(estimator, train, test) for train, test in folds], X, Y,
                       n_jobs=n_jobs, blas_threads=blas_threads)
    try:
        for i, (pred, _) in runner:
            preds[i] = pred
    finally:
        runner.close()
    pred = np.concatenate(preds)
    test = np.concatenate([t for _, t in folds])
    if protocol != "view" and test_rows is None:  # every window once: back in row order
        order = np.empty(len(test), dtype=np.intp)
        order[test] = np.arange(len(test))
        pred = pred[order]
    if table:
        pred = np.asarray(pred, dtype=object)
    return (pred, test) if protocol == "view" else pred


def _left_out(rows, n, protocol):
    """The leave-one-out folds of `rows` alone: each trains on all the other windows."""
    if protocol != "loo":
        raise ValueError(f"test_rows applies to protocol='loo' only, got protocol={protocol!r}.")
    rows = np.asarray(rows)
    if rows.ndim != 1 or (rows.size and not np.issubdtype(rows.dtype, np.integer)):
        raise ValueError(f"test_rows should be a 1-D array of row indices, got shape "
                         f"{rows.shape} and dtype {rows.dtype}.")
    if rows.size and (rows.min() < 0 or rows.max() >= n):
        raise ValueError(f"test_rows holds rows outside 0..{n - 1} (min {rows.min()}, max "
                         f"{rows.max()}).")
    everything = np.arange(n)
    return [(everything[everything != i], np.array([i])) for i in rows.astype(np.intp)]


def leave_one_out_predict(estimator, X, Y, *, n_jobs=None, blas_threads=1):
    """The paper's leave-one-out protocol: ``cross_validate_predict(..., protocol="loo")``.

    Every window is predicted by a model trained on all the other windows (Heidemann &
    Ritter 2003, section 4.2); see :func:`cross_validate_predict` for the parameters and
    what is returned.

    Examples
    --------
    >>> from sklearn.neighbors import KNeighborsClassifier
    >>> from vplnet.evaluation import leave_one_out_predict
    >>> X = [[0.0], [0.1], [1.0], [1.1]]
    >>> leave_one_out_predict(KNeighborsClassifier(1), X, ["a", "a", "b", "b"]).tolist()
    ['a', 'a', 'b', 'b']
    """
    return cross_validate_predict(estimator, X, Y, protocol="loo", n_jobs=n_jobs,
                                  blas_threads=blas_threads)
