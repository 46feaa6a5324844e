"""Everything a report shows, computed once: cross-validated predictions of the VPL and the
baselines, their scores, a model fitted on the whole set, and the pictures as PNG bytes."""

from __future__ import annotations

import datetime as _dt
import io
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from PIL import Image
from sklearn.base import BaseEstimator, clone

from vplnet._version import __version__
from vplnet.evaluation import (
    PLAIN_PCA,
    PROTOCOLS,
    ResultRow,
    cross_validate_predict,
    paper_result_of,
    target_table,
)
from vplnet.evaluation import baselines as make_baselines
from vplnet.features import WindowDescriptor, describe_descriptor
from vplnet.nets import HandCameraClassifier
from vplnet.plots import (
    CodebookDisplay,
    CodebookUseDisplay,
    ErrorExamplesDisplay,
    LocalComponentsDisplay,
    TaskConfusionDisplay,
)
from vplnet.plots._common import FeaturePicture, pyplot, resolve_shape
from vplnet.report._frames import check_frames, frames_figure
from vplnet.report._sweep import read_sweep, sweep_figures

__all__ = ["Report", "ReportFigure", "build_report", "ordinal", "read_sweep"]

# components per cell drawn for a model with a descriptor (its pictures need wider panels;
# the recommended preset has 32 per cell)
_MAX_PICTURED_PCS = 8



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
    rows : list of vplnet.evaluation.ResultRow
        The VPL first, then plain PCA and the other baselines; scored on the test windows
        (each with its :class:`~vplnet.evaluation.TaskReport` as ``scores``, its
        ``features``, the ``paper``'s figures where it has them, and ``seconds``).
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
    sweep : list of vplnet.evaluation.ResultRow or None
        Rows of the sweep results file (:func:`read_sweep`), if one was given.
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



def ordinal(k):
    """``"2nd"``, ``"3rd"``, ``"4th"``, ``"11th"``, ``"21st"``, ..."""
    k = int(k)
    suffix = "th" if 10 <= k % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(k % 10, "th")
    return f"{k}{suffix}"



def _features_of(est):
    """The descriptor an estimator runs on, as ``--features`` names it: a VPL's
    ``descriptor``, or the first step of a baseline's pipeline; ``"raw"`` for none."""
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


def _png(fig, dpi):
    """The figure as PNG bytes, reduced to a 256-colour palette (a third of the size for
    the noisy component images; the colour maps lose nothing visible); closes `fig`."""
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
                 frames=None, window=None, frame_titles=None,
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
        A sweep results file (see :func:`read_sweep`): shown as a table and as the Fig. 8
        curves.
    n_jobs : int or None, default=None
        Folds fitted in parallel.
    dataset, title : str
        Where the data came from, and the heading.
    max_errors : int, default=24
        Misrecognised windows shown.
    dpi : int, default=90
        Resolution of the PNG pictures.
    frames : sequence of (image, (x0, y0, x1, y1)), optional
        Up to six source frames and the pixel box the window cuts from each (columns
        ``x0:x1``, rows ``y0:y1``; e.g. :meth:`vplnet.data.Window.crop_box`): drawn as the first
        picture, ``frames.png``, the box outlined on each frame and the window under it.
    window : vplnet.data.Window, optional
        The window that made `X` (needed with `frames`); named in ``meta["window"]``.
    frame_titles : sequence of str, optional
        A title per frame (e.g. its file name).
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
    say = callback or (lambda line: None)
    t_start = time.perf_counter()
    if protocol not in PROTOCOLS:
        raise ValueError(f"protocol={protocol!r} is not one a report can run; expected one of "
                         f"{list(PROTOCOLS)}.")
    X = np.asarray(X)
    Y = target_table(Y)
    if X.ndim != 2 or len(X) != len(Y):
        raise ValueError(f"X has shape {X.shape} and Y {len(Y)} rows; expected (n_samples, "
                         "n_features) windows and one target row per window.")
    shape = resolve_shape(X.shape[1], image_shape)
    frames = check_frames(frames or (), window)
    if frame_titles is not None and len(frame_titles) != len(frames):
        raise ValueError(f"frame_titles has {len(frame_titles)} titles for {len(frames)} "
                         "frames; expected one per frame")
    # read it first: a bad file should fail before the long part
    sweep_result = None if sweep is None else read_sweep(sweep)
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
    # the baselines on the VPL's own features; plain PCA is the VPL with one cell
    others = make_baselines(random_state, vpl=estimator)
    if not baselines:
        others = {PLAIN_PCA: others[PLAIN_PCA]}
    rows, y_pred, margins, test = _cross_validate(estimator, others, X, Y, cv, say)
    train = None if test is None else np.setdiff1d(np.arange(len(Y)), test)
    Yt, Xt = (Y, X) if test is None else (Y[test], X[test])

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
    F = np.asarray(model.describe(Xfit), dtype=np.float64)
    # the windows counted (won, majority, use): the test windows with view
    codebook_d = CodebookDisplay.from_estimator(model, Xt, Yt, image_shape=shape)
    codebook = _codebook(model, F, model.features(Xfit)[0], codebook_d, len(Xt))

    say("drawing the pictures ...")
    figures = [_frames_figure(frames, window, frame_titles, dpi)] if frames else []
    figures += _model_figures(model, Xt, Yt, y_pred, Xfit, codebook_d, shape, F.shape[1],
                             view, dpi)
    errors, notes = _error_figure(Xt, Yt, y_pred, margins, model, estimator, shape,
                                  max_errors, test, dpi)
    figures.append(errors)
    if sweep_result is not None:
        drawn, sweep_notes = sweep_figures(sweep_result, sweep)
        notes += sweep_notes
        for metric, disp in drawn:
            if metric == "scene":
                heading = "Gesture + object rate against N_VQ (the paper's Fig. 8)"
            else:
                heading = "Stability rate against N_VQ"
            figures.append(ReportFigure(
                f"sweep_{metric}.png", heading,
                f"From {sweep}: one curve per N_PCA, the baselines as horizontal lines, the "
                "best VPL configuration starred.", _png(disp.figure_, dpi)))

    p = estimator.get_params(deep=False)
    meta = {"vplnet": __version__,
            "created": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
            "params": dict(p),
            "configuration": _configuration(estimator, F.shape[1]),
            "random_state": random_state,
            "seconds": time.perf_counter() - t_start}
    if window is not None:
        meta["window"] = window.to_dict()
    return Report(title=title, dataset=str(dataset),
                  summary=_summary(Y, shape, test, train, every), protocol=protocol,
                  n_splits=None if protocol in ("loo", "view") else int(n_splits), rows=rows,
                  y_true=Yt, y_pred=y_pred, margins=margins, codebook=codebook,
                  sweep=None if sweep_result is None else list(sweep_result.rows),
                  figures=figures, notes=notes, meta=meta,
                  every=int(every) if view else None, test_index=test, n_samples=len(Y))


def _frames_figure(frames, window, titles, dpi):
    """The processing rectangle on the source frames, and the windows cut from them."""
    if window.rect is None:
        where = "the whole frame"
    elif all(isinstance(v, int) for v in window.rect):
        where = "the rectangle x, y, w, h = " + ", ".join(str(v) for v in window.rect) \
            + " pixels"
    else:
        where = "the rectangle x, y, w, h = " + ", ".join(f"{v:g}" for v in window.rect) \
            + " of the frame's width and height"
    norm = "" if window.normalize is None else f", then normalised ({window.normalize})"
    caption = (f"{len(frames)} source frames of the set, evenly spaced, with the processing "
               f"rectangle outlined in red ({where}); under each, the {window.size[0]} x "
               f"{window.size[1]} window the classifier sees ({window.fit}{norm}). "
               "'vplnet train' stores this window in the model, so 'vplnet predict' and "
               "'vplnet live' cut frames the same way.")
    return ReportFigure("frames.png", "The processing rectangle", caption,
                        _png(frames_figure(frames, window, titles), dpi))


def _cross_validate(estimator, others, X, Y, cv, say):
    """The rows of the VPL and the baselines; the VPL's predictions and margins of the
    test windows; the test rows with ``"view"`` (else None)."""
    view = cv["protocol"] == "view"
    fields = {"protocol": cv["protocol"],
              "n_splits": cv["n_splits"] if cv["protocol"] in ("stratified", "group") else None}

    def row(label, est, y_true, pred, t0):
        return ResultRow.from_predictions(label, y_true, pred, estimator=est, **fields,
                                          seconds=time.perf_counter() - t0,
                                          paper=paper_result_of(est), features=_features_of(est))

    rows = []
    p = estimator.get_params(deep=False)
    say(f"cross-validating VPL (N_VQ={p['n_vq']} N_PCA={p['n_pca']} N_LLM={p['n_llm']}) ...")
    t0 = time.perf_counter()
    out = cross_validate_predict(_WithMargin(estimator), X, Y, **cv)
    test = None
    if view:  # the predictions of the test windows, and their rows
        out, test = out
    Yt = Y if test is None else Y[test]
    y_pred, margins = out[:, :3], out[:, 3].astype(float)
    rows.append(row("VPL", estimator, Yt, y_pred, t0))
    for label, est in others.items():
        say(f"cross-validating {label} ...")
        t0 = time.perf_counter()
        pred = cross_validate_predict(est, X, Y, **cv)
        rows.append(row(label, est, Yt, pred[0] if view else pred, t0))
    return rows, y_pred, margins, test


def _codebook(model, F, cells, codebook_d, n_counted):
    """Per cell: wins, frequency, majority class and share, components, explained share."""
    codebook = []
    for c in range(model.n_cells_):
        pca = model.pca_nets_[c]
        Fc = F[cells == c]
        total = float(Fc.var(axis=0, ddof=1).sum()) if len(Fc) > 1 else 0.0
        kept = float(np.sum(pca.explained_variance_)) if pca is not None else 0.0
        codebook.append({"cell": c, "won": int(codebook_d.counts[c]),
                         "frequency": float(codebook_d.counts[c]) / n_counted,
                         "majority": codebook_d.majority[c],
                         "share": float(codebook_d.majority_share[c]),
                         "n_components": 0 if pca is None else int(pca.n_components_),
                         "explained": kept / total if total > 0 else float("nan")})
    return codebook


def _model_figures(model, Xt, Yt, y_pred, Xfit, codebook_d, shape, n_out, view, dpi):
    """The confusion matrices, the codebook, its use and the local components."""
    picture = FeaturePicture(model, shape)
    fitted_on = "the training windows" if view else "the whole set"
    counted = f"the {len(Yt)} test windows" if view else "the windows"
    figures = [ReportFigure(
        "confusion.png", "Confusion matrices (VPL, cross-validated"
        + (f", the {len(Yt)} test windows)" if view else ")"),
        "Scene: all gesture and object classes, so gesture <-> object confusions show off "
        "the diagonal blocks; gestures and objects: the windows recognised within their "
        "domain; stability: object windows recognised as an object.",
        _png(TaskConfusionDisplay.from_predictions(Yt, y_pred).figure_, dpi))]
    book_caption, pcs_caption = _codebook_captions(picture, shape, n_out, view)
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
    return figures


def _codebook_captions(picture, shape, n_out, view):
    """The captions of the codebook and of the local components: pictures in pixels, in
    the descriptor's own pictures, or (a descriptor that draws none) cell means only."""
    won = (f"with the windows it wins and its majority class"
           f"{' (of the test windows)' if view else ''}")
    if picture.in_pixels:
        return ((f"One {shape[1]} x {shape[0]} grey image per cell (one grey scale for "
                 f"all), {won}."),
                ("Per cell: its mean, then its principal components (red positive, blue "
                 "negative), each captioned with the share of the variance of the cell's "
                 "training windows it explains."))
    if picture.unpictured is None:
        drawn = (f" The pictures: {picture.text}." if picture.text else "")
        return ((f"The reference vectors live in the {picture.space} space ({n_out} numbers "
                 f"per window), not in pixels: each is drawn as {picture.space} pictures it "
                 f"(one grey scale for all), {won}; under each, the mean of the windows it "
                 f"wins, in pixels: what the cell looks like.{drawn}"),
                (f"Per cell: the mean of its training windows in pixels, then its mean and "
                 f"its principal components in the {picture.space} space, drawn as "
                 f"{picture.space} pictures them (components: red where one raises a value, "
                 "blue where it lowers it, each scaled to its largest |value|), each "
                 "captioned with the share of the variance of the cell's training feature "
                 f"vectors ({picture.space}) it explains.{drawn}"))
    return ((f"The reference vectors live in the {picture.space} space ({n_out} numbers per "
             f"window) and are not drawn: {picture.unpictured}. Shown instead: the mean of "
             f"the windows each cell wins, in pixels, {won}."),
            (f"The cells' means and principal components live in the {picture.space} "
             f"space and are not drawn: {picture.unpictured}. Shown instead: the mean of "
             "each cell's training windows, in pixels; the variance in the PCs is in the "
             "table below."))


def _error_figure(Xt, Yt, y_pred, margins, model, estimator, shape, max_errors, test, dpi):
    """The examples of errors, and the notes (margins that carry little confidence)."""
    view = test is not None
    errors = ErrorExamplesDisplay.from_predictions(Xt, Yt, y_pred, margin=margins,
                                                   image_shape=shape, max_examples=max_errors)
    if view:  # caption each window with its row in the set, not among the test windows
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
            n_llm = estimator.get_params(deep=False)["n_llm"]
            flat += (f": with N_LLM = {n_llm} and {int(np.median(model.cell_sizes_))} "
                     f"windows in a median cell, in {one} of {model.n_cells_} cells every "
                     "LLM node holds one training window and outputs its one-hot target, "
                     "so the margin carries little confidence here")
        caption += f" {flat}."
        notes.append(flat + ".")
    return ReportFigure("errors.png", "Examples of errors (VPL, cross-validated)", caption,
                        _png(errors.figure_, dpi)), notes


def _summary(Y, shape, test, train, every):
    """What the set holds, in one line (and, with ``"view"``, how it was split)."""
    g, o, s = (Y[:, k] != "" for k in range(3))
    summary = (f"{len(Y)} windows of {shape[1]} x {shape[0]} pixels: {int(g.sum())} gestures "
               f"({len(set(Y[g, 0]))} classes), {int(o.sum())} objects "
               f"({len(set(Y[o, 1]))} classes), "
               + (f"{len(set(Y[s, 2]))} stability classes" if s.any()
                  else "no stability labels"))
    if test is not None:
        summary += (f"; tested on {len(test)} windows, trained on the {len(train)} of every "
                    f"{ordinal(every)} pose of each class")
    return summary
