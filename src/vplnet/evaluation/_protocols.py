"""Evaluation protocols of the paper: leave-one-out over all windows."""

from __future__ import annotations

import numpy as np
from sklearn.base import BaseEstimator, clone

__all__ = ["leave_one_out_predict"]


class _LimitedBlas(BaseEstimator):
    """Fit and predict `estimator` with at most `threads` BLAS threads.

    A fold of leave-one-out is a small problem (a few hundred windows); multi-threaded BLAS
    gains nothing there, can slow it down many times over when the threads compete for the
    cores, and changes the floating-point summation order -- and so, rarely, a prediction --
    with the thread count.  One thread per fit, in the main process or in a joblib worker
    alike, makes the result independent of ``n_jobs``.
    """

    def __init__(self, estimator, threads=1):
        self.estimator = estimator
        self.threads = threads

    def fit(self, X, Y):
        from threadpoolctl import threadpool_limits

        with threadpool_limits(limits=self.threads, user_api="blas"):
            self.estimator_ = clone(self.estimator).fit(X, Y)
        return self

    def predict(self, X):
        from threadpoolctl import threadpool_limits

        with threadpool_limits(limits=self.threads, user_api="blas"):
            return self.estimator_.predict(X)


def leave_one_out_predict(estimator, X, Y, *, n_jobs=None, blas_threads=1):
    """Predict every window with a model trained on all the other windows.

    This is the paper's "leaving one out" protocol (Heidemann & Ritter 2003, section 4.2):
    ``n`` fits, each on ``n - 1`` windows, each predicting the one left out.  It is
    scikit-learn's :func:`~sklearn.model_selection.cross_val_predict` with
    :class:`~sklearn.model_selection.LeaveOneOut`; every fold fits a fresh
    :func:`~sklearn.base.clone` of `estimator`.

    Parameters
    ----------
    estimator : estimator object
        Unfitted estimator with ``fit(X, Y)`` and ``predict(X)``, e.g.
        :class:`vplnet.HandCameraClassifier`.  It is cloned, never fitted in place.
    X : array-like of shape (n_samples, n_features)
        Windows, one per row.
    Y : array-like of shape (n_samples,) or (n_samples, n_outputs)
        Targets, e.g. the (n, 3) gesture / object / stability array of
        :func:`vplnet.data.make_hand_camera_set`.
    n_jobs : int or None, default=None
        Folds fitted in parallel (joblib); None means 1, -1 all cores.
    blas_threads : int or None, default=1
        BLAS threads per fold.  With the default, and a fixed ``random_state`` in
        `estimator`, the predictions do not depend on `n_jobs`, and small folds do not
        oversubscribe the cores; None leaves the BLAS libraries' own setting.

    Returns
    -------
    Y_pred : ndarray of shape (n_samples,) or (n_samples, n_outputs)
        ``Y_pred[i]`` is the prediction for window ``i`` by the model that did not see it.

    Examples
    --------
    >>> from sklearn.neighbors import KNeighborsClassifier
    >>> from vplnet.evaluation import leave_one_out_predict
    >>> X = [[0.0], [0.1], [1.0], [1.1]]
    >>> leave_one_out_predict(KNeighborsClassifier(1), X, ["a", "a", "b", "b"]).tolist()
    ['a', 'a', 'b', 'b']
    """
    from sklearn.model_selection import LeaveOneOut, cross_val_predict

    n_x, n_y = np.shape(X)[0], np.shape(Y)[0]
    if n_x != n_y:
        raise ValueError(
            f"X has {n_x} rows but Y has {n_y}; leave-one-out needs one target row per "
            "window.")
    if n_x < 2:
        raise ValueError(f"leave-one-out needs at least 2 windows, got n_samples={n_x}.")
    if blas_threads is not None:
        if isinstance(blas_threads, bool) or not isinstance(blas_threads, int) \
                or blas_threads < 1:
            raise ValueError(
                f"blas_threads={blas_threads!r} should be a positive int or None.")
        estimator = _LimitedBlas(estimator, threads=blas_threads)
    from vplnet.evaluation._splits import warn_absent_classes
    from vplnet.evaluation._workers import workers_die_with_parent

    if np.asarray(Y).dtype.kind not in "fc":  # labels (not a regression target)
        try:
            warn_absent_classes(Y, None, "loo")
        except (ValueError, TypeError):
            pass  # not a target table: its classes are the estimator's business
    with workers_die_with_parent():
        return cross_val_predict(estimator, X, Y, cv=LeaveOneOut(), n_jobs=n_jobs)
