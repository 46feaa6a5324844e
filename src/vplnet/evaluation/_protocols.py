"""The evaluation protocols as splitters: leave-one-out, stratified k-fold, group k-fold and
the view split, on scikit-learn's splitters; the folds they make; and the warning for a class
a fold's training part lacks."""

from __future__ import annotations

import warnings

import numpy as np
from sklearn.model_selection import GroupKFold, LeaveOneOut, PredefinedSplit, StratifiedKFold

from vplnet.evaluation._checks import check_int
from vplnet.nets._tasks import parse_targets, scenes

__all__ = ["PROTOCOLS", "AbsentClassWarning", "ProtocolError", "SceneStratifiedKFold",
           "make_folds", "make_splitter", "warn_absent_classes"]

#: The protocols :func:`make_splitter` knows.
PROTOCOLS = ("loo", "stratified", "group", "view")


class ProtocolError(ValueError):
    """A protocol that cannot be run with the arguments given (:func:`make_splitter`).

    Attributes
    ----------
    parameter : str
        The argument at fault: ``"protocol"``, ``"n_splits"``, ``"every"``, ``"groups"``
        or ``"poses"`` (so that a caller can name it in its own terms, e.g. a command-line
        option).
    minimum : int or None
        For ``"n_splits"`` and ``"every"``: the least value the protocol takes.
    """

    def __init__(self, message, parameter, minimum=None):
        super().__init__(message)
        self.parameter = parameter
        self.minimum = minimum


class SceneStratifiedKFold(StratifiedKFold):
    """:class:`~sklearn.model_selection.StratifiedKFold` on the scene label of a target table.

    ``split(X, Y)`` stratifies on ``"gesture:<g>"`` / ``"object:<o>"`` of each row of the
    table `Y` (see :func:`scene_labels`); a 1-D `Y` of labels is used as it is.  Unlike
    scikit-learn, which only warns, it raises ``ValueError`` when a class has fewer
    members than `n_splits` (some fold would not see that class in its test part).

    Parameters
    ----------
    n_splits, shuffle, random_state
        As in :class:`~sklearn.model_selection.StratifiedKFold`.
    """

    def split(self, X, y, groups=None):
        y = np.asarray(y, dtype=object)
        labels = y if y.ndim == 1 else scenes(*parse_targets(y)[:2])
        classes, counts = np.unique(labels.astype(str), return_counts=True)
        if counts.min() < self.n_splits:
            few = [f"{str(c)!r} ({k})" for c, k in zip(classes, counts) if k < self.n_splits]
            raise ValueError(
                f"stratified protocol with n_splits={self.n_splits} needs at least "
                f"{self.n_splits} windows per scene class, but {len(few)} class(es) have "
                f"fewer: {', '.join(few[:5])}{' ...' if len(few) > 5 else ''}; lower "
                "n_splits or use protocol='loo'.")
        return super().split(X, labels.astype(str), groups)


class AbsentClassWarning(UserWarning):
    """A class has test windows in a fold but none in that fold's training part.

    The model of that fold cannot predict a class it never saw, so those windows count as
    errors (with ``protocol="group"`` a class recorded by one person only, say).  Issued
    once per class and fold by every function that runs folds
    (:func:`cross_validate_predict`, :func:`~vplnet.evaluation.sweep`,
    :func:`~vplnet.evaluation.leave_one_out_predict`, the report and ``--tune``'s outer
    folds); ``vplnet`` prints each as one ``warning:`` line.
    """


def _class_labels(Y):
    """The label arrays whose classes a fold must train on: the scene label of every row
    of a target table, and ``"stability:<s>"`` of the rows with a stability; a 1-D ``Y``
    of labels as it is."""
    Y = np.asarray(Y, dtype=object)
    if Y.ndim == 1:
        return [np.array([str(v) for v in Y], dtype=object)]
    gesture, obj, stability = parse_targets(Y)
    stab = np.array([f"stability:{v}" if v else "" for v in stability], dtype=object)
    return [scenes(gesture, obj), stab]


def warn_absent_classes(Y, folds, protocol):
    """Warn (:class:`AbsentClassWarning`) once per class and fold whose training part
    lacks a class that its test part has.

    Parameters
    ----------
    Y : table or 1-D labels
    folds : list of (train, test), or None for leave-one-out (then a class is absent
        from the training part of exactly the folds that test its only window)
    protocol : str
        For the message.
    """
    n = len(Y)
    for labels in _class_labels(Y):
        classes, codes = np.unique(labels.astype(str), return_inverse=True)
        total = np.bincount(codes, minlength=len(classes))
        if folds is None:  # leave-one-out: fold i tests window i alone
            for i in np.flatnonzero(total[codes] == 1):
                if classes[codes[i]]:
                    _warn_absent(warnings, protocol, i + 1, n, classes[codes[i]], 1)
            continue
        for k, (train, test) in enumerate(folds, start=1):
            test = np.asarray(test)
            in_test = np.bincount(codes[test], minlength=len(classes))
            if len(train) + len(test) == n:  # the folds of every protocol partition the set
                in_train = total - in_test
            else:
                in_train = np.bincount(codes[np.asarray(train)], minlength=len(classes))
            for c in np.flatnonzero((in_test > 0) & (in_train == 0)):
                if classes[c]:
                    _warn_absent(warnings, protocol, k, len(folds), classes[c], in_test[c])


def _warn_absent(warnings, protocol, k, n_folds, label, m):
    warnings.warn(
        f"{protocol} fold {k} of {n_folds}: class {str(label)!r} has {m} test window"
        f"{'s' if m != 1 else ''} but none in the fold's training part, so "
        f"{'it cannot' if m == 1 else 'they cannot'} be recognised (scored as errors)",
        AbsentClassWarning, stacklevel=4)


def _count(name, value, low):
    try:
        return check_int(name, value, low)
    except ValueError as exc:
        raise ProtocolError(str(exc), name, low) from None


def make_splitter(protocol, *, n_splits=5, groups=None, poses=None, every=4,
                  random_state=None):
    """The cross-validation splitter of a protocol, for :func:`~sklearn.model_selection.cross_val_predict`.

    Parameters
    ----------
    protocol : {"loo", "stratified", "group", "view"}
        ``"loo"``: leave-one-out, the paper's protocol
        (:class:`~sklearn.model_selection.LeaveOneOut`).
        ``"stratified"``: `n_splits`-fold stratified on the scene label of the table
        (:class:`SceneStratifiedKFold`, shuffled when `random_state` is given).
        ``"group"``: `n_splits`-fold with whole groups held out
        (:class:`~sklearn.model_selection.GroupKFold`, e.g. by recording session).
        ``"view"``: train on the windows whose pose index is a multiple of `every`, test
        on the rest (:class:`~sklearn.model_selection.PredefinedSplit`, one split).
    n_splits : int, default=5
        Folds of ``"stratified"`` and ``"group"``.
    groups : array-like of shape (n_samples,), optional
        Group of every window; required for ``"group"``.
    poses : array-like of int of shape (n_samples,), optional
        Pose index of every window (e.g. COIL's 0..71); required for ``"view"``.
    every : int, default=4
        ``"view"``: every `every`-th pose is a training view.
    random_state : int, RandomState or None, default=None
        ``"stratified"``: seed of the shuffle; None keeps the order (no shuffle).

    Returns
    -------
    cv : splitter or list of (train, test)
        For ``"group"`` the list of index pairs of
        :class:`~sklearn.model_selection.GroupKFold` over `groups` (so that it needs no
        `groups` argument later); else a scikit-learn splitter object.

    Raises
    ------
    ProtocolError
        (a ``ValueError``) An unknown protocol, ``"group"`` without `groups` or with fewer than `n_splits`
        groups, ``"view"`` without `poses` or with an empty training or test part, or a
        bad `n_splits` / `every`.

    Examples
    --------
    >>> from vplnet.evaluation import make_splitter
    >>> cv = make_splitter("view", poses=[0, 1, 2, 3, 4, 5], every=2)
    >>> [(tr.tolist(), te.tolist()) for tr, te in cv.split()]
    [([0, 2, 4], [1, 3, 5])]
    """
    if protocol not in PROTOCOLS:
        raise ProtocolError(f"protocol={protocol!r} is unknown; expected one of "
                            f"{list(PROTOCOLS)}.", "protocol")
    if protocol == "loo":
        return LeaveOneOut()
    if protocol == "stratified":
        n_splits = _count("n_splits", n_splits, 2)
        return SceneStratifiedKFold(n_splits=n_splits, shuffle=random_state is not None,
                                    random_state=random_state)
    if protocol == "group":
        n_splits = _count("n_splits", n_splits, 2)
        if groups is None:
            raise ProtocolError(
                "protocol='group' needs groups=<the group of every window>, got groups=None.",
                "groups")
        groups = np.asarray(groups)
        if groups.ndim != 1:
            raise ProtocolError(f"groups has shape {groups.shape}; expected (n_samples,).",
                                "groups")
        n_groups = len(np.unique(groups))
        if n_groups < n_splits:
            raise ProtocolError(
                f"protocol='group' with n_splits={n_splits} needs at least {n_splits} "
                f"distinct groups, got {n_groups}.", "groups")
        return list(GroupKFold(n_splits=n_splits).split(groups, groups=groups))
    # view
    every = _count("every", every, 2)
    if poses is None:
        raise ProtocolError(
            "protocol='view' needs poses=<the pose index of every window>, got poses=None.",
            "poses")
    poses = np.asarray(poses)
    if poses.ndim != 1 or not np.issubdtype(poses.dtype, np.integer):
        raise ProtocolError(
            f"poses should be a 1-D array of int pose indices, got shape {poses.shape} "
            f"and dtype {poses.dtype}.", "poses")
    train = poses % every == 0
    if train.all() or not train.any():
        raise ProtocolError(
            f"protocol='view' with every={every}: {'all' if train.any() else 'none'} of the "
            f"{len(poses)} poses are multiples of {every}, so the "
            f"{'test' if train.any() else 'training'} part would be empty.", "poses")
    return PredefinedSplit(np.where(train, -1, 0))


def make_folds(X, Y, protocol, *, n_splits=5, groups=None, poses=None, every=4,
               random_state=None, warn=True):
    """The (train, test) index pairs of a protocol on a set, checked before any fit.

    Parameters
    ----------
    X : array-like of shape (n_samples, n_features)
    Y : table or 1-D labels
        What ``"stratified"`` stratifies on (the scene label of a table).
    protocol, n_splits, groups, poses, every, random_state
        See :func:`make_splitter`.
    warn : bool, default=True
        Issue :class:`AbsentClassWarning` for the classes a fold's training part lacks.

    Returns
    -------
    list of (ndarray of int, ndarray of int)
        Leave-one-out, stratified and group folds partition the rows (every row is tested
        once); the view split is one pair.

    Raises
    ------
    ValueError
        As :func:`make_splitter`, or a ``"stratified"`` protocol with a class of fewer
        than `n_splits` windows.
    """
    cv = make_splitter(protocol, n_splits=n_splits, groups=groups, poses=poses, every=every,
                       random_state=random_state)
    if protocol == "group":
        folds = [(np.asarray(a), np.asarray(b)) for a, b in cv]
    elif protocol == "view":
        folds = list(cv.split())
    else:
        folds = list(cv.split(X, Y))
    if warn:
        warn_absent_classes(Y, None if protocol == "loo" else folds, protocol)
    return folds

