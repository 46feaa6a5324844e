"""The paper's experiment: its configurations and figures, leave-one-out for each, and its
results table (VPL against plain PCA)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Sequence

import numpy as np

from vplnet.evaluation._results import ResultRow
from vplnet.evaluation._runner import cross_validate_predict
from vplnet.features import describe_descriptor
from vplnet.nets import HandCameraClassifier

__all__ = [
    "PAPER_RESULTS",
    "PaperResult",
    "format_table",
    "paper_estimators",
    "paper_result_of",
    "paper_table",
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


#: What the paper's two configurations share beyond N_VQ, N_PCA and N_LLM: raw grey
#: windows, winner-take-all LLM nodes, each window in the cell of its best-match
#: reference vector, no shifted training windows.
_PAPER_SETTINGS = {"llm_mode": "wta", "cell_assignment": "nearest", "train_shifts": 0}


def paper_result_of(estimator) -> PaperResult | None:
    """The paper's figures for the configuration of ``estimator``, or None.

    A :class:`vplnet.HandCameraClassifier` (or an estimator with its parameters) on raw
    windows, with the N_VQ, N_PCA and N_LLM of one of :data:`PAPER_RESULTS` and the
    paper's winner-take-all LLM and nearest-reference-vector cells, gets that row's
    figures (the VPL of the ``paper`` preset: 91 % / 84 %; with N_VQ = 1: plain PCA, 86 %
    / 78 %); any other configuration, a baseline or a descriptor, None.

    Parameters
    ----------
    estimator : estimator object

    Returns
    -------
    PaperResult or None
    """
    get = getattr(estimator, "get_params", None)
    if get is None:
        return None
    p = get(deep=False)
    if "descriptor" not in p or describe_descriptor(p["descriptor"]) != "raw":
        return None
    if any(p.get(k, v) != v for k, v in _PAPER_SETTINGS.items()):
        return None
    for r in PAPER_RESULTS:
        if all(p.get(k) == v for k, v in r.params.items()):
            return r
    return None


def _check_targets(name, Y):
    Y = np.asarray(Y, dtype=object)
    if Y.ndim != 2 or Y.shape[1] != 3:
        raise ValueError(
            f"{name} has shape {Y.shape}; expected (n_samples, 3) with columns gesture, "
            "object, stability.")
    return Y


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
) -> list[ResultRow]:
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
    list of ResultRow
        One row per estimator, in order, each with its wall time (``protocol="loo"``).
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
        start = time.perf_counter()
        Y_pred = cross_validate_predict(estimator, X, Y, protocol="loo", n_jobs=n_jobs)
        seconds = time.perf_counter() - start
        rows.append(ResultRow.from_predictions(label, Y, Y_pred, estimator=estimator,
                                               protocol="loo", paper=paper,
                                               seconds=seconds))
    return rows


def _pct(value, digits=1):
    return "  n/a" if value is None or value != value else f"{100.0 * value:.{digits}f} %"


def format_table(rows: Sequence[ResultRow]) -> str:
    """The rows as a plain-text table in the paper's form, our rates beside the paper's.

    Parameters
    ----------
    rows : sequence of ResultRow

    Returns
    -------
    str
        The table, without a trailing newline.  The two "paper" columns are left out when
        no row has the paper's figures (:func:`paper_result_of`): a column of "-" only
        says nothing.
    """
    papers = any(r.paper for r in rows)
    head = ("classifier", "gesture+object", "paper", "stability", "paper",
            "gestures", "objects", "time")
    body = []
    for r in rows:
        label = f"{r.label} ({r.config})" if r.config else r.label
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
    if not papers:
        keep = [i for i, name in enumerate(head) if name != "paper"]
        head = tuple(head[i] for i in keep)
        body = [tuple(row[i] for i in keep) for row in body]
    widths = [max(len(row[i]) for row in (head, *body)) for i in range(len(head))]
    left = {0}

    def line(cells):
        return "  ".join(c.ljust(w) if i in left else c.rjust(w)
                         for i, (c, w) in enumerate(zip(cells, widths))).rstrip()

    out = [line(head), line(tuple("-" * w for w in widths))]
    out += [line(row) for row in body]
    return "\n".join(out)
