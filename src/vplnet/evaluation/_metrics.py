"""Metrics of the three-task table: the paper's two figures and where the errors fall."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from sklearn.metrics import confusion_matrix, recall_score

from vplnet.nets._tasks import (
    STABILITY_ORDER,
    parse_targets,
    scene_accuracy,
    scene_labels,
    scenes,
    stability_accuracy,
)

__all__ = ["TaskReport", "scene_labels", "task_report"]


def _stability_order(values):
    present = set(values)
    if present <= set(STABILITY_ORDER):
        return [s for s in STABILITY_ORDER if s in present]
    return sorted(present)


@dataclass(frozen=True)
class TaskReport:
    """Scores of one set of predictions of the three-task table.

    Attributes
    ----------
    scene : float
        Gesture + object accuracy over all windows (the paper's first figure).
    stability : float
        Stability accuracy on the object windows recognised as an object (the second
        figure); NaN where there are none.
    gesture, object : float
        Scene accuracy on the gesture windows alone and on the object windows alone
        (NaN where there are none).
    n_gestures, n_objects, n_stability : int
        Gesture windows, object windows, and object windows on which stability was scored.
    recall : dict of str to float
        Recall of every class: ``"gesture:<g>"``, ``"object:<o>"`` (scene recall) and
        ``"stability:<s>"`` (on the detected objects); NaN for a class that occurs only
        in the predictions.
    scene_labels : tuple of str
        Row and column labels of `scene_confusion`: the gesture classes (sorted), then
        the object classes (sorted), of the true and predicted tables together.
    scene_confusion : ndarray of shape (n_scene, n_scene)
        ``scene_confusion[i, j]``: windows of scene ``i`` predicted as scene ``j``.
    stability_labels : tuple of str
        Labels of `stability_confusion` (stable, semi-stable, unstable where those are
        the labels; else sorted).
    stability_confusion : ndarray of shape (n_stability_classes, n_stability_classes)
        True against predicted stability on the detected object windows.
    gesture_errors, object_errors : int
        Misrecognised gesture windows and misrecognised object windows.
    gesture_as_object, object_as_gesture : int
        Gesture windows taken for an object, and object windows taken for a gesture:
        the errors across the two domains; the rest stay within a domain.
    """

    scene: float
    stability: float
    gesture: float
    object: float
    n_gestures: int
    n_objects: int
    n_stability: int
    recall: dict
    scene_labels: tuple
    scene_confusion: np.ndarray
    stability_labels: tuple
    stability_confusion: np.ndarray
    gesture_errors: int
    object_errors: int
    gesture_as_object: int
    object_as_gesture: int

    @property
    def scene_errors(self) -> int:
        """All misrecognised windows: ``gesture_errors + object_errors``."""
        return self.gesture_errors + self.object_errors

    @property
    def cross_domain_errors(self) -> int:
        """Gesture <-> object confusions: ``gesture_as_object + object_as_gesture``."""
        return self.gesture_as_object + self.object_as_gesture


def task_report(y_true, y_pred) -> TaskReport:
    """Score predictions of the three-task table, per task, per class and per error kind.

    Parameters
    ----------
    y_true, y_pred : tables
        True and predicted target tables (gesture, object, stability; ``""`` where a
        task does not apply), as accepted by :func:`vplnet.parse_targets`.

    Returns
    -------
    TaskReport

    Raises
    ------
    ValueError
        An invalid table (see :func:`vplnet.parse_targets`), tables of different
        lengths, or empty tables.

    Examples
    --------
    >>> from vplnet.evaluation import task_report
    >>> t = [["left", "", ""], ["right", "", ""], ["", "cube", "stable"]]
    >>> p = [["left", "", ""], ["", "cube", "stable"], ["", "cube", "unstable"]]
    >>> r = task_report(t, p)
    >>> r.scene, r.stability, r.gesture_errors, r.gesture_as_object
    (0.6666666666666666, 0.0, 1, 1)
    """
    tg, to, ts = parse_targets(y_true, name="y_true")
    pg, po, ps = parse_targets(y_pred, name="y_pred")
    if len(tg) != len(pg):
        raise ValueError(
            f"y_true has {len(tg)} rows but y_pred has {len(pg)}; they must match.")
    if len(tg) == 0:
        raise ValueError("y_true is empty; task_report needs at least one window.")
    t_scene, p_scene = scenes(tg, to), scenes(pg, po)
    gestures = sorted(set(tg[tg != ""]) | set(pg[pg != ""]))
    objects = sorted(set(to[to != ""]) | set(po[po != ""]))
    labels = [f"gesture:{g}" for g in gestures] + [f"object:{o}" for o in objects]
    scene_cm = confusion_matrix(t_scene, p_scene, labels=labels)
    recall = dict(zip(labels, recall_score(t_scene, p_scene, labels=labels, average=None,
                                           zero_division=np.nan).tolist()))

    detected = (to != "") & (po != "") & (ts != "")
    s_labels = _stability_order(np.concatenate([ts[detected], ps[detected]]))
    if detected.any():
        stab_cm = confusion_matrix(ts[detected], ps[detected], labels=s_labels)
        s_recall = recall_score(ts[detected], ps[detected], labels=s_labels, average=None,
                                zero_division=np.nan).tolist()
        recall.update({f"stability:{s}": r for s, r in zip(s_labels, s_recall)})
    else:
        stab_cm = np.zeros((0, 0), dtype=int)

    is_g, is_o = tg != "", to != ""
    wrong = t_scene != p_scene

    def rate(mask):
        return float(np.mean(~wrong[mask])) if mask.any() else float("nan")

    return TaskReport(
        scene=float(scene_accuracy(y_true, y_pred)),
        stability=float(stability_accuracy(y_true, y_pred)),
        gesture=rate(is_g),
        object=rate(is_o),
        n_gestures=int(is_g.sum()),
        n_objects=int(is_o.sum()),
        n_stability=int(detected.sum()),
        recall=recall,
        scene_labels=tuple(labels),
        scene_confusion=scene_cm,
        stability_labels=tuple(s_labels),
        stability_confusion=stab_cm,
        gesture_errors=int((wrong & is_g).sum()),
        object_errors=int((wrong & is_o).sum()),
        gesture_as_object=int((is_g & (po != "")).sum()),
        object_as_gesture=int((is_o & (pg != "")).sum()),
    )
