"""Evaluation protocols of the paper: leave-one-out over all windows."""

from __future__ import annotations

import numpy as np

__all__ = ["leave_one_out_predict"]


def leave_one_out_predict(estimator, X, Y, *, n_jobs=None):
    """Predict every window with a model trained on all the other windows.

    This is the paper's "leaving one out" protocol (Heidemann & Ritter 2003, section 4.2):
    ``n`` fits, each on ``n - 1`` windows, each predicting the one left out.  It is
    scikit-learn's :func:`~sklearn.model_selection.cross_val_predict` with
    :class:`~sklearn.model_selection.LeaveOneOut`; every fold fits a fresh
    :func:`~sklearn.base.clone` of `estimator`, so with a fixed ``random_state`` the result
    does not depend on `n_jobs`.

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
    return cross_val_predict(estimator, X, Y, cv=LeaveOneOut(), n_jobs=n_jobs)
