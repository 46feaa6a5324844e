"""The paper's results table: VPL against plain PCA, leave-one-out."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Sequence

import numpy as np

from vplnet.evaluation._protocols import leave_one_out_predict

__all__ = [
    "PAPER_RESULTS",
    "PaperResult",
    "TableRow",
    "format_table",
    "paper_estimators",
    "paper_table",
    "table_row",
]


@dataclass(frozen=True)
class PaperResult:
    """One configuration of the paper's experiment and the rates it reported.

    Attributes
    ----------
    label : str
        Row label.
    params : dict
        ``HandCameraClassifier`` parameters of the configuration.
    scene : float
        Reported gesture + object recognition rate (leave-one-out, 190 images).
    stability : float
        Reported stability rate, evaluated whenever an object was detected.
    """

    label: str
    params: dict[str, int]
    scene: float
    stability: float


#: Heidemann & Ritter (2003), section 4.2: leave-one-out on 130 gesture and 60 object images.
#: The paper gives N_PCA = 8 and N_LLM = 20 for its best VPL; for plain PCA (N_VQ = 1) it
#: names only N_VQ, and the same N_PCA and N_LLM are assumed here.
PAPER_RESULTS: tuple[PaperResult, ...] = (
    PaperResult("VPL", {"n_vq": 12, "n_pca": 8, "n_llm": 20}, scene=0.91, stability=0.84),
    PaperResult("plain PCA", {"n_vq": 1, "n_pca": 8, "n_llm": 20}, scene=0.86, stability=0.78),
)


@dataclass(frozen=True)
class TableRow:
    """Leave-one-out rates of one classifier, next to the paper's where it has them.

    Attributes
    ----------
    label : str
        Row label, e.g. ``"VPL"``.
    params : dict
        Parameters of the classifier (its ``get_params()`` where it has one).
    scene : float
        Gesture + object recognition rate over all windows (the paper's 91 %).
    stability : float
        Stability rate on the object windows that were recognised as an object (84 %);
        NaN where there were none.
    gesture : float
        Recognition rate on the gesture windows alone (NaN without gesture windows).
    object : float
        Recognition rate on the object windows alone (NaN without object windows).
    n_gestures, n_objects : int
        Number of gesture and object windows.
    gesture_errors, object_errors : int
        Misrecognised gesture and object windows ("errors mostly on gestures").
    n_stability : int
        Object windows on which stability was evaluated.
    paper : PaperResult or None
        The paper's figures for this configuration.
    seconds : float or None
        Wall time of the leave-one-out run.
    """

    label: str
    params: dict[str, Any]
    scene: float
    stability: float
    gesture: float
    object: float
    n_gestures: int
    n_objects: int
    gesture_errors: int
    object_errors: int
    n_stability: int
    paper: PaperResult | None = None
    seconds: float | None = field(default=None, compare=False)


def _check_targets(name, Y):
    Y = np.asarray(Y, dtype=object)
    if Y.ndim != 2 or Y.shape[1] != 3:
        raise ValueError(
            f"{name} has shape {Y.shape}; expected (n_samples, 3) with columns gesture, "
            "object, stability.")
    return Y


def table_row(label, Y, Y_pred, *, params=None, paper=None, seconds=None) -> TableRow:
    """Score one set of leave-one-out predictions the way the paper does.

    Parameters
    ----------
    label : str
        Row label.
    Y, Y_pred : array-like of shape (n_samples, 3)
        True and predicted targets (gesture, object, stability; ``""`` where not
        applicable), as returned by :func:`leave_one_out_predict`.
    params : dict, optional
        Classifier parameters to record with the row.
    paper : PaperResult, optional
        The paper's figures for this configuration.
    seconds : float, optional
        Wall time to record with the row.

    Returns
    -------
    TableRow
        Rates from :func:`vplnet.scene_accuracy` and :func:`vplnet.stability_accuracy`,
        overall and per domain.
    """
    from vplnet.nets import scene_accuracy, stability_accuracy

    Y = _check_targets("Y", Y)
    Y_pred = _check_targets("Y_pred", Y_pred)
    if Y.shape != Y_pred.shape:
        raise ValueError(f"Y has shape {Y.shape} but Y_pred has shape {Y_pred.shape}.")
    is_gesture = Y[:, 0] != ""
    is_object = ~is_gesture
    detected = is_object & (Y_pred[:, 1] != "")

    def rate(mask):
        return float(scene_accuracy(Y[mask], Y_pred[mask])) if mask.any() else float("nan")

    gesture, obj = rate(is_gesture), rate(is_object)
    n_g, n_o = int(is_gesture.sum()), int(is_object.sum())
    return TableRow(
        label=label,
        params=dict(params or {}),
        scene=float(scene_accuracy(Y, Y_pred)),
        stability=(float(stability_accuracy(Y, Y_pred)) if detected.any() else float("nan")),
        gesture=gesture,
        object=obj,
        n_gestures=n_g,
        n_objects=n_o,
        gesture_errors=int(round((1.0 - gesture) * n_g)) if n_g else 0,
        object_errors=int(round((1.0 - obj) * n_o)) if n_o else 0,
        n_stability=int(detected.sum()),
        paper=paper,
        seconds=seconds,
    )


def paper_estimators(*, random_state=0) -> list[tuple[PaperResult, Any]]:
    """The paper's two configurations as unfitted :class:`vplnet.HandCameraClassifier`.

    Parameters
    ----------
    random_state : int, RandomState or None, default=0
        Passed to each classifier.

    Returns
    -------
    list of (PaperResult, HandCameraClassifier)
        VPL (N_VQ = 12, N_PCA = 8, N_LLM = 20), then plain PCA (N_VQ = 1).
    """
    from vplnet.nets import HandCameraClassifier

    return [(r, HandCameraClassifier(**r.params, random_state=random_state))
            for r in PAPER_RESULTS]


def paper_table(
    X,
    Y,
    *,
    estimators: Iterable[tuple[PaperResult | str, Any]] | None = None,
    n_jobs=None,
    random_state=0,
    callback: Callable[[str, int], None] | None = None,
) -> list[TableRow]:
    """Run leave-one-out for each classifier and score it as in the paper's table.

    Parameters
    ----------
    X : array-like of shape (n_samples, n_features)
        Windows.
    Y : array-like of shape (n_samples, 3)
        Targets: gesture, object, stability (``""`` where not applicable).
    estimators : iterable of (PaperResult or str, estimator), optional
        Rows to compute; a str is a label without paper figures.  Default: the paper's two
        configurations, :func:`paper_estimators`.
    n_jobs : int or None, default=None
        Leave-one-out folds fitted in parallel; the rates do not depend on it.
    random_state : int, RandomState or None, default=0
        Seed of the default estimators (ignored when `estimators` is given).
    callback : callable, optional
        Called as ``callback(label, n_fits)`` before each leave-one-out run (progress).

    Returns
    -------
    list of TableRow
        One row per estimator, in order, each with its wall time.
    """
    Y = _check_targets("Y", Y)
    if estimators is None:
        estimators = paper_estimators(random_state=random_state)
    rows = []
    for key, estimator in estimators:
        paper = key if isinstance(key, PaperResult) else None
        label = paper.label if paper is not None else str(key)
        if callback is not None:
            callback(label, int(np.shape(X)[0]))
        params = estimator.get_params(deep=False) if hasattr(estimator, "get_params") else {}
        start = time.perf_counter()
        Y_pred = leave_one_out_predict(estimator, X, Y, n_jobs=n_jobs)
        seconds = time.perf_counter() - start
        rows.append(table_row(label, Y, Y_pred, params=params, paper=paper, seconds=seconds))
    return rows


def _pct(value, digits=1):
    return "  n/a" if value is None or value != value else f"{100.0 * value:.{digits}f} %"


def _config(params: dict[str, Any]) -> str:
    keys = [k for k in ("n_vq", "n_pca", "n_llm") if k in params]
    return " ".join(f"N_{k[2:].upper()}={params[k]}" for k in keys)


def format_table(rows: Sequence[TableRow]) -> str:
    """The rows as a plain-text table in the paper's form, our rates beside the paper's.

    Parameters
    ----------
    rows : sequence of TableRow

    Returns
    -------
    str
        The table, without a trailing newline.
    """
    head = ("classifier", "gesture+object", "paper", "stability", "paper",
            "gestures", "objects", "time")
    body = []
    for r in rows:
        label = f"{r.label} ({_config(r.params)})" if _config(r.params) else r.label
        body.append((
            label,
            _pct(r.scene),
            _pct(r.paper.scene, 0) if r.paper else "-",
            _pct(r.stability),
            _pct(r.paper.stability, 0) if r.paper else "-",
            f"{r.n_gestures - r.gesture_errors}/{r.n_gestures}",
            f"{r.n_objects - r.object_errors}/{r.n_objects}",
            f"{r.seconds:.1f} s" if r.seconds is not None else "-",
        ))
    widths = [max(len(row[i]) for row in (head, *body)) for i in range(len(head))]
    left = {0}

    def line(cells):
        return "  ".join(c.ljust(w) if i in left else c.rjust(w)
                         for i, (c, w) in enumerate(zip(cells, widths))).rstrip()

    out = [line(head), line(tuple("-" * w for w in widths))]
    out += [line(row) for row in body]
    return "\n".join(out)
