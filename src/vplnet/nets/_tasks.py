"""The paper's three tasks on one VPL: gestures, objects in the grip, grasp stability."""

from collections.abc import Mapping
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from sklearn.base import _fit_context
from sklearn.utils.validation import check_consistent_length, validate_data

from ._vpl import _BaseVPL

TASKS = ("gesture", "object", "stability")
STABILITY_ORDER = ("stable", "semi-stable", "unstable")


def _cell(v):
    """One label cell as a string; missing (None, NaN, "") is ""."""
    if v is None:
        return ""
    if isinstance(v, float) and np.isnan(v):
        return ""
    if isinstance(v, (bytes, np.bytes_)):
        v = v.decode()
    return str(v).strip()


def parse_targets(Y, *, name="y"):
    """Validate a target table and return its columns as three object arrays of str.

    Parameters
    ----------
    Y : table
        A pandas DataFrame or a mapping with (some of) the columns
        ``gesture``, ``object``, ``stability``; or an array-like of shape
        (n_samples,) (gestures only) or (n_samples, k) with k <= 3 columns in
        that order.  Missing cells are ``""``, ``None`` or NaN.
    name : str
        How the table is named in error messages.

    Returns
    -------
    gesture, obj, stability : ndarray of shape (n_samples,) of object
        ``""`` where a task does not apply.

    Raises
    ------
    ValueError
        Unknown columns, a row with both a gesture and an object, a row with
        neither, a stability on a gesture row, or stability labels given for
        only some object rows.
    """
    if Y is None:
        raise ValueError(
            f"This estimator requires y to be passed, but the target {name} is None; pass a "
            "table with columns gesture, object, stability."
        )
    if hasattr(Y, "columns") or isinstance(Y, Mapping):
        keys = [str(k) for k in (Y.columns if hasattr(Y, "columns") else Y.keys())]
        unknown = sorted(set(keys) - set(TASKS))
        if unknown:
            raise ValueError(
                f"{name} has unknown column(s) {unknown}; expected some of {list(TASKS)}."
            )
        cols = [np.asarray(Y[k], dtype=object) if k in keys else None for k in TASKS]
        n = len(next(c for c in cols if c is not None)) if any(c is not None for c in cols) else 0
        cols = [c if c is not None else np.full(n, "", dtype=object) for c in cols]
    else:
        A = np.asarray(Y, dtype=object)
        if A.ndim == 1:
            A = A[:, None]
        if A.ndim != 2 or not 1 <= A.shape[1] <= 3:
            raise ValueError(
                f"{name} has shape {A.shape}; expected (n_samples,) gesture labels or "
                "(n_samples, k) with k <= 3 columns gesture, object, stability."
            )
        cols = [A[:, j] if j < A.shape[1] else np.full(len(A), "", dtype=object) for j in range(3)]
    gesture, obj, stab = (np.array([_cell(v) for v in c], dtype=object) for c in cols)
    has_g, has_o, has_s = gesture != "", obj != "", stab != ""
    for mask, message in (
        (has_g & has_o, "carries both a gesture ({g!r}) and an object ({o!r}); a window "
                        "shows either a gesture or an object in the grip"),
        (~has_g & ~has_o, "has neither a gesture nor an object label"),
        (has_g & has_s, "is a gesture ({g!r}) but carries a stability ({s!r}); stability "
                        "applies to objects in the grip only"),
    ):
        if mask.any():
            i = int(np.flatnonzero(mask)[0])
            raise ValueError(
                f"{name} row {i} " + message.format(g=gesture[i], o=obj[i], s=stab[i])
                + f" ({int(mask.sum())} such row(s))."
            )
    if has_s.any() and (has_o & ~has_s).any():
        i = int(np.flatnonzero(has_o & ~has_s)[0])
        raise ValueError(
            f"{name} row {i} is an object ({obj[i]!r}) without a stability label, while "
            f"{int(has_s.sum())} other object rows have one; label all object rows or none."
        )
    return gesture, obj, stab


def scenes(gesture, obj):
    """The scene of every window from its gesture and object labels (object where no gesture)."""
    return np.array([f"gesture:{g}" if g else f"object:{o}" for g, o in zip(gesture, obj)],
                    dtype=object)


def scene_labels(Y, *, name="Y"):
    """The scene label of every row of a target table: ``"gesture:<g>"`` or ``"object:<o>"``.

    Parameters
    ----------
    Y : table
        A target table as accepted by :func:`vplnet.parse_targets`.
    name : str, default="Y"
        How the table is named in error messages.

    Returns
    -------
    labels : ndarray of shape (n_samples,) of object

    Examples
    --------
    >>> from vplnet.evaluation import scene_labels
    >>> scene_labels([["left", "", ""], ["", "cube", "stable"]]).tolist()
    ['gesture:left', 'object:cube']
    """
    gesture, obj, _ = parse_targets(Y, name=name)
    return scenes(gesture, obj)


def _check_known(columns, known, name):
    for task, col, classes in zip(TASKS, columns, known):
        if classes is None:
            continue
        bad = sorted(set(col[col != ""]) - set(classes))
        if bad:
            i = int(np.flatnonzero(np.isin(col, bad))[0])
            raise ValueError(
                f"{name} row {i}: unknown {task} label(s) {bad}; known: {list(classes)}."
            )


def _check_pair(y_true, y_pred, labels):
    t = parse_targets(y_true, name="y_true")
    p = parse_targets(y_pred, name="y_pred")
    if len(t[0]) != len(p[0]):
        raise ValueError(
            f"y_true has {len(t[0])} rows but y_pred has {len(p[0])}; they must match."
        )
    if labels is not None:
        known = [labels.get(k) for k in TASKS]
        _check_known(t, known, "y_true")
        _check_known(p, known, "y_pred")
    return t, p


def scene_accuracy(y_true, y_pred, *, labels=None):
    """Gesture + object accuracy: the paper's first figure (91 % for VPL).

    A window is right when its predicted scene (a gesture class or an object
    class) is its true one.

    Parameters
    ----------
    y_true, y_pred : tables
        Target tables as accepted by :class:`HandCameraClassifier`.
    labels : mapping of str to sequence, optional
        Known labels per column (``{"gesture": [...], ...}``); any other
        label raises ``ValueError``.

    Returns
    -------
    accuracy : float
    """
    (tg, to, _), (pg, po, _) = _check_pair(y_true, y_pred, labels)
    if len(tg) == 0:
        return float("nan")
    return float(np.mean((tg == pg) & (to == po)))


def stability_accuracy(y_true, y_pred, *, labels=None):
    """Stability accuracy where an object was detected: the paper's second figure (84 %).

    Counted over the windows that truly show an object in the grip and were
    recognised as showing an object (any object: the stability channels are
    shared by all objects).  NaN when there is no such window.

    Parameters
    ----------
    y_true, y_pred : tables
    labels : mapping of str to sequence, optional

    Returns
    -------
    accuracy : float
    """
    (_, to, ts), (_, po, ps) = _check_pair(y_true, y_pred, labels)
    detected = (to != "") & (po != "") & (ts != "")
    if not detected.any():
        return float("nan")
    return float(np.mean(ts[detected] == ps[detected]))


class WindowResult(NamedTuple):
    """The recognition of one window."""

    kind: str
    label: str
    stability: str
    margin: float
    channels: dict


@dataclass(frozen=True)
class Recognition:
    """The three-task result for a batch of windows.

    Attributes
    ----------
    kind : ndarray of shape (n_samples,)
        ``"gesture"`` or ``"object"``.
    label : ndarray of shape (n_samples,)
        The gesture or object class.
    stability : ndarray of shape (n_samples,)
        The stability class where an object was recognised, else ``""``.
    margin : ndarray of shape (n_samples,)
        Best minus second-best scene channel (a confidence; ``inf`` with a
        single scene channel).
    channels : ndarray of shape (n_samples, n_channels)
        All channel outputs.
    channel_names : ndarray of shape (n_channels,)
        ``"gesture:left"``, ..., ``"object:cube"``, ..., ``"stability:stable"``, ...
    """

    kind: np.ndarray
    label: np.ndarray
    stability: np.ndarray
    margin: np.ndarray
    channels: np.ndarray
    channel_names: np.ndarray

    def __len__(self):
        return len(self.kind)

    def __getitem__(self, i):
        return WindowResult(
            str(self.kind[i]), str(self.label[i]), str(self.stability[i]), float(self.margin[i]),
            dict(zip(self.channel_names.tolist(), self.channels[i].tolist())),
        )

    def table(self):
        """The result as a target table, shape (n_samples, 3): gesture, object, stability."""
        out = np.full((len(self), 3), "", dtype=object)
        is_g = self.kind == "gesture"
        out[is_g, 0] = self.label[is_g]
        out[~is_g, 1] = self.label[~is_g]
        out[:, 2] = self.stability
        return out


class HandCameraClassifier(_BaseVPL):
    """One VPL for the paper's three hand-camera tasks at once.

    Gestures of the instructor's hand, the object in the grip and the
    stability of the grasp are recognised by one :class:`VPLClassifier`-style
    net with the paper's output layout: one channel per gesture, one per
    object, and the stability channels shared by all objects (not one set per
    object).  The scene is the argmax over the gesture and object channels;
    when it is an object, the stability is the argmax over the stability
    channels.

    Training targets are one-hot: a gesture window has a 1 on its gesture
    channel; an object window a 1 on its object channel and on its stability
    channel.  All other channels are 0.

    Parameters
    ----------
    n_vq, n_pca, n_llm, vq_algorithm, pca_solver, llm_solver, llm_mode, llm_alpha
        As in :class:`VPLClassifier`.
    partial_fit_buffer, train_shifts, window_shape, cell_assignment, cell_softness, descriptor,
    verbose, random_state
        As in :class:`VPLClassifier`.

    Attributes
    ----------
    gesture_classes_, object_classes_, stability_classes_ : ndarray of str
        Labels of each channel group, in channel order (stability as
        stable, semi-stable, unstable when those are the labels; else sorted).
    channel_names_ : ndarray of shape (n_channels,)
        ``"gesture:<label>"``, ``"object:<label>"``, ``"stability:<label>"``.
    reference_vectors_, quantizer_, pca_nets_, llm_nets_, n_cells_, cell_sizes_, cell_variances_
        As in :class:`VPLClassifier`.

    Examples
    --------
    >>> import numpy as np
    >>> from vplnet import HandCameraClassifier
    >>> rng = np.random.default_rng(0)
    >>> X = rng.normal(size=(6, 4)) + np.repeat(np.eye(3, 4) * 9, 2, axis=0)
    >>> Y = [["left", "", ""], ["left", "", ""], ["", "cube", "stable"],
    ...      ["", "cube", "stable"], ["", "bolt", "unstable"], ["", "bolt", "unstable"]]
    >>> clf = HandCameraClassifier(n_vq=3, n_pca=1, n_llm=1, random_state=0).fit(X, Y)
    >>> clf.predict(X[2:3]).tolist()
    [['', 'cube', 'stable']]
    """

    @_fit_context(prefer_skip_nested_validation=True)
    def fit(self, X, y):
        """Train on windows ``X`` and the target table ``y``.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
        y : table
            Columns ``gesture``, ``object``, ``stability`` (see
            :func:`parse_targets`): a DataFrame, a mapping, or an array of
            shape (n_samples, k <= 3) in that column order.

        Returns
        -------
        self : HandCameraClassifier
        """
        gesture, obj, stab = parse_targets(y)
        X = validate_data(self, X, dtype=[np.float64, np.float32])
        check_consistent_length(X, gesture)
        self._set_channels(set(gesture) - {""}, set(obj) - {""}, set(stab) - {""})
        Y = self._one_hot(gesture, obj, stab)
        self.__dict__.pop("_online", None)  # a new fit ends any stream
        self._fit_vpl(X, Y)
        return self

    def partial_fit(self, X, y, classes=None):
        """Learn from one batch of windows (streaming; see :mod:`vplnet.nets._online`).

        A set far larger than memory trains batch by batch (e.g. from
        :meth:`vplnet.data.ImageSet.iter_batches`): the first ``partial_fit_buffer``
        windows are fitted as by :meth:`fit`, once (when they are all in, or at the first
        use of the model before that: any inference, a model file, or reading a fitted
        attribute); after them the nets stay and every window trains the LLM experts,
        exactly as least squares on all windows seen.  A model trained by :meth:`fit` goes
        on the same way.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
        y : table
            As in :meth:`fit`.
        classes : mapping, optional
            ``{"gesture": [...], "object": [...], "stability": [...]}``: every label the
            stream will hold.  The channel layout is fixed by the first call: by
            ``classes`` when given, else by the labels of the first batch.  A later label
            outside the layout is an error, so give ``classes`` unless the first batch
            holds every label.

        Returns
        -------
        self : HandCameraClassifier
        """
        first = not hasattr(self, "channel_names_")
        if first:
            self._validate_params()
            if classes is not None:
                if not isinstance(classes, Mapping):
                    raise ValueError(f"classes should be a mapping of task -> labels; got "
                                     f"{type(classes).__name__}.")
                unknown = sorted(set(classes) - set(TASKS))
                if unknown:
                    raise ValueError(f"classes: unknown task(s) {unknown}; expected some of "
                                     f"{list(TASKS)}.")
        gesture, obj, stab = parse_targets(y)
        X = validate_data(self, X, dtype=[np.float64, np.float32], reset=first)
        check_consistent_length(X, gesture)
        if first:
            if classes is None:
                sets = [set(col) - {""} for col in (gesture, obj, stab)]
            else:
                sets = [{str(v) for v in classes.get(t, ())} - {""} for t in TASKS]
                if not sets[0] and not sets[1]:
                    raise ValueError("classes names no gesture and no object label.")
            self._set_channels(*sets)
        self._partial_fit_vpl(X, self._one_hot(gesture, obj, stab))
        return self

    def _set_channels(self, gestures, objects, stabilities):
        self.gesture_classes_ = np.array(sorted(gestures), dtype=object)
        self.object_classes_ = np.array(sorted(objects), dtype=object)
        if stabilities <= set(STABILITY_ORDER):
            stab_classes = [s for s in STABILITY_ORDER if s in stabilities]
        else:
            stab_classes = sorted(stabilities)
        self.stability_classes_ = np.array(stab_classes, dtype=object)
        self.channel_names_ = np.array(
            [f"gesture:{g}" for g in self.gesture_classes_]
            + [f"object:{o}" for o in self.object_classes_]
            + [f"stability:{s}" for s in self.stability_classes_], dtype=object,
        )

    def _one_hot(self, gesture, obj, stab):
        """The channel targets of a parsed target table (labels known to the layout)."""
        known = self._known_labels()
        _check_known((gesture, obj, stab), [known[t] for t in TASKS], "y")
        n_g, n_o = len(self.gesture_classes_), len(self.object_classes_)
        Y = np.zeros((len(gesture), len(self.channel_names_)))
        rows = np.arange(len(gesture))
        is_g = gesture != ""
        Y[rows[is_g], np.searchsorted(self.gesture_classes_, gesture[is_g])] = 1.0
        Y[rows[~is_g], n_g + np.searchsorted(self.object_classes_, obj[~is_g])] = 1.0
        has_s = stab != ""
        s_index = {s: i for i, s in enumerate(self.stability_classes_)}
        Y[rows[has_s], n_g + n_o + np.array([s_index[s] for s in stab[has_s]], dtype=int)] = 1.0
        return Y

    def channel_outputs(self, X):
        """All channel outputs, in ``channel_names_`` order, shape (n_samples, n_channels)."""
        return self._channels(self._input_features(X))

    def recognise(self, X):
        """The three-task decision for every window.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)

        Returns
        -------
        result : Recognition
            Kind (gesture / object), label, stability (``""`` for gestures),
            the scene margin and all channel outputs.
        """
        return self._recognition(self.channel_outputs(X))

    def assess(self, X, *, novelty=False):
        """The recognition of every window with the measures of how unlike the training
        data it is, the descriptor applied once (what a live decision needs per frame).

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
        novelty : bool, default False
            Also the :meth:`novelty_score` (a fourth result).

        Returns
        -------
        result : Recognition
            As :meth:`recognise`.
        distance : ndarray of shape (n_samples,)
            As :meth:`reference_distance`.
        error : ndarray of shape (n_samples,)
            As :meth:`reconstruction_error`.
        novelty : ndarray of shape (n_samples,)
            With ``novelty=True`` only: as :meth:`novelty_score`.
        """
        F = self._input_features(X)
        out = (self._recognition(self._channels(F)), self._reference_distance(F),
               self._reconstruction_error(F))
        return out + (self._novelty_score(F),) if novelty else out

    def _recognition(self, Y):
        """The :class:`Recognition` of the channel outputs ``Y`` (n, n_channels)."""
        n_g, n_o = len(self.gesture_classes_), len(self.object_classes_)
        scene = Y[:, : n_g + n_o]
        best = np.argmax(scene, axis=1)
        if scene.shape[1] > 1:
            top2 = np.partition(scene, -2, axis=1)[:, -2:]
            margin = (top2[:, 1] - top2[:, 0]).astype(np.float64)
        else:
            margin = np.full(len(Y), np.inf)
        is_g = best < n_g
        labels = np.concatenate([self.gesture_classes_, self.object_classes_])
        stability = np.full(len(Y), "", dtype=object)
        if len(self.stability_classes_) and (~is_g).any():
            s = np.argmax(Y[~is_g, n_g + n_o:], axis=1)
            stability[~is_g] = self.stability_classes_[s]
        return Recognition(
            kind=np.where(is_g, "gesture", "object").astype(object),
            label=labels[best],
            stability=stability,
            margin=margin,
            channels=Y,
            channel_names=self.channel_names_,
        )

    def predict(self, X):
        """The decision as a target table: columns gesture, object, stability.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)

        Returns
        -------
        y : ndarray of shape (n_samples, 3) of object
            ``""`` where a task does not apply.  :meth:`recognise` gives the
            same decision with the channel outputs and the margin.
        """
        return self.recognise(X).table()

    def _known_labels(self):
        return {"gesture": list(self.gesture_classes_), "object": list(self.object_classes_),
                "stability": list(self.stability_classes_)}

    def score(self, X, y, sample_weight=None):
        """Gesture + object accuracy on ``(X, y)`` (see :func:`scene_accuracy`).

        A label in ``y`` that the model was not trained on raises ``ValueError``.
        """
        if sample_weight is not None:
            raise ValueError("sample_weight is not supported by HandCameraClassifier.score.")
        return scene_accuracy(y, self.predict(X), labels=self._known_labels())

    def stability_score(self, X, y):
        """Stability accuracy where an object was detected (see :func:`stability_accuracy`)."""
        return stability_accuracy(y, self.predict(X), labels=self._known_labels())

    # -- saved state (see vplnet.nets._vpl_state) -------------------------------

    def _output_state(self):
        groups = {"gesture": [str(v) for v in self.gesture_classes_],
                  "object": [str(v) for v in self.object_classes_],
                  "stability": [str(v) for v in self.stability_classes_]}
        return {}, {"classes": None, "channels": {
            "names": [str(v) for v in self.channel_names_], "groups": groups}}, {}

    def _restore_outputs(self, arrays, values, state):
        g = values["channels"]["groups"]
        self.gesture_classes_ = np.array(g["gesture"], dtype=object)
        self.object_classes_ = np.array(g["object"], dtype=object)
        self.stability_classes_ = np.array(g["stability"], dtype=object)
        self.channel_names_ = np.array(
            [f"gesture:{v}" for v in g["gesture"]] + [f"object:{v}" for v in g["object"]]
            + [f"stability:{v}" for v in g["stability"]], dtype=object)
        if self.channel_names_.tolist() != values["channels"]["names"]:
            raise ValueError("channel names do not match the channel groups")

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.required = True
        tags.target_tags.multi_output = True
        tags.target_tags.single_output = False
        return tags
