"""Pictures of a fitted VPL's first stage: the reference vectors, and how often each cell
wins (what AEV equalises).

The reference vectors and cell means live in the space the VQ sees: the windows' pixels for
a model on raw windows (the paper), else the output space of the model's descriptor.  They
are drawn through the descriptor's ``feature_image`` (HOG vectors as orientation glyphs),
which knows its layout; the plots do not.  Beside such pictures, where windows are given,
the mean of each cell's windows in pixels shows what the cell looks like.  A descriptor
without a picture of its space is stated as such in the figure.
"""

from __future__ import annotations

import numpy as np

from vplnet.plots._common import (
    FeaturePicture,
    SaveMixin,
    cell_window_means,
    cells_and_labels,
    grid,
    hide_unused,
    image_axes,
    image_grid,
    model_and_window,
    panel_axes,
    plain,
    pyplot,
    statement,
    suptitle,
    wants_window_means,
    window_shape_of,
    wrap_lines,
)

__all__ = ["CodebookDisplay", "CodebookUseDisplay"]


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
        cells, labels = cells_and_labels(model, X, y)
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
                 if wants_window_means(window_means, picture, X) else None)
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
        text = wrap_lines(head, width_in, 9)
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
            fig, a = statement(ax, self._title(n, 7.6)[0])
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
            fig, axes = panel_axes(ax, k * n, n_cols, self.image_shape, title_lines)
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
            suptitle(fig, title, 10)
        self.axes_, self.figure_ = axes, fig
        return self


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
        cells, labels = cells_and_labels(model, X, y)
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
