"""Pictures of a fitted VPL's first two stages: the reference vectors, the local principal
components of every cell, and how often each cell wins (what AEV equalises).

The reference vectors, cell means and principal components live in the space the VQ sees:
the windows' pixels for a model on raw windows (the paper), else the output space of the
model's descriptor.  They are drawn through the descriptor's ``feature_image`` (HOG vectors
as orientation glyphs), which knows its layout; the plots do not.  Beside such pictures,
where windows are given, the mean of each cell's windows in pixels shows what the cell
looks like.  A descriptor without a picture of its space is stated as such in the figure.
"""

from __future__ import annotations

import textwrap

import numpy as np

from vplnet.plots._common import (
    FeaturePicture,
    SaveMixin,
    cell_window_means,
    grid,
    hide_unused,
    image_axes,
    image_grid,
    model_and_window,
    plain,
    pyplot,
    scene_of,
    window_shape_of,
)

__all__ = ["CodebookDisplay", "CodebookUseDisplay", "LocalComponentsDisplay"]

_WINDOW_MEANS = ("auto", True, False)


def _cells_and_labels(model, X, y):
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


def _wants_window_means(window_means, picture, X):
    """Whether to draw the mean window of every cell: ``"auto"`` where the feature space
    is not the windows' pixels and windows are given."""
    if window_means not in _WINDOW_MEANS:
        raise ValueError(f"window_means={window_means!r} should be 'auto', True or False.")
    if window_means is True and X is None:
        raise ValueError("window_means=True needs the windows X whose cells are averaged.")
    if window_means == "auto":
        return X is not None and not picture.in_pixels
    return bool(window_means)


def _axes(ax, n, n_cols, image_shape, title_lines, head_lines=1):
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


def _wrap(lines, width_in, fontsize):
    """`lines` wrapped to a figure `width_in` inches wide at `fontsize` points."""
    n = max(40, int(width_in * 72 / (0.58 * fontsize)))
    return "\n".join(w for line in lines for w in textwrap.wrap(line, n))


def _suptitle(fig, title, fontsize):
    """The figure's title; one of several lines (smaller) starts 0.1 inch from the top, in
    the room :func:`image_grid` left for it."""
    if "\n" not in title:
        fig.suptitle(title, fontsize=fontsize)
    else:
        fig.suptitle(title, fontsize=9, y=1 - 0.1 / fig.get_figheight())


def _statement(ax, text):
    """An Axes (or a new figure) holding only `text`: what could not be drawn and why."""
    if ax is None:
        fig, ax = pyplot().subplots(figsize=(8.0, 1.6))
    else:
        ax = np.ravel(np.asarray(ax, dtype=object))[0]
        fig = ax.figure
    ax.set_axis_off()
    ax.text(0.5, 0.5, _wrap([text], 7.6, 9), ha="center", va="center", fontsize=9,
            wrap=True, transform=ax.transAxes)
    return fig, ax


class CodebookDisplay(SaveMixin):
    """The VQ reference vectors as pictures of the window, one per cell.

    Each panel shows the reference vector ``r_n`` of cell ``n`` as an image of the window:
    for a model on raw windows, ``r_n`` reshaped to ``image_shape`` (rows top to bottom);
    for a model with a descriptor, the descriptor's picture of its space (its
    ``feature_image``: HOG vectors as orientation glyphs), and under it, where windows are
    given, the mean of the windows the cell wins (what the cell looks like).  Where the
    descriptor cannot draw its vectors, the figure says why and shows the windows' means
    alone.  The panels are captioned with the cell index, the number of windows it wins
    and, where labels are given, its majority class and that class's share.  All
    reference-vector panels share one grey scale, so their brightness compares; so do
    all window means.

    Create it with :meth:`from_estimator`; or directly, then call :meth:`plot`.

    Parameters
    ----------
    reference_vectors : ndarray of shape (n_cells, n_features)
    image_shape : (int, int)
        (height, width) of one window, e.g. (59, 81).
    counts : ndarray of shape (n_cells,) of int
        Windows won by each cell.
    majority : sequence of str or None, optional
        Majority class of each cell (``""`` for a cell that wins none).
    majority_share : ndarray of shape (n_cells,), optional
        The majority class's fraction of the cell's windows.
    to_image : callable, optional
        Maps one reference vector to the 2-D image drawn; default: reshape it to
        `image_shape` (the vectors are windows).
    window_means : sequence of ndarray of shape (height * width,) or None, optional
        The mean window of each cell's windows (None for a cell that wins none), drawn
        under its reference vector; default none drawn.
    space : str, optional
        Name of the space of the reference vectors (e.g. ``"HOG"``); None: the windows'
        pixels.
    picture_text : str, optional
        What the pictures of the reference vectors show (in the title).
    unpictured : str, optional
        Why the reference vectors cannot be drawn: then they are not, and the figure
        says so (with the window means, where given).

    Attributes
    ----------
    images_ : list of matplotlib.image.AxesImage
        One per cell, in cell order; ``images_[n].get_array()`` is ``to_image(
        reference_vectors[n])`` (for raw windows ``reference_vectors[n].reshape(
        image_shape)``); empty where `unpictured`.
    window_images_ : list of AxesImage or None, or None
        One per cell (None for a cell without windows): ``window_images_[n].get_array()``
        is ``window_means[n].reshape(image_shape)``; None where no means are drawn.
    axes_ : ndarray of matplotlib Axes
        Panel ``j`` of cell ``n`` is ``axes_[j * n_cells + n]`` (``j = 0`` the reference
        vector, ``1`` the window mean; ``axes_[n]`` without means); unused Axes follow.
    figure_ : matplotlib Figure
    """

    def __init__(self, reference_vectors, image_shape, counts, majority=None,
                 majority_share=None, *, to_image=None, window_means=None, space=None,
                 picture_text=None, unpictured=None):
        self.reference_vectors = np.asarray(reference_vectors)
        self.image_shape = tuple(image_shape)
        self.counts = np.asarray(counts)
        self.majority = None if majority is None else list(majority)
        self.majority_share = None if majority_share is None else np.asarray(majority_share)
        self.to_image = to_image
        self.window_means = None if window_means is None else [
            None if m is None else np.asarray(m) for m in window_means]
        self.space = space
        self.picture_text = picture_text
        self.unpictured = unpictured

    @classmethod
    def from_estimator(cls, estimator, X=None, y=None, *, image_shape=None, ax=None,
                       n_cols=6, window_means="auto"):
        """Draw the codebook of a fitted VPL.

        Parameters
        ----------
        estimator : VPLClassifier, HandCameraClassifier, or str / path
            A fitted model, or a model file (its stored window gives the image shape).
        X : array-like of shape (n_samples, n_features_in_), optional
            Windows (normally the training windows) whose best-match cells are counted;
            without it the training counts ``cell_sizes_`` are shown.
        y : array-like, optional
            Labels of `X` (a target table or 1-D class labels), for the majority class (of
            tied classes, the first in sorted order).
        image_shape : (int, int), optional
            (height, width) of a window; default the model file's window, else the
            descriptor's or the model's ``window_shape``, else (59, 81).
        ax : array of Axes, optional
            At least ``n_cells_`` Axes (twice that with window means) to draw in; default
            a new figure.
        n_cols : int, default=6
            Cells per row of a new figure.
        window_means : {"auto", True, False}, default="auto"
            Draw the mean of each cell's windows of `X` under its reference vector;
            ``"auto"``: where the model has a descriptor (the reference vectors are not
            windows) and `X` is given.

        Returns
        -------
        display : CodebookDisplay
        """
        model, window = model_and_window(estimator)
        refs = np.asarray(model.reference_vectors_)
        shape = window_shape_of(model, image_shape, window)
        picture = FeaturePicture(model, shape)
        cells, labels = _cells_and_labels(model, X, y)
        n = len(refs)
        counts = model.cell_sizes_ if cells is None else np.bincount(cells, minlength=n)
        majority = share = None
        if labels is not None:
            majority, share = [], np.zeros(n)
            for c in range(n):
                lab = labels[cells == c]
                if len(lab) == 0:
                    majority.append("")
                    continue
                values, k = np.unique(lab.astype(str), return_counts=True)
                majority.append(str(values[np.argmax(k)]))
                share[c] = k.max() / len(lab)
        means = (cell_window_means(X, cells, n)
                 if _wants_window_means(window_means, picture, X) else None)
        return cls(refs, shape, counts, majority, share, to_image=picture.draw,
                   window_means=means, space=picture.space, picture_text=picture.text,
                   unpictured=picture.unpictured).plot(ax=ax, n_cols=n_cols)

    def _caption(self, c):
        caption = f"cell {c}: {int(self.counts[c])} won"
        if self.majority is not None:
            caption += (f"\n{plain(self.majority[c])} ({100 * self.majority_share[c]:.0f} %)"
                        if self.majority[c] else "\n(none)")
        return caption

    def _title(self, n, width_in):
        """The suptitle's text and its number of lines."""
        if self.space is None and self.unpictured is None:
            head = [f"VQ reference vectors ({n} cells)"]
        elif self.unpictured is None:
            head = [f"VQ reference vectors in the {self.space} space ({n} cells)"
                    + (", each above the mean of the windows it wins"
                       if self.window_means is not None else ""),
                    *([self.picture_text] if self.picture_text else [])]
        else:
            head = [f"VQ reference vectors in the {self.space} space ({n} cells): not drawn, "
                    f"because {self.unpictured}"
                    + ("; shown: the mean of the windows each cell wins"
                       if self.window_means is not None else "")]
        text = _wrap(head, width_in, 9)
        return text, text.count("\n") + 1

    def plot(self, *, ax=None, n_cols=6, cmap="gray"):
        """Draw the panels.

        Parameters
        ----------
        ax : array of Axes, optional
            At least one Axes per cell (two with window means); default a new figure.
        n_cols : int, default=6
            Cells per row of a new figure.
        cmap : str, default="gray"

        Returns
        -------
        self : CodebookDisplay
        """
        n = len(self.reference_vectors)
        drawn = self.unpictured is None
        k = int(drawn) + int(self.window_means is not None)
        self.images_, self.window_images_ = [], None
        if k == 0:  # nothing to draw: the figure says why
            fig, a = _statement(ax, self._title(n, 7.6)[0])
            self.axes_, self.figure_ = np.array([a], dtype=object), fig
            return self
        title_lines = 1 if self.majority is None else 2
        if ax is None:
            n_rows, n_cols = grid(n, n_cols)
            width_in = n_cols * 2.0 + (n_cols + 1) * 0.08
            title, head_lines = self._title(n, width_in)
            fig, g = image_grid(n_rows * k, n_cols, self.image_shape,
                                title_lines=title_lines, head_lines=head_lines)
            panels = [[g[(c // n_cols) * k + j, c % n_cols] for c in range(n)]
                      for j in range(k)]
            used = {id(a) for row in panels for a in row}
            axes = np.array([a for row in panels for a in row]
                            + [a for a in g.ravel() if id(a) not in used], dtype=object)
        else:
            fig, axes = _axes(ax, k * n, n_cols, self.image_shape, title_lines)
            panels = [list(axes[j * n:(j + 1) * n]) for j in range(k)]
            title = None
        j = 0
        if drawn:
            draw = self.to_image or (lambda v: v.reshape(self.image_shape))
            pictures = [np.asarray(draw(v)) for v in self.reference_vectors]
            lo = float(min(p.min() for p in pictures))
            hi = float(max(p.max() for p in pictures))
            for c in range(n):
                a = panels[0][c]
                self.images_.append(a.imshow(pictures[c], cmap=cmap, vmin=lo, vmax=hi,
                                             interpolation="nearest" if self.space is None
                                             else "antialiased"))
                image_axes(a)
                a.set_title(self._caption(c), fontsize=8)
            j = 1
        if self.window_means is not None:
            present = [m for m in self.window_means if m is not None]
            lo = float(min((m.min() for m in present), default=0.0))
            hi = float(max((m.max() for m in present), default=1.0))
            self.window_images_ = []
            for c in range(n):
                a = panels[j][c]
                image_axes(a)
                m = self.window_means[c]
                a.set_title("its windows' mean" if drawn else self._caption(c), fontsize=8)
                if m is None:
                    a.text(0.5, 0.5, "(no windows)", ha="center", va="center", fontsize=8,
                           transform=a.transAxes)
                    self.window_images_.append(None)
                    continue
                self.window_images_.append(a.imshow(m.reshape(self.image_shape), cmap="gray",
                                                    vmin=lo, vmax=hi,
                                                    interpolation="nearest"))
        hide_unused(axes, k * n)
        if title is not None:
            _suptitle(fig, title, 10)
        self.axes_, self.figure_ = axes, fig
        return self


class LocalComponentsDisplay(SaveMixin):
    """Every cell's mean and its local principal components as pictures of the window.

    One row per cell: the cell's mean (grey), then its principal components in order, each
    in a signed colour map centred at 0 (red positive, blue negative, its own symmetric
    scale), captioned with the variance it explains: the share of the cell's total
    variance when the cell's windows are given, else the variance itself.  For a model on
    raw windows the vectors are windows, reshaped; with a descriptor they live in its
    output space and are drawn by its ``feature_image`` (HOG: orientation glyphs, red
    lines where a component raises a bin, blue where it lowers it), and the row starts
    with the mean of the cell's windows in pixels (where windows are given).  A
    descriptor that cannot draw its vectors: the figure says why (and shows the window
    means alone).

    Parameters
    ----------
    means : ndarray of shape (n_cells, n_features)
    components : list of ndarray of shape (q_c, n_features)
        The components of each cell (``q_c`` may be 0).
    image_shape : (int, int)
        (height, width) of a window.
    explained_variance : list of ndarray of shape (q_c,), optional
    total_variance : ndarray of shape (n_cells,), optional
        Total variance of each cell's vectors (sum over features, in the space of
        `means`).
    cells : sequence of int, optional
        The cell index of each row (default 0, 1, ...).
    to_image : callable, optional
        Maps one vector (a mean or a component) to the 2-D image drawn; default: reshape
        it to `image_shape`.
    window_means : sequence of ndarray of shape (height * width,) or None, optional
        The mean window of each row's cell (None for a cell without windows), drawn first
        in its row; default none drawn.
    space : str, optional
        Name of the space of the vectors (e.g. ``"HOG"``); None: the windows' pixels.
    picture_text : str, optional
        What the pictures show (in the title).
    unpictured : str, optional
        Why the vectors cannot be drawn: then they are not, and the figure says so.

    Attributes
    ----------
    mean_images_ : list of AxesImage
        One per row: ``mean_images_[r].get_array()`` is ``to_image(means[r])``; empty
        where `unpictured`.
    component_images_ : list of list of AxesImage
        ``component_images_[r][k]`` shows ``to_image(components[r][k])``.
    window_images_ : list of AxesImage or None, or None
        One per row (None for a cell without windows) where window means are drawn.
    axes_ : ndarray of shape (n_rows, n_columns) of Axes
        Columns: the window mean (where drawn), the mean, then the components.
    figure_ : matplotlib Figure
    """

    def __init__(self, means, components, image_shape, explained_variance=None,
                 total_variance=None, cells=None, *, to_image=None, window_means=None,
                 space=None, picture_text=None, unpictured=None):
        self.means = np.asarray(means)
        self.components = [np.asarray(c) for c in components]
        self.image_shape = tuple(image_shape)
        self.explained_variance = (None if explained_variance is None
                                   else [np.asarray(v) for v in explained_variance])
        self.total_variance = None if total_variance is None else np.asarray(total_variance)
        self.cells = list(range(len(self.means))) if cells is None else [int(c) for c in cells]
        self.to_image = to_image
        self.window_means = None if window_means is None else [
            None if m is None else np.asarray(m) for m in window_means]
        self.space = space
        self.picture_text = picture_text
        self.unpictured = unpictured

    @classmethod
    def from_estimator(cls, estimator, X=None, *, cells=None, n_components=None,
                       image_shape=None, ax=None, window_means="auto"):
        """Draw the local PCA nets of a fitted VPL.

        Parameters
        ----------
        estimator : VPLClassifier, HandCameraClassifier, or str / path
        X : array-like of shape (n_samples, n_features_in_), optional
            The training windows: with them, each caption gives the share of its cell's
            variance (measured in the space the PCA nets see: ``estimator.describe(X)``).
        cells : sequence of int, optional
            Which cells to show (default all).
        n_components : int, optional
            Show at most this many components per cell (default all).
        image_shape : (int, int), optional
            (height, width) of a window (see :meth:`CodebookDisplay.from_estimator`).
        ax : 2-D array of Axes, optional
            Shape at least (len(cells), 1 + n_components), one column more with window
            means.
        window_means : {"auto", True, False}, default="auto"
            Start each row with the mean of the cell's windows of `X`; ``"auto"``: where
            the model has a descriptor and `X` is given.

        Returns
        -------
        display : LocalComponentsDisplay
        """
        model, window = model_and_window(estimator)
        n_features = model.reference_vectors_.shape[1]
        shape = window_shape_of(model, image_shape, window)
        picture = FeaturePicture(model, shape)
        all_cells = range(model.n_cells_)
        cells = list(all_cells) if cells is None else [int(c) for c in cells]
        bad = [c for c in cells if c not in all_cells]
        if bad:
            raise ValueError(f"cells={bad} are not cells of the model; it has cells 0.."
                             f"{model.n_cells_ - 1}.")
        if n_components is not None and (int(n_components) != n_components
                                         or n_components < 1):
            raise ValueError(f"n_components={n_components!r} should be a positive int.")
        show_windows = _wants_window_means(window_means, picture, X)
        assigned = Fa = None
        if X is not None:
            F = model.describe(X)
            assigned = model._cells_features(F)[0]
            Fa = np.asarray(F, dtype=np.float64)
        all_means = cell_window_means(X, assigned, model.n_cells_) if show_windows else None
        means, comps, ev, tv = [], [], [], []
        for c in cells:
            pca = model.pca_nets_[c]
            if pca is None:  # a cell of one window: its mean is that window
                means.append(np.asarray(model.reference_vectors_[c]))
                comps.append(np.zeros((0, n_features)))
                ev.append(np.zeros(0))
            else:
                k = pca.n_components_ if n_components is None else min(n_components,
                                                                        pca.n_components_)
                means.append(pca.mean_)
                comps.append(pca.components_[:k])
                ev.append(np.asarray(pca.explained_variance_[:k]))
            if Fa is not None:
                Fc = Fa[assigned == c]
                tv.append(float(Fc.var(axis=0, ddof=1).sum()) if len(Fc) > 1 else 0.0)
        return cls(means, comps, shape, ev, None if Fa is None else tv, cells,
                   to_image=picture.draw,
                   window_means=None if all_means is None else [all_means[c] for c in cells],
                   space=picture.space, picture_text=picture.text,
                   unpictured=picture.unpictured).plot(ax=ax)

    def _title(self, width_in):
        if self.space is None and self.unpictured is None:
            head = ["Local principal components per cell (red +, blue -, each scaled to "
                    "its largest |weight|)"]
        elif self.unpictured is None:
            head = [("Per cell: the mean of its windows, then " if self.window_means
                     is not None else "Per cell: ")
                    + f"its mean and local principal components in the {self.space} space "
                    "(red +, blue -, each scaled to its largest |value|)",
                    *([self.picture_text] if self.picture_text else [])]
        else:
            head = [f"Local principal components in the {self.space} space: not drawn, "
                    f"because {self.unpictured}"
                    + ("; shown: the mean of each cell's windows"
                       if self.window_means is not None else "")]
        text = _wrap(head, width_in, 9)
        return text, text.count("\n") + 1

    def plot(self, *, ax=None, cmap="RdBu_r", mean_cmap="gray"):
        """Draw one row per cell.

        Parameters
        ----------
        ax : 2-D array of Axes, optional
        cmap : str, default="RdBu_r"
            Signed colour map of the components (centred at 0).
        mean_cmap : str, default="gray"

        Returns
        -------
        self : LocalComponentsDisplay
        """
        n_rows = len(self.means)
        drawn = self.unpictured is None
        first = int(self.window_means is not None)  # column of the mean's picture
        n_cols = first + (1 + max((len(c) for c in self.components), default=0)
                          if drawn else 0)
        self.mean_images_, self.component_images_, self.window_images_ = [], [], None
        if n_cols == 0:
            fig, a = _statement(ax, self._title(7.6)[0])
            self.axes_, self.figure_ = np.array([[a]], dtype=object), fig
            return self
        panel_width = 1.6 if self.space is None else 2.0
        title = None
        if ax is None:
            width_in = n_cols * panel_width + (n_cols + 1) * 0.08
            title, head_lines = self._title(max(width_in, 6.0))
            fig, axes = image_grid(n_rows, n_cols, self.image_shape, title_lines=1,
                                   panel_width=panel_width, head_lines=head_lines)
        else:
            axes = np.asarray(ax, dtype=object)
            if axes.ndim != 2 or axes.shape[0] < n_rows or axes.shape[1] < n_cols:
                raise ValueError(f"ax should be a 2-D array of at least {n_rows} x {n_cols} "
                                 f"Axes, got shape {axes.shape}.")
            fig = axes[0, 0].figure
        draw = self.to_image or (lambda v: v.reshape(self.image_shape))
        smooth = "nearest" if self.space is None else "antialiased"
        if self.window_means is not None:
            self.window_images_ = []
        for r in range(n_rows):
            cell = self.cells[r]
            if self.window_means is not None:
                a = axes[r, 0]
                image_axes(a)
                a.set_title(f"cell {cell}: its windows", fontsize=7)
                m = self.window_means[r]
                if m is None:
                    a.text(0.5, 0.5, "(no windows)", ha="center", va="center", fontsize=7,
                           transform=a.transAxes)
                    self.window_images_.append(None)
                else:
                    self.window_images_.append(a.imshow(m.reshape(self.image_shape),
                                                        cmap="gray", interpolation="nearest"))
            row = []
            if drawn:
                a = axes[r, first]
                self.mean_images_.append(a.imshow(np.asarray(draw(self.means[r])),
                                                  cmap=mean_cmap, interpolation=smooth))
                image_axes(a)
                a.set_title(f"cell {cell}: mean" if self.space is None or not first
                            else f"mean ({self.space})", fontsize=7)
                for k, comp in enumerate(self.components[r]):
                    a = axes[r, first + 1 + k]
                    image = np.asarray(draw(comp))
                    m = float(np.max(np.abs(image))) or 1.0
                    row.append(a.imshow(image, cmap=cmap, vmin=-m, vmax=m,
                                        interpolation=smooth))
                    image_axes(a)
                    a.set_title(f"PC{k + 1}{self._variance(r, k)}", fontsize=7)
            self.component_images_.append(row)
            used = first + (1 + len(self.components[r]) if drawn else 0)
            for k in range(used, n_cols):
                axes[r, k].set_visible(False)
        if title is not None:
            _suptitle(fig, title, 9)
        self.axes_, self.figure_ = axes, fig
        return self

    def _variance(self, r, k):
        if self.explained_variance is None or k >= len(self.explained_variance[r]):
            return ""
        v = float(self.explained_variance[r][k])
        if self.total_variance is not None and self.total_variance[r] > 0:
            return f": {100 * v / self.total_variance[r]:.1f} %"
        return f": var {v:.3g}"


class CodebookUseDisplay(SaveMixin):
    """How often each cell wins (its win frequency), stacked by class, with the 1/N line.

    AEV adapts the codebook so that every reference vector wins about equally often; the
    dashed line at ``1 / n_cells`` is that goal.  The bars of all cells sum to 1.

    Parameters
    ----------
    frequencies : ndarray of shape (n_cells,)
        Fraction of the windows won by each cell.
    by_class : ndarray of shape (n_classes, n_cells), optional
        The same split by class (the rows sum to `frequencies`).
    classes : sequence of str, optional
        Label of each row of `by_class`.

    Attributes
    ----------
    bars_ : list of matplotlib BarContainer
        One per class (one in all without classes), bottom to top.
    ax_ : matplotlib Axes
    figure_ : matplotlib Figure
    """

    def __init__(self, frequencies, by_class=None, classes=None):
        self.frequencies = np.asarray(frequencies, dtype=float)
        self.by_class = None if by_class is None else np.asarray(by_class, dtype=float)
        self.classes = None if classes is None else [str(c) for c in classes]

    @classmethod
    def from_estimator(cls, estimator, X=None, y=None, *, ax=None):
        """Draw the win frequencies of a fitted VPL.

        Parameters
        ----------
        estimator : VPLClassifier, HandCameraClassifier, or str / path
        X : array-like of shape (n_samples, n_features), optional
            Windows to count (normally the training windows); default the training
            counts ``cell_sizes_``.
        y : array-like, optional
            Labels of `X` (target table or 1-D); the bars are then stacked by class.
        ax : matplotlib Axes, optional

        Returns
        -------
        display : CodebookUseDisplay
        """
        model, _ = model_and_window(estimator)
        cells, labels = _cells_and_labels(model, X, y)
        n = model.n_cells_
        if cells is None:
            counts = np.asarray(model.cell_sizes_, dtype=float)
            return cls(counts / counts.sum()).plot(ax=ax)
        freq = np.bincount(cells, minlength=n) / len(cells)
        if labels is None:
            return cls(freq).plot(ax=ax)
        classes = sorted(set(labels.astype(str)))
        by_class = np.array([np.bincount(cells[labels == k], minlength=n) for k in classes],
                            dtype=float) / len(cells)
        return cls(freq, by_class, classes).plot(ax=ax)

    def plot(self, *, ax=None, cmap="tab20"):
        """Draw the bar chart.

        Parameters
        ----------
        ax : matplotlib Axes, optional
        cmap : str, default="tab20"
            Colours of the classes.

        Returns
        -------
        self : CodebookUseDisplay
        """
        plt = pyplot()
        n = len(self.frequencies)
        if ax is None:
            fig, ax = plt.subplots(figsize=(max(6.0, 0.45 * n + 3.0), 4.0))
        else:
            fig = ax.figure
        x = np.arange(n)
        self.bars_ = []
        if self.by_class is None:
            self.bars_.append(ax.bar(x, self.frequencies, color="0.45"))
        else:
            colours = plt.get_cmap(cmap)
            bottom = np.zeros(n)
            for i, (row, label) in enumerate(zip(self.by_class, self.classes)):
                self.bars_.append(ax.bar(x, row, bottom=bottom, label=plain(label),
                                         color=colours(i % colours.N)))
                bottom += row
        ax.axhline(1.0 / n, color="k", ls="--", lw=1, label=f"uniform 1/N = 1/{n}")
        ax.set_ylim(0, 1.08 * max(float(self.frequencies.max(initial=0.0)), 1.0 / n))
        ax.set_xticks(x)
        ax.set_xlabel("cell")
        ax.set_ylabel("win frequency")
        f = self.frequencies[self.frequencies > 0]
        ratio = f.max() / f.min() if len(f) else float("nan")
        ax.set_title(f"Codebook use: {n} cells, largest / smallest win frequency "
                     f"{ratio:.1f}", fontsize=10)
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
        fig.tight_layout()
        self.ax_, self.figure_ = ax, fig
        return self
