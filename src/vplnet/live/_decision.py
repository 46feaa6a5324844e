"""Per-frame decisions: the three-task result, rejection, k-of-n smoothing and a dead-man timer.

A frame's window is recognised by the classifier (:meth:`~vplnet.HandCameraClassifier.recognise`)
and then *rejected* -- "nothing recognised", so no motion -- when either

* its **reconstruction error** (:meth:`~vplnet.HandCameraClassifier.reconstruction_error`:
  the squared residual of the window's descriptor features in its cell's principal
  subspace) is above the calibrated ``error_threshold``: the window is unlike everything
  the model was trained on (a strange object, an unseen hand shape, an empty table, a
  face, noise), where the LLM experts extrapolate and their outputs, however confident
  they look, mean nothing (``Calibration.method == "error"``, what :func:`calibrate`
  makes by default; ``score="likelihood"`` rejects by the cells' mixture of probabilistic
  PCA instead, :meth:`~vplnet.HandCameraClassifier.novelty_score`); or
* its **margin** (best minus second-best scene channel) is below the calibrated
  ``margin_threshold``: the window looks like the training data, but the net cannot tell
  two known classes apart.

The margin alone does not reject much: the LLM experts fit their training windows exactly
and keep margins near 1 far from them (noise windows get margin 1.0 on the synthetic set).
Both thresholds are learned by :func:`calibrate` from windows the model has not seen (the
training set out of fold: ``cv`` clones fitted on the other folds, as ``vplnet live
--calibrate`` does; or held-out windows): the error threshold is the ``acceptance``
(default 0.99) quantile of their reconstruction errors, so it accepts that share of new
windows of the known classes; the margin threshold is the margin below which rejecting
the fold models' answers stops the most wrong answers for the right ones it gives up,
rejecting at most ``margin_rejection`` (default 0.01) of the right ones (the margins of the
recommended preset's soft experts spread differently from the paper's winner-take-all
ones: a constant suits neither).
benchmarks/bench_openset.py measures the candidate scores side by side on open-set beds
(docs/benchmarks.md, "Open set"): the reconstruction error separated known from unknown
windows best across them (the likelihood's residual variances, estimated from cells of
fewer windows than components, made its out-of-fold threshold too strict for the final
model: 49.6 % of held-out real windows accepted at acceptance 0.99, against 99.7 %).

A :class:`Calibration` is small JSON (version 2), saved next to a model file
(``hands.npz`` -> ``hands.live.json``) and tied to the model by a checksum of its
reference vectors, so a calibration of another model is refused.  A version-1 file (the
rule before the novelty score: nearest-reference distance and reconstruction error, each
above ``slack`` x its ``quantile``, with a constant margin of 0.2) loads and keeps that
rule (``Calibration.method == "distance-error"``); ``vplnet live MODEL --calibrate SET``
makes a version-2 one.

:class:`Decider` then smooths: a scene (a gesture or an object) becomes *active* only when
the current frame and ``k - 1`` of the ``n - 1`` frames before it agree on it (rejected
frames vote for nothing); it is dropped as soon as ``stop_after`` (default 1) consecutive
frames do not confirm it, and a **dead-man timer** drops it when no frame has confirmed it
for ``deadman_s`` seconds.  (The loop's watchdog also stops the robot when frames stop
arriving altogether.)
"""

from __future__ import annotations

import hashlib
import json
import math
from collections import Counter, deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from sklearn.base import clone
from sklearn.model_selection import KFold

from vplnet._atomic import write_text_atomically
from vplnet._files import read_bounded
from vplnet.evaluation import scene_labels

__all__ = ["Calibration", "Decider", "Decision", "calibrate", "calibrate_and_save",
           "calibration_file", "calibration_from_values", "calibration_path",
           "load_calibration", "nearest_reference_distance"]

_FORMAT = "vplnet-live-calibration"
_VERSION = 2  # 2: the error or novelty rule at a stated acceptance, the calibrated margin
_DEFAULT_MARGIN = 0.2  # the margin threshold of a version-1 calibration or none
_RECALIBRATE = "recalibrate: vplnet live MODEL --calibrate SET"


def model_key(model):
    """A checksum of the model's reference vectors (ties a calibration to its model)."""
    refs = np.ascontiguousarray(model.reference_vectors_, dtype=np.float64)
    return hashlib.sha256(refs.tobytes()).hexdigest()


def nearest_reference_distance(model, X):
    """Euclidean distance of every window to its nearest reference vector.

    Parameters
    ----------
    model : fitted HandCameraClassifier or VPLClassifier
    X : ndarray of shape (n_samples, n_features)
        Windows (measured in the model's descriptor space, where its reference vectors
        are).

    Returns
    -------
    distance : ndarray of shape (n_samples,), float64
    """
    # the reference vectors live in the descriptor's space: the model measures there
    return model.reference_distance(np.atleast_2d(X))


@dataclass(frozen=True)
class Calibration:
    """The rejection thresholds learned for one model.

    Attributes
    ----------
    distance_threshold : float
        ``slack`` x the ``quantile`` of the calibration windows' nearest-reference
        distances (the rule of ``method="distance-error"``: a window farther is rejected).
    error_threshold : float
        The same of their reconstruction errors.
    quantile, slack : float
        How those two were made.
    n_windows : int
        Calibration windows used.
    model_key : str
        sha256 of the model's reference vectors.
    novelty_threshold : float or None
        A window with a larger :meth:`~vplnet.HandCameraClassifier.novelty_score` is
        rejected (``method="likelihood"``); None for the other rules.
    acceptance : float or None
        The share of the calibration windows the rule accepts (``method="error"``: whose
        reconstruction error is at most ``error_threshold``; ``"likelihood"``: whose
        novelty score is at most ``novelty_threshold``): what it was made for, held-out
        windows of the known classes it accepts.
    margin_threshold : float or None
        A window with a smaller scene margin is rejected: two known classes too close to
        call (below it, the calibration windows recognised wrongly outnumber the right
        ones most).  None: the decider's constant 0.2 (a version-1 file).
    margin_rejection : float or None
        The most of the correctly recognised calibration windows it was allowed to
        reject.
    score : str or None
        ``"error"``: the rule rejects by the reconstruction error alone, at
        ``error_threshold`` (the ``acceptance`` quantile of the calibration windows'
        errors, no slack); None: by the novelty score when ``novelty_threshold`` is set,
        else by distance and error (the old rule).
    """

    distance_threshold: float
    error_threshold: float
    quantile: float
    slack: float
    n_windows: int
    model_key: str
    novelty_threshold: float | None = None
    acceptance: float | None = None
    margin_threshold: float | None = None
    margin_rejection: float | None = None
    score: str | None = None

    @property
    def method(self):
        """``"error"`` (the reconstruction error), ``"likelihood"`` (the novelty score) or
        ``"distance-error"`` (the rule of version-1 files: distance and reconstruction
        error, each above ``slack`` x its ``quantile``)."""
        if self.novelty_threshold is not None:
            return "likelihood"
        return "error" if self.score == "error" else "distance-error"

    def to_dict(self):
        return {"format": _FORMAT, "version": _VERSION, "method": self.method,
                "novelty_threshold": self.novelty_threshold, "acceptance": self.acceptance,
                "margin_threshold": self.margin_threshold,
                "margin_rejection": self.margin_rejection,
                "distance_threshold": self.distance_threshold,
                "error_threshold": self.error_threshold, "quantile": self.quantile,
                "slack": self.slack, "n_windows": self.n_windows, "model_key": self.model_key}

    def save(self, path):
        """Write the calibration as JSON, atomically (a temporary file, then a rename)."""
        return write_text_atomically(path, json.dumps(self.to_dict(), indent=1) + "\n")

    @classmethod
    def load(cls, path, model=None):
        """Read a calibration; with ``model``, refuse one made for another model.

        A version-1 file (before the novelty score) loads with its old rule
        (``method == "distance-error"``).

        Raises
        ------
        ValueError
            Not a calibration file, another version, a bad field, or another model's
            calibration; the message names the file (and, for another version, how to
            calibrate again).
        """
        path = Path(path)
        try:  # a regular file, at most 1 MiB
            d = json.loads(read_bounded(path, max_bytes=2**20,
                                        expected="a JSON file").decode("utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
            raise ValueError(f"calibration {path}: cannot be read as JSON ({exc})") from None
        if not isinstance(d, dict) or d.get("format") != _FORMAT:
            raise ValueError(f"calibration {path}: not a {_FORMAT} file")
        version = d.get("version")
        if isinstance(version, bool) or version not in (1, _VERSION):
            raise ValueError(f"calibration {path}: version {version!r} is not supported "
                             f"(expected 1 or {_VERSION}); {_RECALIBRATE}")
        thr = {key: _number(path, d, key, positive=True)
               for key in ("distance_threshold", "error_threshold")}
        extra = {}
        if version >= 2:
            method = d.get("method")
            if method not in ("error", "likelihood", "distance-error"):
                raise ValueError(f"calibration {path}: method={method!r} should be "
                                 "'error', 'likelihood' or 'distance-error'")
            if method == "likelihood":
                extra["novelty_threshold"] = _number(path, d, "novelty_threshold")
            if method in ("error", "likelihood"):
                extra["acceptance"] = _number(path, d, "acceptance", unit=True)
            if method == "error":
                extra["score"] = "error"
            for key in ("margin_threshold", "margin_rejection"):
                if d.get(key) is not None:
                    extra[key] = _number(path, d, key, unit=key == "margin_rejection",
                                         nonnegative=True)
        cal = cls(thr["distance_threshold"], thr["error_threshold"],
                  float(d.get("quantile", 0)), float(d.get("slack", 0)),
                  int(d.get("n_windows", 0)), str(d.get("model_key", "")), **extra)
        if model is not None and cal.model_key != model_key(model):
            raise ValueError(f"calibration {path} was made for another model (its reference "
                             "vectors differ); calibrate again for this model")
        return cal


def _number(path, d, key, *, positive=False, nonnegative=False, unit=False):
    """Field ``key`` of a calibration file as a finite float, or a ValueError naming it."""
    v = d.get(key)
    ok = (not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)
          and (not positive or v > 0) and (not nonnegative or v >= 0)
          and (not unit or 0 <= v <= 1))
    if not ok:
        want = ("a positive number" if positive else "a number in [0, 1]" if unit
                else "a number >= 0" if nonnegative else "a finite number")
        raise ValueError(f"calibration {path}: {key}={v!r} should be {want}")
    return float(v)


def calibration_path(model_path):
    """Where the calibration of a model file lives: ``hands.npz`` -> ``hands.live.json``."""
    p = Path(model_path)
    return p.with_name(p.stem + ".live.json")


def calibration_file(model_path=None, path=None):
    """The calibration file to read or write: ``path`` if given, else the one beside the
    model file ``model_path`` (:func:`calibration_path`).

    Raises
    ------
    ValueError
        Neither is given.
    """
    if path is not None:
        return Path(path)
    if model_path is None:
        raise ValueError("model_path=None and path=None: give the model file (its calibration "
                         "lies beside it) or the calibration file")
    return calibration_path(model_path)


def load_calibration(model, *, model_path=None, path=None):
    """The calibration of ``model`` from the file :func:`calibration_file` names.

    Parameters
    ----------
    model : fitted HandCameraClassifier
        The calibration must have been made for it (its reference vectors' checksum).
    model_path : str or path, optional
        The model's file: its calibration is read from beside it (``hands.npz`` ->
        ``hands.live.json``) unless ``path`` is given.
    path : str or path, optional
        The calibration file.

    Returns
    -------
    Calibration

    Raises
    ------
    FileNotFoundError
        The file does not exist (the message names it).
    ValueError
        Not a calibration file, a bad field, or another model's calibration (see
        :meth:`Calibration.load`); neither ``model_path`` nor ``path`` given.
    """
    file = calibration_file(model_path, path)
    if not file.is_file():
        if path is not None:
            raise FileNotFoundError(f"path={str(file)!r}: the calibration file does not exist")
        raise FileNotFoundError(
            f"no calibration beside model_path={str(model_path)!r}: {file} does not exist; "
            "make one with calibrate_and_save(model, X, Y, model_path=...)")
    return Calibration.load(file, model)


def calibrate_and_save(model, X, Y=None, *, model_path=None, path=None, **kwargs):
    """:func:`calibrate` ``model`` on ``X`` (and ``Y``) and save the calibration where
    :func:`load_calibration` finds it.

    Parameters
    ----------
    model, X, Y, **kwargs
        As in :func:`calibrate` (``cv``, ``quantile``, ``slack``, ``random_state``).
    model_path : str or path, optional
        The model's file: the calibration is saved beside it unless ``path`` is given.
    path : str or path, optional
        The calibration file to write (atomically).

    Returns
    -------
    calibration : Calibration
    path : Path
        Where it was saved.

    Raises
    ------
    ValueError
        As :func:`calibrate`; neither ``model_path`` nor ``path`` given (checked first).
    OSError
        The file cannot be written.
    """
    file = calibration_file(model_path, path)
    cal = calibrate(model, X, Y, **kwargs)
    cal.save(file)
    return cal, file


def calibrate(model, X, Y=None, *, cv=5, acceptance=0.99, margin_rejection=0.01,
              quantile=0.99, slack=1.25, random_state=0, score="error"):
    """Learn the rejection thresholds from windows the model should accept.

    The thresholds must describe *unseen* windows of the known classes: a model explains its
    own training windows far better than new ones (on the synthetic set the local PCA nets
    reconstruct training windows about three times better than new windows of the same
    classes; thresholds from the training windows rejected 56-63 % of new ones).  So give
    the training set with its targets ``Y``: then ``cv`` clones of the model are fitted on
    ``cv - 1`` folds each and measured on the fold left out, and the thresholds come from
    those out-of-fold values (what ``vplnet live --calibrate`` does); or held-out windows
    (``Y=None``; the margin threshold then stays the decider's constant 0.2).

    Parameters
    ----------
    model : fitted HandCameraClassifier
        Trained by this vplnet (a model file of a vplnet before the novelty score has no
        cells' variances: retrain it, or use ``calibration_from_values`` without novelty
        scores for the old rule).
    X : array-like of shape (n_samples, n_features)
        Windows preprocessed like the training windows (at least 10).
    Y : target table, optional
        With it, ``X, Y`` is the training set and the values are out-of-fold.
    cv : int, default 5
        Folds when ``Y`` is given.
    acceptance : float in (0, 1], default 0.99
        The error threshold (``score="error"``) or the novelty threshold
        (``score="likelihood"``) is this quantile of the out-of-fold values: it accepts
        this share of new windows of the known classes.
    margin_rejection : float in [0, 1), default 0.01
        The margin threshold is the margin below which rejecting the out-of-fold answers
        stops the most wrong ones for the right ones it gives up, rejecting at most this
        share of the right ones (0: no margin test).  Needs ``Y``; without, the decider's
        constant 0.2 stays.
    quantile : float in (0, 1], default 0.99
    slack : float >= 1, default 1.25
        Of the distance and reconstruction-error thresholds (``slack * quantile(values)``;
        kept for reference and for the old rule).
    random_state : int, default 0
        Fold assignment.
    score : {"error", "likelihood"}, default "error"
        What the rule rejects by: the reconstruction error, or the novelty score
        (:meth:`~vplnet.HandCameraClassifier.novelty_score`).

    Returns
    -------
    Calibration
    """
    if score not in ("error", "likelihood"):
        raise ValueError(f"score={score!r} should be 'error' or 'likelihood'")
    X = np.ascontiguousarray(X)
    if X.ndim != 2 or len(X) < 10:
        raise ValueError(f"calibration windows have shape {X.shape}; expected (n, n_features) "
                         "with n >= 10")
    _check_quantile_slack(quantile, slack)
    _check_acceptance(acceptance, margin_rejection)
    novelty = score == "likelihood"
    if novelty:
        model.novelty_score(X[:1])  # a model without the cells' variances says so first
    n = len(X)
    d, e, nov, margin = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    correct = np.ones(n, dtype=bool)
    if Y is None:  # no targets: right and wrong answers unknown, the margin not calibrated
        _, d[:], e[:], nov[:] = _assess(model, X, novelty)
        margin = None
    else:
        if isinstance(cv, bool) or not isinstance(cv, int) or cv < 2:
            raise ValueError(f"cv={cv!r} should be an integer >= 2")
        Y = np.asarray(Y, dtype=object)
        if len(Y) != n:
            raise ValueError(f"X has {n} windows but Y has {len(Y)} rows")
        truth = scene_labels(Y)
        for train, test in KFold(cv, shuffle=True, random_state=random_state).split(X):
            m = clone(model).fit(X[train], Y[train])
            r, d[test], e[test], nov[test] = _assess(m, X[test], novelty)
            margin[test] = r.margin
            correct[test] = scene_labels(r.table()) == truth[test]
    return calibration_from_values(model, d, e, quantile=quantile, slack=slack,
                                   novelty=nov if novelty else None, margins=margin,
                                   correct=correct, acceptance=acceptance,
                                   margin_rejection=margin_rejection, score=score)


def _assess(model, X, novelty):
    """``model.assess``'s four values, the novelty NaN unless asked for."""
    if novelty:
        return model.assess(X, novelty=True)
    r, d, e = model.assess(X)
    return r, d, e, np.full(len(X), np.nan)


def _margin_threshold(margins, correct, margin_rejection):
    """The calibrated margin threshold ``t``: rejecting the windows with a margin below it
    gives up the fewest right answers for the wrong ones it stops (the most wrong minus
    right below ``t``; of equals, the largest ``t``), rejecting at most ``margin_rejection``
    of the right ones; 0 (no margin test) when no ``t`` stops more wrong answers than it
    gives up right ones.  ``t`` lies halfway between the last rejected and the first
    accepted margin."""
    keep = np.isfinite(margins)  # a model of one scene class has infinite margins
    m, ok = margins[keep], correct[keep]
    if not len(m) or margin_rejection <= 0 or ok.all():
        return 0.0
    order = np.argsort(m, kind="stable")
    m, ok = m[order], ok[order]
    # k windows rejected: those below m[k]; only where the margin changes between k-1, k
    k = np.flatnonzero(np.diff(m) > 0) + 1
    right = np.cumsum(ok)[k - 1]
    gain = (k - right) - right  # wrong answers stopped minus right ones given up
    gain[right > margin_rejection * ok.sum()] = 0
    if not len(k) or gain.max() <= 0:
        return 0.0
    j = k[np.flatnonzero(gain == gain.max())[-1]]
    return float(max(0.5 * (m[j - 1] + m[j]), 0.0))


def _check_quantile_slack(quantile, slack):
    if not 0 < quantile <= 1:
        raise ValueError(f"quantile={quantile!r} should be in (0, 1]")
    if not slack >= 1:
        raise ValueError(f"slack={slack!r} should be >= 1")


def _check_acceptance(acceptance, margin_rejection):
    if isinstance(acceptance, bool) or not (isinstance(acceptance, (int, float))
                                            and 0 < acceptance <= 1):
        raise ValueError(f"acceptance={acceptance!r} should be in (0, 1]: the share of new "
                         "windows of the known classes to accept")
    if isinstance(margin_rejection, bool) or not (isinstance(margin_rejection, (int, float))
                                                  and 0 <= margin_rejection < 1):
        raise ValueError(f"margin_rejection={margin_rejection!r} should be in [0, 1): the "
                         "share of correctly recognised windows the margin may reject")


def calibration_from_values(model, distances, errors, *, quantile=0.99, slack=1.25,
                            novelty=None, margins=None, correct=None, acceptance=0.99,
                            margin_rejection=0.01, score=None):
    """The :class:`Calibration` of ``model`` from values of windows it should accept,
    measured by models that had not seen them.

    What :func:`calibrate` does after measuring; for a caller that has fold models
    already (teaching scores a refit by cross-validation and calibrates on the same folds'
    out-of-fold values, :class:`~vplnet.live.Teacher`).

    Parameters
    ----------
    model : fitted HandCameraClassifier
        The model the thresholds are for (its key ties the calibration to it).
    distances, errors : array-like of shape (n_windows,)
        Out-of-fold nearest-reference distances and reconstruction errors (n >= 10).
    quantile, slack : float
        As in :func:`calibrate`.
    novelty : array-like of shape (n_windows,), optional
        Out-of-fold novelty scores (:meth:`~vplnet.HandCameraClassifier.novelty_score`):
        with them the calibration rejects by the novelty score (``method="likelihood"``);
        without, by distance and reconstruction error (the old rule).
    margins : array-like of shape (n_windows,), optional
        Out-of-fold scene margins: with them the margin threshold is calibrated (see
        :func:`calibrate`), else it stays the decider's constant (0.2).
    correct : array-like of bool of shape (n_windows,), optional
        Which of them were recognised correctly (default: all, which leaves no margin
        worth rejecting: threshold 0).
    acceptance, margin_rejection : float
        As in :func:`calibrate`.
    score : {"error", "likelihood"} or None
        ``"error"``: the rule rejects by the reconstruction error, at the ``acceptance``
        quantile of ``errors``; None: by ``novelty`` when it is given (``"likelihood"``
        needs it), else by distance and error (the old rule).

    Returns
    -------
    Calibration
    """
    if score not in (None, "error", "likelihood"):
        raise ValueError(f"score={score!r} should be 'error', 'likelihood' or None")
    if score == "likelihood" and novelty is None:
        raise ValueError("score='likelihood' needs the novelty scores (novelty=)")
    d = np.asarray(distances, dtype=np.float64).ravel()
    e = np.asarray(errors, dtype=np.float64).ravel()
    if len(d) != len(e) or len(d) < 10 or not (np.isfinite(d).all() and np.isfinite(e).all()):
        raise ValueError(f"distances ({len(d)}) and errors ({len(e)}) should be as many "
                         "finite values, at least 10")
    _check_quantile_slack(quantile, slack)
    _check_acceptance(acceptance, margin_rejection)
    extra = {}
    if novelty is not None:
        v = np.asarray(novelty, dtype=np.float64).ravel()
        if len(v) != len(d) or not np.isfinite(v).all():
            raise ValueError(f"novelty ({len(v)}) should be {len(d)} finite values, one per "
                             "distance")
        if score != "error":
            extra = {"novelty_threshold": float(np.quantile(v, acceptance)),
                     "acceptance": float(acceptance)}
    error_threshold = float(slack * np.quantile(e, quantile))
    if score == "error":
        error_threshold = float(np.quantile(e, acceptance))
        extra = {"acceptance": float(acceptance), "score": "error"}
    if margins is not None:
        m = np.asarray(margins, dtype=np.float64).ravel()
        ok = np.ones(len(m), dtype=bool) if correct is None else np.asarray(correct,
                                                                          dtype=bool).ravel()
        if len(m) != len(d) or len(ok) != len(d) or np.isnan(m).any():
            raise ValueError(f"margins ({len(m)}) and correct ({len(ok)}) should be {len(d)} "
                             "values each, one per distance, and margins not NaN")
        extra.update(margin_threshold=_margin_threshold(m, ok, margin_rejection),
                     margin_rejection=float(margin_rejection))
    return Calibration(float(slack * np.quantile(d, quantile)), error_threshold,
                       float(quantile), float(slack), len(d), model_key(model), **extra)


def _check_novelty(model, calibration):
    """A calibration by the novelty score needs a model that has one (ValueError saying
    what to do for a model file of a vplnet before it)."""
    if calibration is not None and calibration.method == "likelihood":
        model.novelty_score(np.zeros((1, model.n_features_in_), dtype=np.float32))


@dataclass
class Decision:
    """What one frame decided.

    Attributes
    ----------
    index, t_ns : int
        The frame and its timestamp.
    kind, label, stability : str
        The classifier's raw result for this frame (``""`` stability for gestures).
    margin, distance, error : float
        Best minus second-best scene channel; distance to the nearest reference vector;
        reconstruction error.
    recognised : bool
        False when rejected; ``reason`` says why ("low margin 0.03 < 0.2", ...).
    channels : ndarray
        All channel outputs (``channel_names`` of the model).
    active : str or None
        The smoothed scene after this frame: ``"gesture:left"``, ``"object:cube"`` or None.
    active_stability : str
        For an active object, the majority stability of its recent frames, else ``""``.
    novelty : float
        The window's novelty score (NaN when the calibration does not use it).
    """

    index: int
    t_ns: int
    kind: str
    label: str
    stability: str
    margin: float
    distance: float
    error: float
    recognised: bool
    reason: str
    channels: np.ndarray
    active: str | None = None
    active_stability: str = ""
    latency_ns: dict = field(default_factory=dict)
    novelty: float = float("nan")

    @property
    def scene(self):
        """The frame's own scene ``"kind:label"``, or None when rejected."""
        return f"{self.kind}:{self.label}" if self.recognised else None

    @property
    def gesture(self):
        """The active gesture (smoothed) or None."""
        if self.active and self.active.startswith("gesture:"):
            return self.active.split(":", 1)[1]
        return None

    @property
    def object(self):
        """The active object (smoothed) or None."""
        if self.active and self.active.startswith("object:"):
            return self.active.split(":", 1)[1]
        return None


class Decider:
    """Recognition, rejection and temporal smoothing of a stream of windows.

    Parameters
    ----------
    model : fitted HandCameraClassifier
    calibration : Calibration or None
        Its thresholds reject windows unlike the training data; ``None`` turns those tests
        off (not recommended: say so to the user).
    margin_threshold : float or None, default None
        Frames with a smaller scene margin are rejected.  None: the calibration's
        (calibrated for the model, :func:`calibrate`), or 0.2 without one (no calibration,
        or a version-1 file).
    k, n : int, default 3 and 5
        The active scene changes when ``k`` of the last ``n`` frames agree (``2k > n``, so
        at most one scene can have ``k`` votes).
    deadman_s : float, default 0.5
        No frame confirming the active scene for this long drops it.
    idle_gestures : tuple of str, default ("none",)
        Gesture classes that mean "no gesture shown" (a class trained on views without the
        instructor's hand): recognised, but they vote for nothing and never move the robot.
    stop_after : int, default 1
        The active scene is dropped after this many consecutive frames that do not confirm
        it: 1 stops at the first frame without the gesture (starting needs ``k`` of ``n``,
        stopping is immediate: a misread frame costs a short stop, never a motion without a
        gesture).
    """

    def __init__(self, model, *, calibration=None, margin_threshold=None, k=3, n=5,
                 deadman_s=0.5, stop_after=1, idle_gestures=("none",)):
        for name, v in (("k", k), ("n", n)):
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name}={v!r} should be a positive integer")
        if not (k <= n and 2 * k > n):
            raise ValueError(f"k={k}, n={n}: need k <= n and 2k > n (k of n frames must agree, "
                             "and only one scene can have k votes)")
        if margin_threshold is not None and (
                isinstance(margin_threshold, bool)
                or not (isinstance(margin_threshold, (int, float)) and margin_threshold >= 0)):
            raise ValueError(f"margin_threshold={margin_threshold!r} should be >= 0 (or None: "
                             "the calibration's)")
        if not (isinstance(deadman_s, (int, float)) and deadman_s > 0):
            raise ValueError(f"deadman_s={deadman_s!r} should be a positive number of seconds")
        if not hasattr(model, "gesture_classes_"):
            raise ValueError("the live loop needs a fitted HandCameraClassifier (gesture, "
                             f"object and stability channels); got {type(model).__name__}")
        _check_novelty(model, calibration)
        self.model = model
        self._margin_given = None if margin_threshold is None else float(margin_threshold)
        self._set_calibration(calibration)
        self.k, self.n = k, n
        self.deadman_s = float(deadman_s)
        if isinstance(stop_after, bool) or not isinstance(stop_after, int) or stop_after < 1:
            raise ValueError(f"stop_after={stop_after!r} should be a positive integer")
        self.stop_after = stop_after
        self.idle = {f"gesture:{g}" for g in idle_gestures}
        self.channel_names = list(model.channel_names_)
        self.reset()

    def swap_model(self, model, calibration):
        """Decide with ``model`` and ``calibration`` from the next frame on, history
        forgotten (no vote of the old model carries over).

        All or nothing: both are checked first (a fitted HandCameraClassifier; a
        calibration made for it, or None), then replaced together with the channel names.
        Call it from the thread that calls :meth:`decide` (the loop's; see
        :meth:`LiveLoop.swap_model <vplnet.live.LiveLoop.swap_model>`).

        Raises
        ------
        ValueError
            Not a fitted HandCameraClassifier, or a calibration of another model; nothing
            is changed.
        """
        if not hasattr(model, "gesture_classes_"):
            raise ValueError("swap_model needs a fitted HandCameraClassifier; got "
                             f"{type(model).__name__}")
        if calibration is not None and calibration.model_key != model_key(model):
            raise ValueError("swap_model: the calibration was made for another model (its "
                             "reference vectors differ)")
        _check_novelty(model, calibration)
        self.model = model
        self._set_calibration(calibration)
        self.channel_names = list(model.channel_names_)
        self.reset()

    def _set_calibration(self, calibration):
        self.calibration = calibration
        if self._margin_given is not None:
            self.margin_threshold = self._margin_given
        elif calibration is not None and calibration.margin_threshold is not None:
            self.margin_threshold = float(calibration.margin_threshold)
        else:
            self.margin_threshold = _DEFAULT_MARGIN

    def reset(self):
        """Forget the history: nothing active (after a reconnect, a grasp, a new episode)."""
        self._votes = deque(maxlen=self.n)
        self._stab = deque(maxlen=self.n)
        self.active = None
        self._confirmed_ns = None
        self._misses = 0

    def decide(self, x, t_ns):
        """One window (flattened, float32) at time ``t_ns`` -> :class:`Decision`."""
        X = np.ascontiguousarray(x, dtype=np.float32).reshape(1, -1)
        r, dist, err, nov = self._assess(X)  # the descriptor once per frame
        kind, label, stab = str(r.kind[0]), str(r.label[0]), str(r.stability[0])
        margin = float(r.margin[0])
        reason = self._reasons(np.array([margin]), dist, err, nov)[0]
        d = Decision(index=-1, t_ns=int(t_ns), kind=kind, label=label, stability=stab,
                     margin=margin, distance=float(dist[0]), error=float(err[0]),
                     recognised=not reason, reason=reason,
                     channels=r.channels[0].astype(np.float64), novelty=float(nov[0]))
        self._update(d)
        return d

    def judge(self, X):
        """Which windows the rejection lets through, without touching the smoothing
        history (for measuring the rejection on a set: benchmarks/bench_openset.py).

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)

        Returns
        -------
        recognised : ndarray of bool, shape (n_samples,)
        reasons : list of str
            Why each rejected window was rejected (``""`` for the others).
        """
        X = np.ascontiguousarray(X, dtype=np.float32)
        if X.ndim != 2:
            raise ValueError(f"X has shape {X.shape}; expected (n_samples, n_features)")
        r, dist, err, nov = self._assess(X)
        reasons = self._reasons(np.asarray(r.margin, dtype=np.float64), dist, err, nov)
        return np.array([not s for s in reasons], dtype=bool), reasons

    def _assess(self, X):
        """``(recognition, distance, error, novelty)``; novelty NaN unless the calibration
        rejects by it."""
        cal = self.calibration
        if cal is not None and cal.method == "likelihood":
            return self.model.assess(X, novelty=True)
        r, dist, err = self.model.assess(X)
        return r, dist, err, np.full(len(X), np.nan)

    def _reasons(self, margin, dist, err, nov):
        """The rejection reason of every window (``""``: recognised)."""
        cal, out = self.calibration, []
        for m, d, e, v in zip(margin, dist, err, nov):
            reason = ""
            if cal is not None and cal.method == "likelihood":
                if not v <= cal.novelty_threshold:
                    reason = (f"unlike the training data: novelty {v:.3f} > "
                              f"{cal.novelty_threshold:.3f}")
            elif cal is not None and cal.method == "error":
                if not e <= cal.error_threshold:
                    reason = (f"unlike the training data: reconstruction error {e:.3g} > "
                              f"{cal.error_threshold:.3g}")
            elif cal is not None and d > cal.distance_threshold:
                reason = (f"far from the training data: distance {d:.2f} > "
                          f"{cal.distance_threshold:.2f}")
            elif cal is not None and e > cal.error_threshold:
                reason = (f"unlike the training data: reconstruction error {e:.2f} > "
                          f"{cal.error_threshold:.2f}")
            if not reason and m < self.margin_threshold:
                reason = f"low margin {m:.3f} < {self.margin_threshold:.3g}"
            out.append(reason)
        return out

    def reject(self, t_ns, reason):
        """Count a frame that could not be recognised at all (e.g. malformed) as nothing."""
        d = Decision(index=-1, t_ns=int(t_ns), kind="", label="", stability="", margin=0.0,
                     distance=float("nan"), error=float("nan"), recognised=False,
                     reason=reason,
                     channels=np.zeros(len(self.channel_names)))
        self._update(d)
        return d

    def _update(self, d):
        scene = d.scene
        if scene in self.idle:
            scene = None
        self._votes.append(scene)
        self._stab.append((scene, d.stability))
        counts = Counter(self._votes)
        if scene is not None and scene != self.active and counts[scene] >= self.k:
            self.active = scene  # this frame and k - 1 of the n - 1 before it agree
            self._misses = 0
        if self.active is not None:
            if scene == self.active:
                self._confirmed_ns = d.t_ns
                self._misses = 0
            else:
                self._misses += 1
                if self._misses >= self.stop_after:
                    self.active = None
                    self._confirmed_ns = None
        if (self.active is not None and self._confirmed_ns is not None
                and (d.t_ns - self._confirmed_ns) > self.deadman_s * 1e9):
            self.active = None  # dead-man: nothing confirmed the scene for too long
            self._confirmed_ns = None
        d.active = self.active
        if self.active is not None and self.active.startswith("object:"):
            s = Counter(st for sc, st in self._stab if sc == self.active and st)
            d.active_stability = s.most_common(1)[0][0] if s else ""
        return d

    def time_since_confirmed(self, t_ns):
        """Seconds since the active scene was last confirmed (inf when nothing is active)."""
        if self._confirmed_ns is None:
            return math.inf
        return (t_ns - self._confirmed_ns) / 1e9
