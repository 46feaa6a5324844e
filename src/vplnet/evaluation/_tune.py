"""Choosing the configuration by nested cross-validation, and scoring that choice honestly.

A VPL fits in a fraction of a second, so its parameters -- the descriptor, N_VQ, N_PCA, the
LLM and the cell assignment -- can be chosen per data set by an inner cross-validation on
the training part of every outer fold, and the outer folds then score the whole procedure
(choice included) on windows it never saw: the outer score is what a user who tunes on
their own data should expect, not the best of many scores on the same folds.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from sklearn.base import clone
from sklearn.model_selection import GridSearchCV, GroupKFold

from vplnet.evaluation._checks import target_table
from vplnet.evaluation._protocols import SceneStratifiedKFold, make_folds
from vplnet.evaluation._workers import workers_die_with_parent
from vplnet.features import Raw, WindowDescriptor, describe_descriptor, descriptor_param
from vplnet.nets import scene_accuracy

__all__ = ["TUNE_GRID", "TuneResult", "nested_cross_validate", "tune_grid"]

#: The default search space of :func:`nested_cross_validate`, by parameter; ``descriptor``
#: entries are texts of :func:`vplnet.features.parse_descriptor`.  The LLM is searched as
#: pairs ``(llm_mode, n_llm)``.
TUNE_GRID: dict[str, list] = {
    "descriptor": ["raw", "hog:power=0.5"],
    "n_vq": [1, 4, 8, 12],
    "n_pca": [8, 32],
    "llm": [("wta", 20), ("soft", 3)],
    "cell_assignment": ["nearest", "soft"],
}


def tune_grid(space=None, *, window_shape=(59, 81)):
    """The search space as a scikit-learn parameter grid (a list of dicts).

    Parameters
    ----------
    space : mapping, optional
        Values per parameter as in :data:`TUNE_GRID` (its default).  ``descriptor`` values
        are texts (``"raw"``, ``"hog"``, ``"hog:orientations=12"``) or descriptors;
        ``llm`` values are ``(llm_mode, n_llm)`` pairs; any other key is a
        :class:`vplnet.HandCameraClassifier` parameter.
    window_shape : (int, int), default=(59, 81)
        ``(height, width)`` of the windows, for the descriptors.

    Returns
    -------
    grid : list of dict
        One dict per configuration (``GridSearchCV(param_grid=...)``); ``n_vq=1`` with
        ``cell_assignment`` other than ``"nearest"`` is left out (one cell: the same
        model).
    """
    space = dict(TUNE_GRID if space is None else space)
    for k, v in space.items():
        if isinstance(v, (str, bytes)) or not hasattr(v, "__len__") or len(v) == 0:
            raise ValueError(f"search space {k!r}: {v!r} should be a non-empty list of values.")
    if "descriptor" in space:
        out = []
        for d in space["descriptor"]:
            if isinstance(d, str):
                d = descriptor_param(d, window_shape=window_shape)
            elif d is not None and not isinstance(d, WindowDescriptor):
                raise ValueError(f"search space 'descriptor': {d!r} is neither a descriptor "
                                 "text nor a vplnet.features descriptor.")
            out.append(None if isinstance(d, Raw) else d)
        space["descriptor"] = out
    keys = list(space)
    grid = []
    for combo in itertools.product(*(space[k] for k in keys)):
        point = dict(zip(keys, combo))
        if "llm" in point:
            mode, n_llm = point.pop("llm")
            point.update(llm_mode=mode, n_llm=n_llm)
        if point.get("n_vq") == 1 and point.get("cell_assignment", "nearest") != "nearest":
            continue
        grid.append({k: [v] for k, v in point.items()})
    return grid


def config_text(params: dict[str, Any]) -> str:
    """A configuration as one short line: ``hog N_VQ=4 N_PCA=32 N_LLM=5 soft reconstruction``."""
    parts = []
    if "descriptor" in params:
        parts.append(describe_descriptor(params["descriptor"]))
    for k in ("n_vq", "n_pca", "n_llm"):
        if k in params:
            parts.append(f"N_{k[2:].upper()}={params[k]}")
    for k in ("llm_mode", "cell_assignment"):
        if k in params:
            parts.append(str(params[k]))
    rest = sorted(set(params) - {"descriptor", "n_vq", "n_pca", "n_llm", "llm_mode",
                                 "cell_assignment"})
    parts += [f"{k}={params[k]!r}" for k in rest]
    return " ".join(parts)


@dataclass(frozen=True)
class TuneResult:
    """What :func:`nested_cross_validate` found.

    Attributes
    ----------
    Y_pred : ndarray of shape (n_test, 3)
        The outer folds' predictions (every window once; for ``"view"`` the test windows).
    test_index : ndarray of int
        Row of ``X`` of every prediction.
    chosen : list of dict
        The configuration each outer fold chose (the inner search's best parameters).
    inner_scores : list of float
        Its inner cross-validated gesture + object rate, per outer fold.
    n_configurations : int
        Configurations searched in every outer fold.
    seconds : float
        Wall time.
    """

    Y_pred: np.ndarray
    test_index: np.ndarray
    chosen: list
    inner_scores: list
    n_configurations: int
    seconds: float

    def choices(self):
        """``[(config text, number of outer folds that chose it), ...]``, most chosen first."""
        counts: dict[str, int] = {}
        for c in self.chosen:
            t = config_text(c)
            counts[t] = counts.get(t, 0) + 1
        return sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))


def _scene_score(estimator, X, Y):
    """Gesture + object rate; a label the fold's model never saw counts as an error."""
    return scene_accuracy(Y, estimator.predict(X))


def nested_cross_validate(estimator, X, Y, *, grid=None, protocol="stratified", n_splits=5,
                          groups=None, poses=None, every=4, inner_splits=3, random_state=0,
                          n_jobs=None, window_shape=(59, 81),
                          callback: Callable[[int, int, dict], None] | None = None):
    """Score the choice of configuration by an inner cross-validation, on outer folds.

    For every outer fold of the protocol, the configurations of ``grid`` are scored by an
    ``inner_splits``-fold cross-validation on the fold's training part alone (grouped by
    ``groups`` when the protocol is ``"group"``, else stratified on the scene); the best one
    (gesture + object rate) is refitted on the whole training part and predicts the fold's
    test part.  Nothing of the test part is seen before its prediction.

    Parameters
    ----------
    estimator : HandCameraClassifier
        The base estimator; every configuration is a clone with the grid's parameters.
    X : array-like of shape (n_samples, n_features)
        Windows.
    Y : table
        Target table (gesture, object, stability).
    grid : list of dict or mapping, optional
        A scikit-learn parameter grid, or a search space as in :data:`TUNE_GRID` (made into
        a grid by :func:`tune_grid`); default :data:`TUNE_GRID`.
    protocol, n_splits, groups, poses, every
        The outer folds, as in :func:`make_splitter`; ``"loo"`` is refused (one inner search
        per window is rarely worth its cost: use ``"stratified"`` with 10 folds).
    inner_splits : int, default=3
        Folds of the inner search.
    random_state : int, default=0
        Seed of the stratified shuffles (outer and inner).
    n_jobs : int or None
        Configurations scored in parallel in the inner search (joblib).
    window_shape : (int, int), default=(59, 81)
        For the descriptor texts of a search space.
    callback : callable, optional
        ``callback(fold, n_folds, chosen_params)`` after every outer fold.

    Returns
    -------
    TuneResult

    Raises
    ------
    ValueError
        ``"loo"``, a bad grid, or folds that cannot be made (see :func:`make_splitter`).
    """
    if protocol == "loo":
        raise ValueError("nested cross-validation with protocol='loo' runs one inner search "
                         "per window; use protocol='stratified' (e.g. n_splits=10) or "
                         "'group'.")
    if grid is None or isinstance(grid, dict):
        grid = tune_grid(grid, window_shape=window_shape)
    Y = target_table(Y)
    X = np.asarray(X) if not isinstance(X, np.ndarray) else X
    n = len(X)
    if n != len(Y):
        raise ValueError(f"X has {n} rows but Y has {len(Y)}; one target row per window.")
    folds = make_folds(X, Y, protocol, n_splits=n_splits, groups=groups, poses=poses,
                       every=every, random_state=random_state)  # the outer folds, warned
    groups = None if groups is None else np.asarray(groups)
    t0 = time.perf_counter()
    preds, index, chosen, scores = [], [], [], []
    for k, (train, test) in enumerate(folds):
        if protocol == "group":
            inner = list(GroupKFold(n_splits=inner_splits).split(
                train, groups=groups[train]))
        else:
            inner = SceneStratifiedKFold(inner_splits, shuffle=True,
                                         random_state=random_state)
        search = GridSearchCV(clone(estimator), grid, cv=inner, n_jobs=n_jobs,
                              scoring=_scene_score, error_score="raise", refit=True)
        try:
            with workers_die_with_parent():  # a killed run leaves no idle workers
                search.fit(X[train], Y[train])
        except ValueError as exc:
            raise ValueError(f"outer fold {k + 1} of {len(folds)}: the inner search "
                             f"failed: {exc}") from None
        preds.append(np.asarray(search.predict(X[test]), dtype=object))
        index.append(np.asarray(test))
        chosen.append(dict(search.best_params_))
        scores.append(float(search.best_score_))
        if callback is not None:
            callback(k + 1, len(folds), chosen[-1])
    order = np.concatenate(index)
    Y_pred = np.concatenate(preds)
    if protocol != "view":  # every window once: back in row order
        back = np.empty_like(Y_pred)
        back[order] = Y_pred
        Y_pred, order = back, np.arange(n)
    return TuneResult(Y_pred, order, chosen, scores, len(grid), time.perf_counter() - t0)
