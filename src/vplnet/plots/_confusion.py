"""The confusion matrices of the three-task table: scene (gestures and objects together, so
gesture <-> object confusions show), gesture, object and stability."""

from __future__ import annotations

import numpy as np
from sklearn.metrics import ConfusionMatrixDisplay, confusion_matrix

from vplnet.evaluation import task_report
from vplnet.nets import parse_targets
from vplnet.plots._common import SaveMixin, plain, pyplot

__all__ = ["TaskConfusionDisplay"]

TASK_PANELS = ("scene", "gesture", "object", "stability")


class TaskConfusionDisplay(SaveMixin):
    """Four confusion matrices of one prediction of the target table.

    - ``"scene"``: every window, true against predicted scene over all gesture and object
      classes (:attr:`vplnet.evaluation.TaskReport.scene_confusion`); the off-diagonal
      blocks are the gesture <-> object confusions, split off by lines.
    - ``"gesture"``: gesture windows recognised as some gesture, true against predicted
      gesture (those taken for an object are counted in the title).
    - ``"object"``: object windows recognised as some object, likewise.
    - ``"stability"``: object windows recognised as an object, true against predicted
      stability (the paper's second figure is its trace over its sum).

    Each is drawn by :class:`sklearn.metrics.ConfusionMatrixDisplay`.

    Parameters
    ----------
    matrices : dict of str to ndarray of shape (k, k)
        Keys ``"scene"``, ``"gesture"``, ``"object"``, ``"stability"``; a task without
        windows has a (0, 0) matrix.
    labels : dict of str to sequence of str
        Row / column labels of each matrix.
    notes : dict of str to str, optional
        A line under each title (e.g. the windows left out of a task's matrix).

    Attributes
    ----------
    displays_ : dict of str to sklearn.metrics.ConfusionMatrixDisplay
        The non-empty matrices' displays.
    axes_ : dict of str to matplotlib Axes
    figure_ : matplotlib Figure

    Examples
    --------
    >>> from vplnet.plots import TaskConfusionDisplay
    >>> t = [["left", "", ""], ["right", "", ""], ["", "cube", "stable"]]
    >>> p = [["left", "", ""], ["", "cube", "stable"], ["", "cube", "unstable"]]
    >>> d = TaskConfusionDisplay.from_predictions(t, p)
    >>> d.matrices["scene"].tolist()
    [[1, 0, 0], [0, 0, 1], [0, 0, 1]]
    """

    def __init__(self, matrices, labels, notes=None):
        self.matrices = {k: np.asarray(v) for k, v in matrices.items()}
        self.labels = {k: list(v) for k, v in labels.items()}
        self.notes = dict(notes or {})

    @classmethod
    def from_predictions(cls, y_true, y_pred, *, ax=None, cmap="Blues"):
        """Draw the four matrices of true and predicted target tables.

        Parameters
        ----------
        y_true, y_pred : tables
            As accepted by :func:`vplnet.parse_targets` (gesture, object, stability).
        ax : dict of str to Axes, optional
            An Axes for each of ``"scene"``, ``"gesture"``, ``"object"``,
            ``"stability"``; default a new figure.
        cmap : str, default="Blues"

        Returns
        -------
        display : TaskConfusionDisplay
        """
        r = task_report(y_true, y_pred)
        tg, to, _ = parse_targets(y_true, name="y_true")
        pg, po, _ = parse_targets(y_pred, name="y_pred")
        matrices = {"scene": r.scene_confusion, "stability": r.stability_confusion}
        labels = {"scene": list(r.scene_labels), "stability": list(r.stability_labels)}
        notes = {"scene": f"{r.scene_errors} errors, {r.cross_domain_errors} across the "
                          "domains (off the diagonal blocks)",
                 "stability": f"on {r.n_stability} windows"}
        for task, t, p, other, n_cross in (("gesture", tg, pg, "an object", r.gesture_as_object),
                                           ("object", to, po, "a gesture", r.object_as_gesture)):
            classes = sorted(set(t[t != ""]) | set(p[p != ""]))
            keep = (t != "") & (p != "")
            matrices[task] = (confusion_matrix(t[keep], p[keep], labels=classes)
                              if keep.any() else np.zeros((0, 0), dtype=int))
            labels[task] = classes
            notes[task] = f"{n_cross} of {int((t != '').sum())} taken for {other} (not shown)"
        return cls(matrices, labels, notes).plot(ax=ax, cmap=cmap)

    @classmethod
    def from_estimator(cls, estimator, X, y, *, ax=None, cmap="Blues"):
        """Predict ``X`` with a fitted table classifier and draw the matrices against ``y``.

        Parameters
        ----------
        estimator : HandCameraClassifier or other fitted estimator of the target table
        X : array-like of shape (n_samples, n_features)
        y : table
        ax : dict of str to Axes, optional
        cmap : str, default="Blues"

        Returns
        -------
        display : TaskConfusionDisplay
        """
        return cls.from_predictions(y, estimator.predict(X), ax=ax, cmap=cmap)

    def plot(self, *, ax=None, cmap="Blues"):
        """Draw the matrices.

        Parameters
        ----------
        ax : dict of str to Axes, optional
        cmap : str, default="Blues"

        Returns
        -------
        self : TaskConfusionDisplay
        """
        plt = pyplot()
        if ax is None:
            # the scene matrix on top; the three task matrices below, each as wide as its
            # number of classes asks; constrained layout keeps the long tick labels inside
            k = {t: max(3, len(self.labels.get(t, ()))) for t in TASK_PANELS}
            cell = 0.42  # inches per matrix cell
            top = cell * k["scene"] + 2.6
            bottom = cell * max(k["gesture"], k["object"], k["stability"]) + 2.4
            width = max(top + 1.0, sum(cell * k[t] + 2.2 for t in TASK_PANELS[1:]))
            fig, axd = plt.subplot_mosaic(
                [["scene"] * 3, ["gesture", "object", "stability"]],
                width_ratios=[cell * k[t] + 2.2 for t in TASK_PANELS[1:]],
                height_ratios=[top, bottom], figsize=(width, top + bottom),
                layout="constrained")
        else:
            missing = [k for k in TASK_PANELS if k not in ax]
            if missing:
                raise ValueError(f"ax lacks Axes for {missing}; pass a dict with keys "
                                 f"{list(TASK_PANELS)} or ax=None.")
            axd = ax
            fig = axd["scene"].figure
        titles = {"scene": "Scene (gestures | objects)", "gesture": "Gestures",
                  "object": "Objects", "stability": "Stability (objects recognised)"}
        self.displays_ = {}
        for task in TASK_PANELS:
            a = axd[task]
            cm = self.matrices.get(task, np.zeros((0, 0), dtype=int))
            title = titles[task] + (f"\n{self.notes[task]}" if self.notes.get(task) else "")
            if cm.size == 0:
                a.text(0.5, 0.5, f"no {task} windows", ha="center", va="center",
                       transform=a.transAxes)
                a.set_xticks([])
                a.set_yticks([])
            else:
                d = ConfusionMatrixDisplay(cm, display_labels=[plain(v) for v in
                                                               self.labels[task]])
                d.plot(ax=a, cmap=cmap, colorbar=False, values_format="d",
                       xticks_rotation="vertical", text_kw={"fontsize": 7})
                a.tick_params(labelsize=7)
                self.displays_[task] = d
                if task == "scene":
                    n_g = sum(1 for s in self.labels["scene"] if str(s).startswith("gesture:"))
                    if 0 < n_g < len(cm):
                        for f in (a.axhline, a.axvline):
                            f(n_g - 0.5, color="crimson", lw=1.2)
            a.set_title(title, fontsize=9)
        self.axes_, self.figure_ = dict(axd), fig
        return self
