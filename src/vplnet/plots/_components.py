"""Pictures of a fitted VPL's second stage: the local principal components of every cell.

The cell means and components live in the space the VQ sees (the windows' pixels, or the
descriptor's output space) and are drawn through the descriptor's ``feature_image``, as the
codebook is (:mod:`vplnet.plots._codebook`).
"""

from __future__ import annotations

import numpy as np

from vplnet.plots._common import (
    FeaturePicture,
    SaveMixin,
    cell_window_means,
    image_axes,
    image_grid,
    model_and_window,
    statement,
    suptitle,
    wants_window_means,
    window_shape_of,
    wrap_lines,
)

__all__ = ["LocalComponentsDisplay"]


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
        show_windows = wants_window_means(window_means, picture, X)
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
        text = wrap_lines(head, width_in, 9)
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
            fig, a = statement(ax, self._title(7.6)[0])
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
            suptitle(fig, title, 9)
        self.axes_, self.figure_ = axes, fig
        return self

    def _variance(self, r, k):
        if self.explained_variance is None or k >= len(self.explained_variance[r]):
            return ""
        v = float(self.explained_variance[r][k])
        if self.total_variance is not None and self.total_variance[r] > 0:
            return f": {100 * v / self.total_variance[r]:.1f} %"
        return f": var {v:.3g}"
