"""Pictures of a fitted VPL's first two stages: the reference vectors, the local principal
components of every cell, and how often each cell wins (what AEV equalises)."""

from __future__ import annotations

import numpy as np

from vplnet.plots._common import (
    grid,
    hide_unused,
    image_axes,
    image_grid,
    model_and_window,
    plain,
    pyplot,
    resolve_shape,
    scene_of,
)

__all__ = ["CodebookDisplay", "CodebookUseDisplay", "LocalComponentsDisplay"]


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


def _axes(ax, n, n_cols, image_shape, title_lines):
    """`ax` as a flat array of at least `n` Axes, or a new figure's grid."""
    if ax is None:
        n_rows, n_cols = grid(n, n_cols)
        fig, axes = image_grid(n_rows, n_cols, image_shape, title_lines=title_lines)
        return fig, np.ravel(axes)
    axes = np.ravel(np.asarray(ax, dtype=object))
    if len(axes) < n:
        raise ValueError(f"ax has {len(axes)} Axes but {n} panels are drawn; pass at least "
                         f"{n} Axes or ax=None.")
    return axes[0].figure, axes


class CodebookDisplay:
    """The VQ reference vectors as grey images, one per cell.

    Each panel shows the reference vector ``r_n`` of cell ``n`` reshaped to the window
    (``image_shape``, rows top to bottom), captioned with the cell index, the number of
    windows it wins and, where labels are given, its majority class and that class's share.
    All panels share one grey scale, so their brightness compares.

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

    Attributes
    ----------
    images_ : list of matplotlib.image.AxesImage
        One per cell, in cell order; ``images_[n].get_array()`` is
        ``reference_vectors[n].reshape(image_shape)``.
    axes_ : ndarray of matplotlib Axes
    figure_ : matplotlib Figure
    """

    def __init__(self, reference_vectors, image_shape, counts, majority=None,
                 majority_share=None):
        self.reference_vectors = np.asarray(reference_vectors)
        self.image_shape = tuple(image_shape)
        self.counts = np.asarray(counts)
        self.majority = None if majority is None else list(majority)
        self.majority_share = None if majority_share is None else np.asarray(majority_share)

    @classmethod
    def from_estimator(cls, estimator, X=None, y=None, *, image_shape=None, ax=None,
                       n_cols=6):
        """Draw the codebook of a fitted VPL.

        Parameters
        ----------
        estimator : VPLClassifier, HandCameraClassifier, or str / path
            A fitted model, or a model file (its stored window gives the image shape).
        X : array-like of shape (n_samples, n_features), optional
            Windows (normally the training windows) whose best-match cells are counted;
            without it the training counts ``cell_sizes_`` are shown.
        y : array-like, optional
            Labels of `X` (a target table or 1-D class labels), for the majority class (of
        tied classes, the first in sorted order).
        image_shape : (int, int), optional
            (height, width); default the model file's window, else (59, 81).
        ax : array of Axes, optional
            At least ``n_cells_`` Axes to draw in; default a new figure.
        n_cols : int, default=6
            Panels per row of a new figure.

        Returns
        -------
        display : CodebookDisplay
        """
        model, window = model_and_window(estimator)
        refs = np.asarray(model.reference_vectors_)
        shape = resolve_shape(refs.shape[1], image_shape, window)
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
        return cls(refs, shape, counts, majority, share).plot(ax=ax, n_cols=n_cols)

    def plot(self, *, ax=None, n_cols=6, cmap="gray"):
        """Draw the panels.

        Parameters
        ----------
        ax : array of Axes, optional
            At least one Axes per cell; default a new figure.
        n_cols : int, default=6
        cmap : str, default="gray"

        Returns
        -------
        self : CodebookDisplay
        """
        n = len(self.reference_vectors)
        fig, axes = _axes(ax, n, n_cols, self.image_shape,
                          1 if self.majority is None else 2)
        lo, hi = float(np.min(self.reference_vectors)), float(np.max(self.reference_vectors))
        self.images_ = []
        for c in range(n):
            a = axes[c]
            im = a.imshow(self.reference_vectors[c].reshape(self.image_shape), cmap=cmap,
                          vmin=lo, vmax=hi, interpolation="nearest")
            image_axes(a)
            caption = f"cell {c}: {int(self.counts[c])} won"
            if self.majority is not None:
                caption += (f"\n{plain(self.majority[c])} "
                            f"({100 * self.majority_share[c]:.0f} %)"
                            if self.majority[c] else "\n(none)")
            a.set_title(caption, fontsize=8)
            self.images_.append(im)
        hide_unused(axes, n)
        if ax is None:
            fig.suptitle(f"VQ reference vectors ({n} cells)", fontsize=10)
        self.axes_, self.figure_ = axes, fig
        return self


class LocalComponentsDisplay:
    """Every cell's mean and its local principal components as images.

    One row per cell: the cell's mean window (grey), then its principal components in
    order, each in a signed colour map centred at 0 (red positive, blue negative, its own
    symmetric scale), captioned with the variance it explains: the share of the cell's
    total variance when the cell's windows are given, else the variance itself.

    Parameters
    ----------
    means : ndarray of shape (n_cells, n_features)
    components : list of ndarray of shape (q_c, n_features)
        The components of each cell (``q_c`` may be 0).
    image_shape : (int, int)
    explained_variance : list of ndarray of shape (q_c,), optional
    total_variance : ndarray of shape (n_cells,), optional
        Total variance of each cell's windows (sum over pixels).
    cells : sequence of int, optional
        The cell index of each row (default 0, 1, ...).

    Attributes
    ----------
    mean_images_ : list of AxesImage
        One per row.
    component_images_ : list of list of AxesImage
        ``component_images_[r][k]`` shows component ``k`` of the cell of row ``r``.
    axes_ : ndarray of shape (n_rows, 1 + max q) of Axes
    figure_ : matplotlib Figure
    """

    def __init__(self, means, components, image_shape, explained_variance=None,
                 total_variance=None, cells=None):
        self.means = np.asarray(means)
        self.components = [np.asarray(c) for c in components]
        self.image_shape = tuple(image_shape)
        self.explained_variance = (None if explained_variance is None
                                   else [np.asarray(v) for v in explained_variance])
        self.total_variance = None if total_variance is None else np.asarray(total_variance)
        self.cells = list(range(len(self.means))) if cells is None else [int(c) for c in cells]

    @classmethod
    def from_estimator(cls, estimator, X=None, *, cells=None, n_components=None,
                       image_shape=None, ax=None):
        """Draw the local PCA nets of a fitted VPL.

        Parameters
        ----------
        estimator : VPLClassifier, HandCameraClassifier, or str / path
        X : array-like of shape (n_samples, n_features), optional
            The training windows: with them, each caption gives the share of its cell's
            variance.
        cells : sequence of int, optional
            Which cells to show (default all).
        n_components : int, optional
            Show at most this many components per cell (default all).
        image_shape : (int, int), optional
        ax : 2-D array of Axes, optional
            Shape at least (len(cells), 1 + n_components).

        Returns
        -------
        display : LocalComponentsDisplay
        """
        model, window = model_and_window(estimator)
        n_features = model.reference_vectors_.shape[1]
        shape = resolve_shape(n_features, image_shape, window)
        all_cells = range(model.n_cells_)
        cells = list(all_cells) if cells is None else [int(c) for c in cells]
        bad = [c for c in cells if c not in all_cells]
        if bad:
            raise ValueError(f"cells={bad} are not cells of the model; it has cells 0.."
                             f"{model.n_cells_ - 1}.")
        if n_components is not None and (int(n_components) != n_components
                                         or n_components < 1):
            raise ValueError(f"n_components={n_components!r} should be a positive int.")
        assigned = None if X is None else model.features(X)[0]
        Xa = None if X is None else np.asarray(X, dtype=np.float64)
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
            if Xa is not None:
                Xc = Xa[assigned == c]
                tv.append(float(Xc.var(axis=0, ddof=1).sum()) if len(Xc) > 1 else 0.0)
        return cls(means, comps, shape, ev, None if Xa is None else tv, cells).plot(ax=ax)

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
        n_cols = 1 + max((len(c) for c in self.components), default=0)
        if ax is None:
            fig, axes = image_grid(n_rows, n_cols, self.image_shape, title_lines=1,
                                   panel_width=1.6)
        else:
            axes = np.asarray(ax, dtype=object)
            if axes.ndim != 2 or axes.shape[0] < n_rows or axes.shape[1] < n_cols:
                raise ValueError(f"ax should be a 2-D array of at least {n_rows} x {n_cols} "
                                 f"Axes, got shape {axes.shape}.")
            fig = axes[0, 0].figure
        self.mean_images_, self.component_images_ = [], []
        for r in range(n_rows):
            a = axes[r, 0]
            self.mean_images_.append(a.imshow(self.means[r].reshape(self.image_shape),
                                              cmap=mean_cmap, interpolation="nearest"))
            image_axes(a)
            a.set_title(f"cell {self.cells[r]}: mean", fontsize=7)
            row = []
            for k, comp in enumerate(self.components[r]):
                a = axes[r, 1 + k]
                m = float(np.max(np.abs(comp))) or 1.0
                row.append(a.imshow(comp.reshape(self.image_shape), cmap=cmap, vmin=-m,
                                    vmax=m, interpolation="nearest"))
                image_axes(a)
                a.set_title(f"PC{k + 1}{self._variance(r, k)}", fontsize=7)
            self.component_images_.append(row)
            for k in range(1 + len(self.components[r]), n_cols):
                axes[r, k].set_visible(False)
        if ax is None:
            fig.suptitle("Local principal components per cell (red +, blue -, each "
                         "scaled to its largest |weight|)", fontsize=9)
        self.axes_, self.figure_ = axes, fig
        return self

    def _variance(self, r, k):
        if self.explained_variance is None or k >= len(self.explained_variance[r]):
            return ""
        v = float(self.explained_variance[r][k])
        if self.total_variance is not None and self.total_variance[r] > 0:
            return f": {100 * v / self.total_variance[r]:.1f} %"
        return f": var {v:.3g}"


class CodebookUseDisplay:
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
