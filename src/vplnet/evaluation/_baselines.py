"""Baselines that fit and predict the three-task table, so they run under the same protocols."""

from __future__ import annotations

from numbers import Integral

import numpy as np
from sklearn.base import BaseEstimator, TransformerMixin, _fit_context, clone
from sklearn.decomposition import PCA
from sklearn.neighbors import KNeighborsClassifier
from sklearn.pipeline import make_pipeline
from sklearn.svm import SVC
from sklearn.utils._param_validation import HasMethods, Interval
from sklearn.utils.validation import check_consistent_length, check_is_fitted, validate_data

from vplnet.features import describe_descriptor
from vplnet.nets import HandCameraClassifier
from vplnet.nets._tasks import parse_targets, scene_accuracy, scenes

__all__ = ["TableClassifier", "baselines"]


class TableClassifier(BaseEstimator):
    """Any single-label scikit-learn classifier as a three-task (gesture / object / stability) one.

    The scene classifier learns the scene label of every window (``"gesture:<g>"`` or
    ``"object:<o>"``, one class per gesture and per object, as the VPL's scene channels);
    the stability classifier learns the stability on the object windows only, and is asked
    only for windows whose scene was recognised as an object -- the layout of
    :class:`vplnet.HandCameraClassifier`, whose target table it fits and predicts.

    Parameters
    ----------
    scene_estimator : classifier
        Unfitted single-label classifier (e.g. ``KNeighborsClassifier(1)``); cloned.
    stability_estimator : classifier or None, default=None
        Unfitted classifier for the stability; None uses a clone of `scene_estimator`.
        Not used when the table carries no stability labels.

    Attributes
    ----------
    scene_estimator_ : classifier
        The fitted scene classifier.
    stability_estimator_ : classifier or None
        The fitted stability classifier; None without stability labels, or when the object
        windows all share one stability (then that one is predicted).
    classes_ : ndarray of str
        The scene classes.
    stability_classes_ : ndarray of str
        The stability classes seen in training.
    n_features_in_ : int

    Examples
    --------
    >>> from sklearn.neighbors import KNeighborsClassifier
    >>> from vplnet.evaluation import TableClassifier
    >>> X = [[0.0], [0.1], [1.0], [1.1]]
    >>> Y = [["left", "", ""], ["left", "", ""], ["", "cube", "stable"], ["", "cube", "unstable"]]
    >>> TableClassifier(KNeighborsClassifier(1)).fit(X, Y).predict([[1.05], [0.0]]).tolist()
    [['', 'cube', 'unstable'], ['left', '', '']]
    """

    _parameter_constraints = {
        "scene_estimator": [HasMethods(["fit", "predict"])],
        "stability_estimator": [HasMethods(["fit", "predict"]), None],
    }

    def __init__(self, scene_estimator, stability_estimator=None):
        self.scene_estimator = scene_estimator
        self.stability_estimator = stability_estimator

    # the inner estimators validate their own parameters when they are fitted
    @_fit_context(prefer_skip_nested_validation=False)
    def fit(self, X, y):
        """Fit the scene classifier on all windows and the stability one on the object windows.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
        y : table
            Target table (gesture, object, stability), see :func:`vplnet.parse_targets`.

        Returns
        -------
        self : TableClassifier

        Raises
        ------
        ValueError
            An invalid table (see :func:`vplnet.parse_targets`), ``X`` and ``y`` of
            different lengths, or a stability classifier that cannot be fitted on the
            object windows (e.g. more neighbours than object windows); the message says so.
        """
        gesture, obj, stab = parse_targets(y)
        X = validate_data(self, X)
        check_consistent_length(X, gesture)
        scene = scenes(gesture, obj).astype(str)
        self.scene_estimator_ = clone(self.scene_estimator).fit(X, scene)
        self.classes_ = np.asarray(
            getattr(self.scene_estimator_, "classes_", np.unique(scene)), dtype=object)
        has_s = stab != ""
        self.stability_classes_ = np.array(sorted(set(stab[has_s])), dtype=object)
        self.stability_estimator_ = None
        if len(self.stability_classes_) > 1:
            name = "stability_estimator" if self.stability_estimator is not None \
                else "scene_estimator (used for the stability)"
            est = self.stability_estimator if self.stability_estimator is not None \
                else self.scene_estimator
            try:
                self.stability_estimator_ = clone(est).fit(X[has_s], stab[has_s].astype(str))
            except ValueError as exc:
                raise ValueError(
                    f"TableClassifier: the {name} could not be fitted on the "
                    f"{int(has_s.sum())} object windows with a stability label: {exc}"
                ) from exc
        return self

    def predict(self, X):
        """The target table of windows ``X``: columns gesture, object, stability.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)

        Returns
        -------
        y : ndarray of shape (n_samples, 3) of object
            ``""`` where a task does not apply.
        """
        check_is_fitted(self)
        X = validate_data(self, X, reset=False)
        scene = np.asarray(self.scene_estimator_.predict(X)).astype(str)
        kind = np.array([s.partition(":")[0] for s in scene])
        label = np.array([s.partition(":")[2] for s in scene], dtype=object)
        out = np.full((len(X), 3), "", dtype=object)
        is_g, is_o = kind == "gesture", kind == "object"
        out[is_g, 0] = label[is_g]
        out[is_o, 1] = label[is_o]
        if is_o.any() and len(self.stability_classes_):
            if self.stability_estimator_ is None:
                out[is_o, 2] = self.stability_classes_[0]
            else:
                try:
                    stab = self.stability_estimator_.predict(X[is_o])
                except ValueError as exc:
                    raise ValueError(
                        f"TableClassifier: the stability classifier could not predict the "
                        f"{int(is_o.sum())} windows recognised as objects: {exc}"
                    ) from exc
                out[is_o, 2] = np.asarray(stab, dtype=object)
        return out

    def score(self, X, y, sample_weight=None):
        """Gesture + object accuracy on ``(X, y)`` (see :func:`vplnet.scene_accuracy`)."""
        if sample_weight is not None:
            raise ValueError("sample_weight is not supported by TableClassifier.score.")
        return scene_accuracy(y, self.predict(X))

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.required = True
        tags.target_tags.multi_output = True
        tags.target_tags.single_output = False
        return tags


class _PCAUpTo(TransformerMixin, BaseEstimator):
    """PCA with at most `n_components` components, fewer where the training set is smaller.

    A fold with fewer windows than `n_components` (e.g. the stability classifier on the
    object windows alone) keeps ``min(n_components, n_samples, n_features)`` components
    instead of failing.
    """

    _parameter_constraints = {
        "n_components": [Interval(Integral, 1, None, closed="left")],
        "random_state": ["random_state"],
    }

    def __init__(self, n_components=20, random_state=None):
        self.n_components = n_components
        self.random_state = random_state

    @_fit_context(prefer_skip_nested_validation=True)
    def fit(self, X, y=None):
        X = validate_data(self, X)
        k = min(self.n_components, X.shape[0], X.shape[1])
        self.pca_ = PCA(n_components=k, random_state=self.random_state).fit(X)
        return self

    def transform(self, X):
        check_is_fitted(self, "pca_")
        return self.pca_.transform(validate_data(self, X, reset=False))


def baselines(random_state=None, *, n_pca=8, n_llm=20, descriptor=None, vpl=None):
    """The baselines of the evaluation, as unfitted estimators of the target table.

    Every baseline sees the same input as the VPL it is compared with: the windows through
    ``descriptor`` (a fair comparison gives every method the same features); run them with
    the same folds (:func:`cross_validate_predict`, :func:`paper_table`).

    Parameters
    ----------
    random_state : int, RandomState or None, default=None
        Passed to every estimator that takes one.
    n_pca, n_llm : int, default=8, 20
        ``HandCameraClassifier`` parameters of the plain-PCA row (the paper's values), when
        ``vpl`` is not given.
    descriptor : transformer or None, default=None
        The descriptor stage in front of every baseline (e.g.
        :class:`vplnet.features.HOG`); None: the raw windows.
    vpl : HandCameraClassifier, optional
        The VPL being compared: the plain-PCA row is a clone of it with ``n_vq=1`` (its
        descriptor, components, LLM and cell assignment kept); else
        ``HandCameraClassifier(n_vq=1, n_pca, n_llm, descriptor=descriptor)``.

    Returns
    -------
    dict of str to estimator
        ``"plain PCA (VPL N_VQ=1)"``: :class:`vplnet.HandCameraClassifier` with one cell,
        as in the paper; ``"PCA-20 + 1-NN (eigenspace)"``: a global PCA with 20
        components and the nearest neighbour in it (Murase & Nayar's parametric
        eigenspace); ``"<features> 1-NN"``; ``"PCA-50 + RBF-SVM"``; ``"<features> linear
        SVM"`` (libsvm's one-vs-one linear SVM, ``C=1``; on HOG features the classifier of
        Dalal & Triggs); ``"<features> RBF-SVM"`` (``gamma="scale"``, ``C=1``).  The
        features are ``raw-pixel`` without a descriptor, else the descriptor's name (e.g.
        ``HOG 1-NN``).  All but the first are :class:`TableClassifier`; the PCAs keep fewer
        components where a training set has fewer windows.
    """
    if vpl is not None:
        plain = clone(vpl).set_params(n_vq=1)
        descriptor = plain.descriptor if descriptor is None else descriptor
        plain.set_params(descriptor=descriptor)
    else:
        plain = HandCameraClassifier(n_vq=1, n_pca=n_pca, n_llm=n_llm, descriptor=descriptor,
                                     random_state=random_state)

    def on_features(*steps):
        steps = steps if descriptor is None else (clone(descriptor), *steps)
        return TableClassifier(steps[0] if len(steps) == 1 else make_pipeline(*steps))

    name = "raw-pixel" if descriptor is None else \
        describe_descriptor(descriptor).partition(":")[0].upper()
    return {
        "plain PCA (VPL N_VQ=1)": plain,
        "PCA-20 + 1-NN (eigenspace)": on_features(
            _PCAUpTo(20, random_state=random_state), KNeighborsClassifier(n_neighbors=1)),
        f"{name} 1-NN": on_features(KNeighborsClassifier(n_neighbors=1)),
        "PCA-50 + RBF-SVM": on_features(
            _PCAUpTo(50, random_state=random_state), SVC(kernel="rbf", gamma="scale")),
        f"{name} linear SVM": on_features(SVC(kernel="linear")),
        f"{name} RBF-SVM": on_features(SVC(kernel="rbf", gamma="scale")),
    }
