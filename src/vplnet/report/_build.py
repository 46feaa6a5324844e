"""Everything a report shows, computed once: cross-validated predictions of the VPL and the
baselines, their scores, a model fitted on the whole set, and the pictures as PNG bytes."""

from __future__ import annotations

import datetime as _dt
import io
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
from sklearn.base import BaseEstimator, clone

__all__ = ["Report", "ReportFigure", "ReportRow", "build_report", "read_sweep"]

# protocols a report can run: every window predicted exactly once, or (view) every test
# window once by the model trained on the other poses
REPORT_PROTOCOLS = ("loo", "stratified", "group", "view")
_PLAIN_PCA = "plain PCA (VPL N_VQ=1)"
# components per cell drawn for a model with a descriptor (its pictures need wider panels;
# the recommended preset has 32 per cell)
_MAX_PICTURED_PCS = 8
_SWEEP_COLUMNS = ("model", "n_vq", "n_pca", "n_llm", "scene", "stability")


@dataclass(frozen=True)
class ReportRow:
    """One classifier of the report's table.

    Attributes
    ----------
    label : str
        ``"VPL"``, ``"plain PCA (VPL N_VQ=1)"`` or a baseline's name.
    config : str
        ``"N_VQ=12 N_PCA=8 N_LLM=20"`` for a VPL, else ``""``.
    features : str
        The descriptor it runs on, as ``--features`` names it (``"raw"``, ``"hog"``, ...).
    scores : vplnet.evaluation.TaskReport
        Its cross-validated scores.
    paper : vplnet.evaluation.PaperResult or None
        The paper's figures for this configuration (VPL 12/8/20 and plain PCA).
    seconds : float
        Wall time of its cross-validation.
    """

    label: str
    config: str
    scores: Any
    paper: Any
    seconds: float
    features: str = "raw"


@dataclass(frozen=True)
class ReportFigure:
    """One picture: a file name, a title, a caption and the PNG bytes."""

    name: str
    title: str
    caption: str
    png: bytes


@dataclass
class Report:
    """What :func:`write_report` writes.

    Attributes
    ----------
    title, dataset, summary : str
        Heading, where the data came from, and what the set holds.
    protocol : str
        ``"loo"``, ``"stratified"``, ``"group"`` or ``"view"``.
    n_splits : int or None
        Folds (None for leave-one-out and view).
    rows : list of ReportRow
        The VPL first, then plain PCA and the other baselines; scored on the test windows.
    y_true, y_pred : ndarray of shape (n_test, 3)
        The target table of the test windows and the VPL's prediction of them: every
        window of the set (n_test = n_samples) except with ``"view"``, where the test
        windows are those of `test_index`.
    margins : ndarray of shape (n_test,)
        The VPL's scene margin of every prediction.
    codebook : list of dict
        Per cell of the model of the pictures (fitted on the whole set; with ``"view"``,
        on the training windows, the model tested): ``cell``, ``won``, ``frequency``,
        ``majority``, ``share`` (of the test windows with ``"view"``, else of the whole
        set), ``n_components``, ``explained`` (fraction of the variance of the cell's
        training windows in its components).
    sweep : list of dict or None
        Rows of the sweep results file (``label, model, n_vq, n_pca, n_llm, scene,
        stability``), if one was given.
    figures : list of ReportFigure
    notes : list of str
        Remarks shown at the end (e.g. a Fig. 8 plot that could not be drawn).
    meta : dict
        vplnet version, creation time (UTC), parameters, ``configuration`` (one line
        naming the VPL's features and parameters), wall time.
    every : int or None
        ``"view"``: every `every`-th pose of each class was a training view; else None.
    test_index : ndarray of int or None
        ``"view"``: the rows of the set that `y_true` holds (the test windows); else None
        (every row, in order).
    n_samples : int or None
        Windows in the set (None: ``len(y_true)``).
    """

    title: str
    dataset: str
    summary: str
    protocol: str
    n_splits: int | None
    rows: list
    y_true: np.ndarray
    y_pred: np.ndarray
    margins: np.ndarray
    codebook: list
    sweep: list | None
    figures: list
    notes: list = field(default_factory=list)
    meta: dict = field(default_factory=dict)
    every: int | None = None
    test_index: np.ndarray | None = None
    n_samples: int | None = None

    @property
    def vpl(self):
        """The VPL's :class:`~vplnet.evaluation.TaskReport` (the first row's)."""
        return self.rows[0].scores


class _WithMargin(BaseEstimator):
    """An estimator of the target table whose ``predict`` appends the scene margin as a
    fourth column, so that one cross-validation gives the prediction and the margin."""

    def __init__(self, estimator):
        self.estimator = estimator

    def fit(self, X, y):
        self.estimator_ = clone(self.estimator).fit(X, y)
        return self

    def predict(self, X):
        r = self.estimator_.recognise(X)
        out = np.empty((len(X), 4), dtype=object)
        out[:, :3] = r.table()
        out[:, 3] = r.margin.astype(float)
        return out


def _ordinal(k):
    """``"2nd"``, ``"3rd"``, ``"4th"``, ``"11th"``, ``"21st"``, ..."""
    k = int(k)
    suffix = "th" if 10 <= k % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(k % 10, "th")
    return f"{k}{suffix}"


def _config(est):
    p = est.get_params(deep=False) if hasattr(est, "get_params") else {}
    if all(k in p for k in ("n_vq", "n_pca", "n_llm")):
        return f"N_VQ={p['n_vq']} N_PCA={p['n_pca']} N_LLM={p['n_llm']}"
    return ""


def _features_of(est):
    """The descriptor an estimator runs on, as ``--features`` names it: a VPL's
    ``descriptor``, or the first step of a baseline's pipeline; ``"raw"`` for none."""
    from vplnet.features import WindowDescriptor, describe_descriptor

    p = est.get_params(deep=False) if hasattr(est, "get_params") else {}
    if "descriptor" in p:
        return describe_descriptor(p["descriptor"])
    inner = p.get("scene_estimator", est)
    steps = getattr(inner, "steps", None)
    first = steps[0][1] if steps else inner
    return describe_descriptor(first) if isinstance(first, WindowDescriptor) else "raw"


def _configuration(est, n_features):
    """One line naming the VPL's features (``n_features`` numbers per window) and
    parameters, for the report's head."""
    p = est.get_params(deep=False)
    d = p.get("descriptor")
    features = _features_of(est)
    if features == "raw":
        features += f" (the window's {n_features} grey values)"
    else:
        features += f" ({type(d).__name__}: {n_features} numbers per window)"
    return (f"{type(est).__name__}: features {features}, N_VQ={p['n_vq']}, "
            f"N_PCA={p['n_pca']}, N_LLM={p['n_llm']}, {p['llm_mode']} LLM, cells by "
            f"{p['cell_assignment']}")


def _paper_of(est):
    """The paper's figures for this configuration: its N_VQ, N_PCA and N_LLM on raw
    windows (the paper had no descriptor), else None."""
    from vplnet.evaluation import PAPER_RESULTS

    p = est.get_params(deep=False) if hasattr(est, "get_params") else {}
    if _features_of(est) != "raw":
        return None
    for r in PAPER_RESULTS:
        if all(p.get(k) == v for k, v in r.params.items()):
            return r
    return None


def read_sweep(path):
    """The rows of a sweep results file, as dicts.

    Parameters
    ----------
    path : str or path-like
        A file written by ``vplnet sweep`` (:class:`vplnet.evaluation.SweepResult`, CSV or
        JSON), or any CSV with the columns ``model, n_vq, n_pca, n_llm, scene,
        stability`` (rates in [0, 1]; empty ``n_*`` cells for a baseline).

    Returns
    -------
    rows : list of dict
        Keys ``label, model, n_vq, n_pca, n_llm, scene, stability`` (None / NaN where a
        file leaves them out).
    result : SweepResult or None
        The parsed result where the sweep module read the file.

    Raises
    ------
    ValueError
        A missing or unreadable file, missing columns, or a bad value, naming the file,
        the line and the column.
    """
    import csv

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"sweep results file {path} does not exist or is not a file")
    SweepResult = _sweep_result_type()
    first_error = None
    if SweepResult is not None:
        try:
            result = SweepResult.from_file(path)
        except ValueError as exc:  # not its format: try the plain CSV below
            first_error = exc
        else:
            return [{"label": r.label, "model": r.model, "n_vq": r.n_vq, "n_pca": r.n_pca,
                     "n_llm": r.n_llm, "scene": r.scene, "stability": r.stability}
                    for r in result.rows], result
    if path.suffix.lower() == ".json":
        raise ValueError(str(first_error) if first_error else
                         f"{path}: reading JSON sweep files needs vplnet.evaluation's "
                         "sweep module; give a CSV with columns " + ", ".join(_SWEEP_COLUMNS))
    from vplnet._files import FileRefused, read_bounded

    try:  # a regular file of bounded size, as every reader (never a FIFO or a device)
        text = read_bounded(path, max_bytes=256 * 2**20,
                            expected="a sweep results file").decode("utf-8")
    except FileRefused as exc:
        raise ValueError(f"sweep results {path} {exc.reason}") from None
    except UnicodeDecodeError:
        raise ValueError(f"{path} is not a sweep results file (not UTF-8 text)") from None
    reader = csv.DictReader(io.StringIO(text, newline=""))
    if first_error is not None and {"params", "data_checksum"} <= set(reader.fieldnames or ()):
        raise first_error  # a damaged file of vplnet sweep: its own message says where
    missing = [c for c in _SWEEP_COLUMNS if c not in (reader.fieldnames or ())]
    if missing:
        raise ValueError(f"{path} is not a sweep results file of vplnet sweep, nor a CSV "
                         f"with the columns {', '.join(_SWEEP_COLUMNS)} (it lacks "
                         f"{', '.join(missing)})")
    rows = []
    for line, d in enumerate(reader, start=2):
        row = {"label": (d.get("label") or d["model"]).strip(), "model": d["model"].strip()}
        for k in ("n_vq", "n_pca", "n_llm"):
            v = (d[k] or "").strip()
            try:
                row[k] = None if v == "" else int(v)
            except ValueError:
                raise ValueError(f"{path}, line {line}, column {k}: {v!r} is not an "
                                 "integer") from None
        for k in ("scene", "stability"):
            v = (d[k] or "").strip()
            try:
                row[k] = float("nan") if v == "" else float(v)
            except ValueError:
                raise ValueError(f"{path}, line {line}, column {k}: {v!r} is not a "
                                 "number") from None
            if not (math.isnan(row[k]) or 0.0 <= row[k] <= 1.0):
                raise ValueError(f"{path}, line {line}, column {k}: {row[k]} is not a rate "
                                 "in [0, 1]")
        rows.append(row)
    if not rows:
        raise ValueError(f"{path}: the sweep results file has no rows")
    return rows, None


def _sweep_result_type():
    try:
        from vplnet.evaluation import SweepResult
    except ImportError:
        try:
            from vplnet.evaluation._sweep import SweepResult
        except ImportError:
            return None
    return SweepResult


def _sweep_figures(result, rows, source):
    """The Fig. 8 pictures (scene, then stability) through ``vplnet.plots.SweepDisplay``:
    ``[(metric, display), ...]`` and the notes on what could not be drawn."""
    try:
        from vplnet.plots import SweepDisplay
    except ImportError:
        return [], ["the Fig. 8 curves need vplnet.plots.SweepDisplay, which this vplnet "
                    "does not have; the sweep is shown as a table"]
    out, notes = [], []
    for metric in ("scene", "stability"):
        try:
            if result is not None:
                disp = SweepDisplay.from_results(result, metric=metric)
            else:  # a plain CSV: one curve per (N_PCA, N_LLM) of the VPL rows
                vpl = [r for r in rows if r["model"] == "VPL" and r["n_vq"] is not None
                       and not math.isnan(r[metric])]
                if not vpl:
                    raise ValueError(f"no VPL row with a {metric} rate")
                keys = sorted({(r["n_pca"], r["n_llm"]) for r in vpl}, key=str)
                one_llm = len({k[1] for k in keys}) == 1
                curves = {}
                for k in keys:
                    pts = sorted((r for r in vpl if (r["n_pca"], r["n_llm"]) == k),
                                 key=lambda r: r["n_vq"])
                    label = f"N_PCA={k[0]}" + ("" if one_llm else f", N_LLM={k[1]}")
                    curves[label] = ([r["n_vq"] for r in pts], [r[metric] for r in pts])
                base = {r["label"]: r[metric] for r in rows
                        if r["model"] != "VPL" and not math.isnan(r[metric])}
                what = "Fig. 8" if metric == "scene" else "stability rate"
                disp = SweepDisplay(curves, base, metric=metric,
                                    title=f"{what}: {Path(source).name}").plot()
        except ValueError as exc:
            notes.append(f"sweep {source}: no {metric} curves ({exc})")
            continue
        out.append((metric, disp))
    return out, notes


def _png(fig, dpi):
    """The figure as PNG bytes, reduced to a 256-colour palette (a third of the size for
    the noisy component images; the colour maps lose nothing visible); closes `fig`."""
    from PIL import Image

    from vplnet.plots._common import pyplot

    buf = io.BytesIO()
    try:
        fig.savefig(buf, format="png", dpi=dpi)
    finally:
        pyplot().close(fig)
    buf.seek(0)
    with Image.open(buf) as im:
        small = im.convert("RGB").quantize(256)
    out = io.BytesIO()
    small.save(out, format="PNG", optimize=True)
    return out.getvalue()


def build_report(X, Y, *, image_shape=None, estimator=None, protocol="loo", n_splits=5,
                 groups=None, poses=None, every=4, random_state=0, baselines=True,
                 sweep=None, n_jobs=None,
                 dataset="", title="vplnet report", max_errors=24, dpi=90,
                 callback: Callable[[str], None] | None = None) -> Report:
    """Cross-validate the VPL and the baselines on a set and draw the pictures.

    Parameters
    ----------
    X : array-like of shape (n_samples, n_features)
        The windows (e.g. ``ImageSet.windows(Window())``).
    Y : table
        The target table (gesture, object, stability).
    image_shape : (int, int), optional
        (height, width) of a window; default (59, 81) for 4779 pixels.
    estimator : HandCameraClassifier, optional
        The VPL to report on (unfitted); default ``HandCameraClassifier(12, 8, 20,
        random_state=random_state)``.
    protocol : {"loo", "stratified", "group", "view"}, default="loo"
        How the cross-validated predictions are made (see
        :func:`vplnet.evaluation.cross_validate_predict`).  ``"view"`` trains on every
        `every`-th pose of each class and tests on the others: every table and picture is
        then of the test windows only, and the codebook pictures show the model trained
        on the training windows (the one tested), not one fitted on the whole set.
    n_splits : int, default=5
        Folds of ``"stratified"`` and ``"group"``.
    groups : array-like of shape (n_samples,), optional
        Needed for ``"group"``.
    poses : array-like of int of shape (n_samples,), optional
        Pose index of every window within its class (e.g.
        :meth:`vplnet.data.ImageSet.pose_indices`); needed for ``"view"``.
    every : int, default=4
        ``"view"``: the training views are the poses ``0, every, 2 * every, ...``.
    random_state : int or None, default=0
        Seed of the default estimator, the baselines and the stratified shuffle.
    baselines : bool, default=True
        Also cross-validate the baselines of :func:`vplnet.evaluation.baselines` (plain
        PCA, eigenspace 1-NN, raw-pixel 1-NN, PCA + SVM).  False keeps only plain PCA
        (VPL with N_VQ = 1), the paper's second row.
    sweep : str or path-like, optional
        A sweep results file (see :func:`read_sweep`): shown as a table and, where
        ``vplnet.plots.SweepDisplay`` exists, as the Fig. 8 curves.
    n_jobs : int or None, default=None
        Folds fitted in parallel.
    dataset, title : str
        Where the data came from, and the heading.
    max_errors : int, default=24
        Misrecognised windows shown.
    dpi : int, default=90
        Resolution of the PNG pictures.
    callback : callable, optional
        Called with a line of progress before each step.

    Returns
    -------
    Report

    Raises
    ------
    ValueError
        Bad arguments or data (an unknown protocol, a stratified protocol with a class of
        fewer than `n_splits` windows, a bad sweep file, ...), with the reason.
    """
    from vplnet.nets import HandCameraClassifier
    from vplnet._version import __version__
    from vplnet.evaluation import baselines as make_baselines
    from vplnet.evaluation import cross_validate_predict, task_report
    from vplnet.evaluation._splits import _table
    from vplnet.plots import (
        CodebookDisplay,
        CodebookUseDisplay,
        ErrorExamplesDisplay,
        LocalComponentsDisplay,
        TaskConfusionDisplay,
    )
    from vplnet.plots._common import FeaturePicture, resolve_shape

    say = callback or (lambda line: None)
    t_start = time.perf_counter()
    if protocol not in REPORT_PROTOCOLS:
        raise ValueError(f"protocol={protocol!r} is not one a report can run; expected one of "
                         f"{list(REPORT_PROTOCOLS)}.")
    X = np.asarray(X)
    Y = _table(Y)
    if X.ndim != 2 or len(X) != len(Y):
        raise ValueError(f"X has shape {X.shape} and Y {len(Y)} rows; expected (n_samples, "
                         "n_features) windows and one target row per window.")
    shape = resolve_shape(X.shape[1], image_shape)
    sweep_rows = sweep_result = None
    if sweep is not None:  # read it first: a bad file should fail before the long part
        sweep_rows, sweep_result = read_sweep(sweep)
    if estimator is None:
        estimator = HandCameraClassifier(12, 8, 20, random_state=random_state)
    if not hasattr(estimator, "recognise"):
        raise ValueError(f"estimator is a {type(estimator).__name__}; expected a "
                         "HandCameraClassifier (the report needs recognise() margins).")
    view = protocol == "view"
    cv = {"protocol": protocol, "n_splits": n_splits, "groups": groups,
          "random_state": random_state if protocol == "stratified" else None,
          "n_jobs": n_jobs}
    if view:
        cv.update(poses=poses, every=every)
    p = estimator.get_params(deep=False)
    # the baselines on the VPL's own features; plain PCA is the VPL with one cell
    others = make_baselines(random_state, vpl=estimator)
    if not baselines:
        others = {_PLAIN_PCA: others[_PLAIN_PCA]}

    rows = []
    say(f"cross-validating VPL ({_config(estimator)}) ...")
    t0 = time.perf_counter()
    out = cross_validate_predict(_WithMargin(estimator), X, Y, **cv)
    test = train = None
    if view:  # the predictions of the test windows, and their rows
        out, test = out
        train = np.setdiff1d(np.arange(len(Y)), test)
    Yt, Xt = (Y, X) if test is None else (Y[test], X[test])
    y_pred, margins = out[:, :3], out[:, 3].astype(float)
    rows.append(ReportRow("VPL", _config(estimator), task_report(Yt, y_pred),
                          _paper_of(estimator), time.perf_counter() - t0,
                          _features_of(estimator)))
    for label, est in others.items():
        say(f"cross-validating {label} ...")
        t0 = time.perf_counter()
        pred = cross_validate_predict(est, X, Y, **cv)
        if view:
            pred = pred[0]
        rows.append(ReportRow(label, _config(est), task_report(Yt, pred), _paper_of(est),
                              time.perf_counter() - t0, _features_of(est)))

    if view:  # the model tested: trained on the training views only
        say(f"fitting the VPL on the {len(train)} training windows for the codebook "
            "pictures ...")
        Xfit, Yfit = X[train], Y[train]
    else:
        say("fitting the VPL on the whole set for the codebook pictures ...")
        Xfit, Yfit = X, Y
    model = clone(estimator).fit(Xfit, Yfit)
    # the space of the VQ and the PCA nets: the descriptor's features (the windows
    # themselves without one), where the variance shares are measured
    F = model.describe(Xfit)
    cells = model._cells_features(F)[0]
    Ff = np.asarray(F, dtype=np.float64)
    # the windows counted (won, majority, use): the test windows with view
    codebook_d = CodebookDisplay.from_estimator(model, Xt, Yt, image_shape=shape)
    picture = FeaturePicture(model, shape)
    codebook = []
    for c in range(model.n_cells_):
        pca = model.pca_nets_[c]
        Fc = Ff[cells == c]
        total = float(Fc.var(axis=0, ddof=1).sum()) if len(Fc) > 1 else 0.0
        kept = float(np.sum(pca.explained_variance_)) if pca is not None else 0.0
        codebook.append({"cell": c, "won": int(codebook_d.counts[c]),
                         "frequency": float(codebook_d.counts[c]) / len(Xt),
                         "majority": codebook_d.majority[c],
                         "share": float(codebook_d.majority_share[c]),
                         "n_components": 0 if pca is None else int(pca.n_components_),
                         "explained": kept / total if total > 0 else float("nan")})

    say("drawing the pictures ...")
    fitted_on = "the training windows" if view else "the whole set"
    counted = f"the {len(Yt)} test windows" if view else "the windows"
    figures = [ReportFigure(
        "confusion.png", "Confusion matrices (VPL, cross-validated"
        + (f", the {len(Yt)} test windows)" if view else ")"),
        "Scene: all gesture and object classes, so gesture <-> object confusions show off "
        "the diagonal blocks; gestures and objects: the windows recognised within their "
        "domain; stability: object windows recognised as an object.",
        _png(TaskConfusionDisplay.from_predictions(Yt, y_pred).figure_, dpi))]
    won = (f"with the windows it wins and its majority class"
           f"{' (of the test windows)' if view else ''}")
    n_out = Ff.shape[1]
    if picture.in_pixels:
        book_caption = (f"One {shape[1]} x {shape[0]} grey image per cell (one grey scale "
                        f"for all), {won}.")
        pcs_caption = ("Per cell: its mean, then its principal components (red positive, "
                       "blue negative), each captioned with the share of the variance of "
                       "the cell's training windows it explains.")
    elif picture.unpictured is None:
        drawn = (f" The pictures: {picture.text}." if picture.text else "")
        book_caption = (
            f"The reference vectors live in the {picture.space} space ({n_out} numbers per "
            f"window), not in pixels: each is drawn as {picture.space} pictures it (one "
            f"grey scale for all), {won}; under each, the mean of the windows it wins, in "
            f"pixels: what the cell looks like.{drawn}")
        pcs_caption = (
            f"Per cell: the mean of its training windows in pixels, then its mean and its "
            f"principal components in the {picture.space} space, drawn as {picture.space} "
            "pictures them (components: red where one raises a value, blue where it lowers "
            "it, each scaled to its largest |value|), each captioned with the share of the "
            f"variance of the cell's training feature vectors ({picture.space}) it "
            f"explains.{drawn}")
    else:
        book_caption = (
            f"The reference vectors live in the {picture.space} space ({n_out} numbers per "
            f"window) and are not drawn: {picture.unpictured}. Shown instead: the mean of "
            f"the windows each cell wins, in pixels, {won}.")
        pcs_caption = (
            f"The cells' means and principal components live in the {picture.space} space "
            f"and are not drawn: {picture.unpictured}. Shown instead: the mean of each "
            "cell's training windows, in pixels; the variance in the PCs is in the table "
            "below.")
    figures.append(ReportFigure(
        "codebook.png", f"Reference vectors of the VQ (VPL fitted on {fitted_on}"
        + ("" if picture.in_pixels else f"; {picture.space} space") + ")",
        book_caption, _png(codebook_d.figure_, dpi)))
    figures.append(ReportFigure(
        "codebook_use.png", "Codebook use: win frequency per cell"
        + (" (test windows)" if view else ""),
        f"Fraction of {counted} each cell wins, stacked by class; AEV aims at the uniform "
        "1/N (dashed).",
        _png(CodebookUseDisplay.from_estimator(model, Xt, Yt).figure_, dpi)))
    n_pcs = max((pca.n_components_ for pca in model.pca_nets_ if pca is not None), default=0)
    shown = n_pcs if picture.in_pixels else min(n_pcs, _MAX_PICTURED_PCS)
    if shown < n_pcs:
        pcs_caption += (f" The first {shown} of up to {n_pcs} components per cell are drawn; "
                        "the table below counts them all.")
    figures.append(ReportFigure(
        "local_components.png", "Local principal components of every cell"
        + ("" if picture.in_pixels else f" ({picture.space} space)"), pcs_caption,
        _png(LocalComponentsDisplay.from_estimator(
            model, Xfit, image_shape=shape, n_components=shown or None).figure_,
            min(dpi, 72))))
    errors = ErrorExamplesDisplay.from_predictions(Xt, Yt, y_pred, margin=margins,
                                                   image_shape=shape, max_examples=max_errors)
    if view:  # caption each window with its row in the set, not among the test windows
        from vplnet.plots._common import pyplot

        pyplot().close(errors.figure_)
        errors = type(errors)(errors.windows, errors.image_shape, test[errors.indices],
                              errors.true_labels, errors.pred_labels, errors.margins,
                              shown=test[errors.shown_]).plot()
    caption = (f"{len(errors.indices)} misrecognised {'test ' if view else ''}windows (scene "
               f"wrong, or an object's stability wrong), {len(errors.shown_)} shown: row"
               f"{' of the set' if view else ''}, true -> predicted, and the margin m (best "
               "minus second-best scene channel).")
    notes = []
    values, counts = np.unique(margins, return_counts=True)
    if len(values) and counts.max() >= 0.5 * len(margins):
        # one value for most windows: the LLM nodes have degenerated to constant outputs
        v, k = values[np.argmax(counts)], int(counts.max())
        flat = f"{k} of {len(margins)} {'test' if view else 'cross-validated'} margins " \
            f"are exactly {v:.2f}"
        one = sum(len(m.centers_) == n for m, n in zip(model.llm_nets_, model.cell_sizes_))
        if one >= 0.5 * model.n_cells_:
            flat += (f": with N_LLM = {p['n_llm']} and {int(np.median(model.cell_sizes_))} "
                     f"windows in a median cell, in {one} of {model.n_cells_} cells every "
                     "LLM node holds one training window and outputs its one-hot target, "
                     "so the margin carries little confidence here")
        caption += f" {flat}."
        notes.append(flat + ".")
    figures.append(ReportFigure("errors.png", "Examples of errors (VPL, cross-validated)",
                                caption, _png(errors.figure_, dpi)))
    if sweep_rows is not None:
        drawn, sweep_notes = _sweep_figures(sweep_result, sweep_rows, sweep)
        notes += sweep_notes
        for metric, disp in drawn:
            if metric == "scene":
                title = "Gesture + object rate against N_VQ (the paper's Fig. 8)"
            else:
                title = "Stability rate against N_VQ"
            figures.append(ReportFigure(
                f"sweep_{metric}.png", title,
                f"From {sweep}: one curve per N_PCA, the baselines as horizontal lines, the "
                "best VPL configuration starred.", _png(disp.figure_, dpi)))

    g, o, s = (Y[:, k] != "" for k in range(3))
    summary = (f"{len(Y)} windows of {shape[1]} x {shape[0]} pixels: {int(g.sum())} gestures "
               f"({len(set(Y[g, 0]))} classes), {int(o.sum())} objects "
               f"({len(set(Y[o, 1]))} classes), "
               + (f"{len(set(Y[s, 2]))} stability classes" if s.any()
                  else "no stability labels"))
    if view:
        summary += (f"; tested on {len(test)} windows, trained on the {len(train)} of every "
                    f"{_ordinal(every)} pose of each class")
    meta = {"vplnet": __version__,
            "created": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
            "params": {k: v for k, v in p.items()},
            "configuration": _configuration(estimator, Ff.shape[1]),
            "random_state": random_state,
            "seconds": time.perf_counter() - t_start}
    return Report(title=title, dataset=str(dataset), summary=summary, protocol=protocol,
                  n_splits=None if protocol in ("loo", "view") else int(n_splits), rows=rows,
                  y_true=Yt, y_pred=y_pred, margins=margins, codebook=codebook,
                  sweep=sweep_rows, figures=figures, notes=notes, meta=meta,
                  every=int(every) if view else None, test_index=test, n_samples=len(Y))
