"""What the Displays share: the lazy matplotlib import, saving a figure, the model and its
window shape, and the label of every row of a target."""

from __future__ import annotations

import os
import textwrap
from pathlib import Path

import numpy as np
from sklearn.utils.validation import check_is_fitted

from vplnet._atomic import atomic_path
from vplnet.data import Window
from vplnet.evaluation import scene_labels
from vplnet.features import Raw
from vplnet.io import load_model, model_info
from vplnet.nets import HandCameraClassifier, VPLClassifier, parse_targets

_EXTRA = 'pip install "vplnet[plot]"'

#: the file types :meth:`SaveMixin.save` writes
SAVE_SUFFIXES = (".png", ".svg", ".pdf")


def pyplot():
    """``matplotlib.pyplot``, imported on first use, with a message naming the extra."""
    try:
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - matplotlib is in the test extra
        raise ImportError(
            f"vplnet.plots needs matplotlib, which is not installed; {_EXTRA}") from exc
    return plt


class SaveMixin:
    """``save(path)`` for a Display whose ``plot`` has set ``figure_``."""

    def save(self, path, *, dpi=120, tight=False, close=False):
        """Write the figure to ``path`` atomically (a temporary file next to it, renamed
        into place: ``path`` is never half-written).

        Parameters
        ----------
        path : str or path-like
            A file ending in ``.png``, ``.svg`` or ``.pdf`` (its type); its folder must
            exist.
        dpi : float, default 120
            Resolution of a PNG (and of the images inside an SVG or PDF).
        tight : bool, default False
            Crop the margins to what is drawn (``bbox_inches="tight"``).
        close : bool, default False
            Close the figure after saving (pyplot keeps every open figure alive).

        Returns
        -------
        pathlib.Path
            ``path``.

        Raises
        ------
        ValueError
            ``path`` has another suffix, or the Display has not been plotted.
        OSError
            ``path`` cannot be written.
        """
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix not in SAVE_SUFFIXES:
            raise ValueError(f"path={str(path)!r}: expected a file name ending in "
                             f"{', '.join(SAVE_SUFFIXES)}")
        fig = getattr(self, "figure_", None)
        if fig is None:
            raise ValueError(f"{type(self).__name__} has no figure to save; call plot() "
                             "first")
        try:
            with atomic_path(path, suffix=path.suffix) as tmp:
                fig.savefig(tmp, dpi=dpi, format=suffix.lstrip("."),
                            bbox_inches="tight" if tight else None)
        finally:
            if close:
                pyplot().close(fig)
        return path


def model_and_window(estimator):
    """A fitted VPL and the :class:`~vplnet.data.Window` it was saved with (or None).

    `estimator` is a fitted :class:`~vplnet.VPLClassifier` /
    :class:`~vplnet.HandCameraClassifier`, or the path of a model file written by
    :func:`vplnet.io.save_model` (then its stored window gives the image shape).
    """
    window = None
    if isinstance(estimator, (str, os.PathLike)):
        info = model_info(estimator)
        window = Window.from_dict(info["window"]) if info.get("window") else None
        estimator = load_model(estimator)
    if not isinstance(estimator, (VPLClassifier, HandCameraClassifier)):
        raise TypeError(
            f"estimator is a {type(estimator).__name__}; expected a fitted VPLClassifier or "
            "HandCameraClassifier, or the path of a model file.")
    check_is_fitted(estimator, "reference_vectors_")
    return estimator, window


def resolve_shape(n_features, image_shape=None, window=None):
    """The (height, width) that windows of `n_features` pixels are reshaped to.

    Order: `image_shape` if given, else the stored `window`'s, else the paper's 59 x 81
    when `n_features` is 4779.  Raises ``ValueError`` when none fits.
    """
    if image_shape is not None:
        try:
            shape = tuple(int(v) for v in image_shape)
        except (TypeError, ValueError):
            raise ValueError(f"image_shape={image_shape!r} should be (height, width).") from None
        if len(shape) != 2 or min(shape) < 1:
            raise ValueError(f"image_shape={image_shape!r} should be (height, width) of "
                             "positive ints.")
        if shape[0] * shape[1] != n_features:
            raise ValueError(
                f"image_shape={shape} holds {shape[0] * shape[1]} pixels, but the windows have "
                f"{n_features} features; expected (height, width) with height * width == "
                f"{n_features}, e.g. (59, 81) for the paper's window.")
        return shape
    if window is not None and window.n_features == n_features:
        return tuple(window.shape)
    if n_features == 59 * 81:
        return (59, 81)
    raise ValueError(
        f"the windows have {n_features} features, which is not the default 81 x 59 window; "
        "pass image_shape=(height, width) (or a model file saved with its window).")


def window_shape_of(model, image_shape=None, window=None):
    """The (height, width) of the windows a fitted VPL takes (its ``n_features_in_``
    pixels): `image_shape` if given, else the stored `window`'s, else the descriptor's
    ``window_shape``, else the model's ``window_shape`` parameter, else the paper's
    59 x 81 for 4779 pixels (see :func:`resolve_shape`, whose errors it raises)."""
    n = int(model.n_features_in_)
    if image_shape is None and not (window is not None and window.n_features == n):
        for shape in (getattr(getattr(model, "descriptor_", None), "window_shape", None),
                      getattr(model, "window_shape", None)):
            try:
                h, w = (int(v) for v in shape)
            except (TypeError, ValueError):
                continue
            if h >= 1 and w >= 1 and h * w == n:
                return (h, w)
    return resolve_shape(n, image_shape, window)


class FeaturePicture:
    """How a fitted VPL's feature vectors (reference vectors, cell means, principal
    components) are drawn: through its descriptor's ``feature_image``, which knows the
    layout of its space; the plots never do.

    Attributes
    ----------
    draw : callable or None
        One vector of the model's feature space -> a 2-D image of the window; None where
        the descriptor has no picture.
    space : str or None
        The feature space's name, its descriptor's class (e.g. ``"HOG"``); None for the
        windows' pixels.
    text : str or None
        What the pictures show (the descriptor's ``feature_image_text``).
    unpictured : str or None
        Why the vectors are not drawn (``draw`` is None), for the figure and its caption.
    """

    def __init__(self, model, window_shape):
        self.draw = self.space = self.text = self.unpictured = None
        d = getattr(model, "descriptor_", None)
        if d is None or isinstance(d, Raw):  # the features are the windows' pixels
            self.draw = lambda v: np.asarray(v).reshape(window_shape)
            return

        name = self.space = type(d).__name__
        n = int(np.shape(model.reference_vectors_)[1])
        method = getattr(d, "feature_image", None)
        if method is None:
            self.unpictured = (f"the model's feature vectors ({n} numbers each) live in the "
                               f"output space of its descriptor {name}, which has no "
                               "feature_image method to draw them")
            return
        try:
            method(np.asarray(model.reference_vectors_[0]), window_shape=window_shape)
        except NotImplementedError as exc:
            self.unpictured = (f"the model's feature vectors ({n} numbers each) live in the "
                               f"output space of its descriptor {name}, which cannot draw "
                               f"them ({exc})")
            return
        self.text = getattr(d, "feature_image_text", None)
        self.draw = lambda v: method(np.asarray(v), window_shape=window_shape)

    @property
    def in_pixels(self):
        """Whether the feature vectors are windows (no descriptor)."""
        return self.space is None


def cell_window_means(X, cells, n_cells):
    """The mean window of every cell's windows, None for a cell that has none."""
    X = np.asarray(X)
    return [X[cells == c].mean(axis=0, dtype=np.float64) if np.any(cells == c) else None
            for c in range(n_cells)]


def plain(text):
    """`text` for a matplotlib label, drawn as it is: ``$`` escaped, so that a class name
    with dollar signs is not parsed as mathtext (which could fail when drawing)."""
    return str(text).replace("$", r"\$")


def row_labels(y):
    """One readable label per row: a target table gives ``"left"`` or ``"cube/stable"``,
    a 1-D array of class labels gives ``str`` of each."""
    A = np.asarray(y, dtype=object)
    if A.ndim == 2:
        g, o, s = parse_targets(A)
        return np.array([gi if gi else (f"{oi}/{si}" if si else oi)
                         for gi, oi, si in zip(g, o, s)], dtype=object)
    if A.ndim != 1:
        raise ValueError(f"y has shape {A.shape}; expected (n_samples,) labels or an "
                         "(n_samples, 3) target table.")
    return np.array([str(v) for v in A], dtype=object)


def scene_of(y):
    """The scene class of every row (``"gesture:<g>"`` / ``"object:<o>"`` for a target table;
    the label itself for 1-D labels)."""
    A = np.asarray(y, dtype=object)
    if A.ndim == 2:
        return scene_labels(A)
    return np.array([str(v) for v in A], dtype=object)


def grid(n, n_cols):
    n_cols = max(1, min(int(n_cols), n))
    return int(np.ceil(n / n_cols)), n_cols


def hide_unused(axes, n):
    for ax in np.ravel(axes)[n:]:
        ax.set_visible(False)


def image_grid(n_rows, n_cols, image_shape, *, title_lines=2, panel_width=2.0,
               head_lines=1):
    """A new figure of ``n_rows x n_cols`` image panels sized to the image's aspect, with
    room for `title_lines` caption lines over each panel and a suptitle of `head_lines`
    lines (fixed margins: ``tight_layout`` costs seconds on a hundred Axes).  Returns
    ``(figure, axes)`` with `axes` of shape (n_rows, n_cols)."""
    plt = pyplot()
    gap, caption, head = 0.08, 0.15 * title_lines + 0.06, 0.28 + 0.17 * head_lines  # inches
    img_h = panel_width * image_shape[0] / image_shape[1]
    width = n_cols * panel_width + (n_cols - 1) * gap + 2 * gap
    height = n_rows * (img_h + caption) + head + gap
    fig, axes = plt.subplots(n_rows, n_cols, squeeze=False, figsize=(width, height))
    fig.subplots_adjust(left=gap / width, right=1 - gap / width, bottom=gap / height,
                        top=1 - (head + caption) / height, wspace=gap / panel_width,
                        hspace=caption / img_h)
    return fig, axes


def image_axes(ax):
    ax.set_xticks([])
    ax.set_yticks([])


# -- the panels of the codebook and local-component pictures ---------------------------------

WINDOW_MEANS = ("auto", True, False)


def cells_and_labels(model, X, y):
    """Cell of every window of ``X`` (None without X) and the scene label of each (or None)."""
    if X is None:
        if y is not None:
            raise ValueError("y was given without X; pass the windows X that y labels.")
        return None, None
    cells, _ = model.features(X)
    labels = None
    if y is not None:
        labels = scene_of(y)
        if len(labels) != len(cells):
            raise ValueError(f"X has {len(cells)} rows but y has {len(labels)}; they must "
                             "match.")
    return cells, labels


def wants_window_means(window_means, picture, X):
    """Whether to draw the mean window of every cell: ``"auto"`` where the feature space
    is not the windows' pixels and windows are given."""
    if window_means not in WINDOW_MEANS:
        raise ValueError(f"window_means={window_means!r} should be 'auto', True or False.")
    if window_means is True and X is None:
        raise ValueError("window_means=True needs the windows X whose cells are averaged.")
    if window_means == "auto":
        return X is not None and not picture.in_pixels
    return bool(window_means)


def panel_axes(ax, n, n_cols, image_shape, title_lines, head_lines=1):
    """`ax` as a flat array of at least `n` Axes, or a new figure's grid."""
    if ax is None:
        n_rows, n_cols = grid(n, n_cols)
        fig, axes = image_grid(n_rows, n_cols, image_shape, title_lines=title_lines,
                               head_lines=head_lines)
        return fig, np.ravel(axes)
    axes = np.ravel(np.asarray(ax, dtype=object))
    if len(axes) < n:
        raise ValueError(f"ax has {len(axes)} Axes but {n} panels are drawn; pass at least "
                         f"{n} Axes or ax=None.")
    return axes[0].figure, axes


def wrap_lines(lines, width_in, fontsize):
    """`lines` wrapped to a figure `width_in` inches wide at `fontsize` points."""
    n = max(40, int(width_in * 72 / (0.58 * fontsize)))
    return "\n".join(w for line in lines for w in textwrap.wrap(line, n))


def suptitle(fig, title, fontsize):
    """The figure's title; one of several lines (smaller) starts 0.1 inch from the top, in
    the room :func:`image_grid` left for it."""
    if "\n" not in title:
        fig.suptitle(title, fontsize=fontsize)
    else:
        fig.suptitle(title, fontsize=9, y=1 - 0.1 / fig.get_figheight())


def statement(ax, text):
    """An Axes (or a new figure) holding only `text`: what could not be drawn and why."""
    if ax is None:
        fig, ax = pyplot().subplots(figsize=(8.0, 1.6))
    else:
        ax = np.ravel(np.asarray(ax, dtype=object))[0]
        fig = ax.figure
    ax.set_axis_off()
    ax.text(0.5, 0.5, wrap_lines([text], 7.6, 9), ha="center", va="center", fontsize=9,
            wrap=True, transform=ax.transAxes)
    return fig, ax
