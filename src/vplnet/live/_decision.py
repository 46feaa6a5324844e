"""Per-frame decisions: the three-task result, rejection, k-of-n smoothing and a dead-man timer.

A frame's window is recognised by the classifier (:meth:`~vplnet.HandCameraClassifier.recognise`)
and then *rejected* -- "nothing recognised", so no motion -- when either

* its **margin** (best minus second-best scene channel) is below ``margin_threshold``: the
  net cannot tell two classes apart; or
* its **distance** to the nearest reference vector (the VQ stage's best match, Euclidean, in
  window units) is above the calibrated ``distance_threshold``: the window is far from
  everything the model was trained on (a strange object, a hand far off centre), where the
  LLM experts extrapolate and their outputs, however confident they look, mean nothing; or
* its **reconstruction error** (squared distance to the best-match cell's principal
  subspace) is above the calibrated ``error_threshold``: the window is near a reference
  vector but does not look like that cell's training windows (an empty table is the
  typical case: on the synthetic set its distance is within the training range, its
  reconstruction error six times the largest training one).

The margin alone does not reject much: the LLM experts fit their training windows exactly
and keep margins near 1 far from them (noise windows get margin 1.0 on the synthetic set).
Both thresholds are learned by :func:`calibrate` from windows the model has not seen
(held-out windows, or out-of-fold on the training set): the ``quantile`` (default 0.99) of
their values, times ``slack`` (default 1.25).  A :class:`Calibration` is
small JSON, saved next to a model file (``hands.npz`` -> ``hands.live.json``) and tied to
the model by a checksum of its reference vectors, so a calibration of another model is
refused.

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

__all__ = ["Calibration", "Decider", "Decision", "calibrate", "calibrate_and_save",
           "calibration_file", "calibration_from_values", "calibration_path",
           "load_calibration", "nearest_reference_distance"]

_FORMAT = "vplnet-live-calibration"
_VERSION = 1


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
        A window farther than this from every reference vector is rejected.
    error_threshold : float
        A window with a larger reconstruction error is rejected.
    quantile, slack : float
        How they were made: ``slack * quantile(values of the calibration windows)``.
    n_windows : int
        Calibration windows used.
    model_key : str
        sha256 of the model's reference vectors.
    """

    distance_threshold: float
    error_threshold: float
    quantile: float
    slack: float
    n_windows: int
    model_key: str

    def to_dict(self):
        return {"format": _FORMAT, "version": _VERSION,
                "distance_threshold": self.distance_threshold,
                "error_threshold": self.error_threshold, "quantile": self.quantile,
                "slack": self.slack, "n_windows": self.n_windows, "model_key": self.model_key}

    def save(self, path):
        """Write the calibration as JSON, atomically (a temporary file, then a rename)."""
        return write_text_atomically(path, json.dumps(self.to_dict(), indent=1) + "\n")

    @classmethod
    def load(cls, path, model=None):
        """Read a calibration; with ``model``, refuse one made for another model.

        Raises
        ------
        ValueError
            Not a calibration file, a bad field, or another model's calibration; the message
            names the file.
        """
        path = Path(path)
        try:  # a regular file, at most 1 MiB
            d = json.loads(read_bounded(path, max_bytes=2**20,
                                        expected="a JSON file").decode("utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
            raise ValueError(f"calibration {path}: cannot be read as JSON ({exc})") from None
        if not isinstance(d, dict) or d.get("format") != _FORMAT:
            raise ValueError(f"calibration {path}: not a {_FORMAT} file")
        if d.get("version") != _VERSION:
            raise ValueError(f"calibration {path}: version {d.get('version')!r} is not "
                             f"supported (expected {_VERSION})")
        thr = {}
        for key in ("distance_threshold", "error_threshold"):
            v = d.get(key)
            if (isinstance(v, bool) or not isinstance(v, (int, float))
                    or not math.isfinite(v) or v <= 0):
                raise ValueError(f"calibration {path}: {key}={v!r} should be a positive "
                                 "number")
            thr[key] = float(v)
        cal = cls(thr["distance_threshold"], thr["error_threshold"],
                  float(d.get("quantile", 0)), float(d.get("slack", 0)),
                  int(d.get("n_windows", 0)), str(d.get("model_key", "")))
        if model is not None and cal.model_key != model_key(model):
            raise ValueError(f"calibration {path} was made for another model (its reference "
                             "vectors differ); calibrate again for this model")
        return cal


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


def calibrate(model, X, Y=None, *, cv=5, quantile=0.99, slack=1.25, random_state=0):
    """Learn the rejection thresholds from windows the model should accept.

    The thresholds must describe *unseen* windows of the known classes: a model explains its
    own training windows far better than new ones (on the synthetic set the local PCA nets
    reconstruct training windows about three times better than new windows of the same
    classes; thresholds from the training windows rejected 56-63 % of new ones).  So either
    give held-out windows (``Y=None``), or the training set with its targets ``Y``: then
    ``cv`` clones of the model are fitted on ``cv - 1`` folds each and measured on the fold
    left out, and the thresholds come from those out-of-fold values.

    Parameters
    ----------
    model : fitted HandCameraClassifier
    X : array-like of shape (n_samples, n_features)
        Windows preprocessed like the training windows (at least 10).
    Y : target table, optional
        With it, ``X, Y`` is the training set and the values are out-of-fold.
    cv : int, default 5
        Folds when ``Y`` is given.
    quantile : float in (0, 1], default 0.99
    slack : float >= 1, default 1.25
        Each threshold is ``slack * quantile(values)``.
    random_state : int, default 0
        Fold assignment.

    Returns
    -------
    Calibration
    """
    X = np.ascontiguousarray(X)
    if X.ndim != 2 or len(X) < 10:
        raise ValueError(f"calibration windows have shape {X.shape}; expected (n, n_features) "
                         "with n >= 10")
    _check_quantile_slack(quantile, slack)
    if Y is None:
        d = nearest_reference_distance(model, X)
        e = model.reconstruction_error(X).astype(np.float64)
    else:
        if isinstance(cv, bool) or not isinstance(cv, int) or cv < 2:
            raise ValueError(f"cv={cv!r} should be an integer >= 2")
        Y = np.asarray(Y, dtype=object)
        if len(Y) != len(X):
            raise ValueError(f"X has {len(X)} windows but Y has {len(Y)} rows")
        d, e = np.empty(len(X)), np.empty(len(X))
        for train, test in KFold(cv, shuffle=True, random_state=random_state).split(X):
            m = clone(model).fit(X[train], Y[train])
            d[test] = nearest_reference_distance(m, X[test])
            e[test] = m.reconstruction_error(X[test])
    return calibration_from_values(model, d, e, quantile=quantile, slack=slack)


def _check_quantile_slack(quantile, slack):
    if not 0 < quantile <= 1:
        raise ValueError(f"quantile={quantile!r} should be in (0, 1]")
    if not slack >= 1:
        raise ValueError(f"slack={slack!r} should be >= 1")


def calibration_from_values(model, distances, errors, *, quantile=0.99, slack=1.25):
    """The :class:`Calibration` of ``model`` from distances and reconstruction errors of
    windows it should accept, measured by models that had not seen them.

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

    Returns
    -------
    Calibration
    """
    d = np.asarray(distances, dtype=np.float64).ravel()
    e = np.asarray(errors, dtype=np.float64).ravel()
    if len(d) != len(e) or len(d) < 10 or not (np.isfinite(d).all() and np.isfinite(e).all()):
        raise ValueError(f"distances ({len(d)}) and errors ({len(e)}) should be as many "
                         "finite values, at least 10")
    _check_quantile_slack(quantile, slack)
    return Calibration(float(slack * np.quantile(d, quantile)),
                       float(slack * np.quantile(e, quantile)), float(quantile), float(slack),
                       int(len(d)), model_key(model))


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
    margin_threshold : float, default 0.2
        Frames with a smaller scene margin are rejected.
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

    def __init__(self, model, *, calibration=None, margin_threshold=0.2, k=3, n=5,
                 deadman_s=0.5, stop_after=1, idle_gestures=("none",)):
        for name, v in (("k", k), ("n", n)):
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name}={v!r} should be a positive integer")
        if not (k <= n and 2 * k > n):
            raise ValueError(f"k={k}, n={n}: need k <= n and 2k > n (k of n frames must agree, "
                             "and only one scene can have k votes)")
        if not (isinstance(margin_threshold, (int, float)) and margin_threshold >= 0):
            raise ValueError(f"margin_threshold={margin_threshold!r} should be >= 0")
        if not (isinstance(deadman_s, (int, float)) and deadman_s > 0):
            raise ValueError(f"deadman_s={deadman_s!r} should be a positive number of seconds")
        if not hasattr(model, "gesture_classes_"):
            raise ValueError("the live loop needs a fitted HandCameraClassifier (gesture, "
                             f"object and stability channels); got {type(model).__name__}")
        self.model = model
        self.calibration = calibration
        self.margin_threshold = float(margin_threshold)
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
        self.model, self.calibration = model, calibration
        self.channel_names = list(model.channel_names_)
        self.reset()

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
        r, dist, err = self.model.assess(X)  # the descriptor once per frame
        kind, label, stab = str(r.kind[0]), str(r.label[0]), str(r.stability[0])
        margin = float(r.margin[0])
        dist, err = float(dist[0]), float(err[0])
        reason = ""
        cal = self.calibration
        if margin < self.margin_threshold:
            reason = f"low margin {margin:.3f} < {self.margin_threshold:g}"
        elif cal is not None and dist > cal.distance_threshold:
            reason = (f"far from the training data: distance {dist:.2f} > "
                      f"{cal.distance_threshold:.2f}")
        elif cal is not None and err > cal.error_threshold:
            reason = (f"unlike the training data: reconstruction error {err:.2f} > "
                      f"{cal.error_threshold:.2f}")
        d = Decision(index=-1, t_ns=int(t_ns), kind=kind, label=label, stability=stab,
                     margin=margin, distance=dist, error=err, recognised=not reason,
                     reason=reason,
                     channels=r.channels[0].astype(np.float64))
        self._update(d)
        return d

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
