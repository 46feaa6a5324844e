"""Examples of the misrecognised windows, with the true and predicted labels and the margin."""

from __future__ import annotations

import numpy as np

from vplnet.plots._common import (
    SaveMixin,
    grid,
    hide_unused,
    image_axes,
    image_grid,
    model_and_window,
    plain,
    resolve_shape,
    row_labels,
)

__all__ = ["ErrorExamplesDisplay"]


def _margin(channels):
    if channels.shape[1] < 2:
        return np.full(len(channels), np.inf)
    top2 = np.partition(channels, -2, axis=1)[:, -2:]
    return (top2[:, 1] - top2[:, 0]).astype(float)


def _spread(wrong, labels, k):
    """At most `k` of the rows `wrong`, taken in turn from each label, in row order."""
    if len(wrong) <= k:
        return wrong
    queues = [list(wrong[labels == lab]) for lab in dict.fromkeys(labels.tolist())]
    chosen = []
    while len(chosen) < k:
        for q in queues:
            if q and len(chosen) < k:
                chosen.append(q.pop(0))
    return np.sort(np.array(chosen, dtype=int))


class ErrorExamplesDisplay(SaveMixin):
    """The windows a classifier got wrong, as grey images captioned true -> predicted.

    A window counts as wrong when its predicted label differs from the true one: for a
    target table, the gesture, or the object and its stability (``"cube/stable"``), so an
    object recognised with the wrong stability is an error too.  The caption gives the row
    index, ``true -> predicted`` and the margin (best minus second-best scene channel; small
    means the net nearly decided otherwise) where it is known.

    Parameters
    ----------
    windows : ndarray of shape (n_shown, n_features)
        The misrecognised windows to show.
    image_shape : (int, int)
    indices : ndarray of int
        Row index of every misrecognised window of the input (all of them, not only the
        shown ones).
    true_labels, pred_labels : sequence of str
        Labels of the shown windows.
    margins : ndarray of shape (n_shown,), optional
    shown : ndarray of int, optional
        Row index of each of `windows` (default the first ``len(windows)`` of `indices`).

    Attributes
    ----------
    shown_ : ndarray of int
        Row indices of the windows drawn, in order (default the first ``len(windows)``
        of `indices`; :meth:`from_predictions` takes them in turn from each true class).
    images_ : list of AxesImage
        ``images_[k].get_array()`` is ``windows[k].reshape(image_shape)``.
    axes_ : ndarray of Axes
    figure_ : matplotlib Figure
    """

    def __init__(self, windows, image_shape, indices, true_labels, pred_labels, margins=None,
                 shown=None):
        self.windows = np.asarray(windows)
        self.image_shape = tuple(image_shape)
        self.indices = np.asarray(indices, dtype=int)
        self.true_labels = list(true_labels)
        self.pred_labels = list(pred_labels)
        self.margins = None if margins is None else np.asarray(margins, dtype=float)
        self.shown_ = (self.indices[:len(self.windows)] if shown is None
                       else np.asarray(shown, dtype=int))

    @classmethod
    def from_predictions(cls, X, y_true, y_pred, *, margin=None, image_shape=None,
                         max_examples=24, ax=None, n_cols=8):
        """Draw the misrecognised windows of a prediction.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            The windows that were predicted.
        y_true, y_pred : target tables or 1-D labels
        margin : array-like of shape (n_samples,), optional
            The margin of every prediction (e.g. :attr:`vplnet.nets.Recognition.margin`).
        image_shape : (int, int), optional
            Default (59, 81) for 4779-pixel windows.
        max_examples : int, default=24
            Show at most this many; when there are more errors, they are taken in turn
            from each true class (so every class's errors show), then drawn in row
            order.  `indices` lists all.
        ax : array of Axes, optional
        n_cols : int, default=8

        Returns
        -------
        display : ErrorExamplesDisplay
        """
        X = np.asarray(X)
        if X.ndim != 2:
            raise ValueError(f"X has shape {X.shape}; expected (n_samples, n_features).")
        t, p = row_labels(y_true), row_labels(y_pred)
        if not len(t) == len(p) == len(X):
            raise ValueError(f"X, y_true and y_pred have {len(X)}, {len(t)} and {len(p)} rows; "
                             "they must match.")
        if int(max_examples) != max_examples or max_examples < 0:
            raise ValueError(f"max_examples={max_examples!r} should be an int >= 0.")
        if margin is not None:
            margin = np.asarray(margin, dtype=float)
            if margin.shape != (len(X),):
                raise ValueError(f"margin has shape {margin.shape}; expected ({len(X)},).")
        shape = resolve_shape(X.shape[1], image_shape)
        wrong = np.flatnonzero(t != p)
        shown = _spread(wrong, t[wrong], int(max_examples))
        return cls(X[shown], shape, wrong, t[shown], p[shown],
                   None if margin is None else margin[shown], shown=shown
                   ).plot(ax=ax, n_cols=n_cols)

    @classmethod
    def from_estimator(cls, estimator, X, y, *, image_shape=None, max_examples=24, ax=None,
                       n_cols=8):
        """Predict ``X`` with a fitted VPL and draw the windows it gets wrong.

        Parameters
        ----------
        estimator : VPLClassifier, HandCameraClassifier, or str / path
            A fitted model or a model file (its window gives the image shape).
        X : array-like of shape (n_samples, n_features)
        y : target table (HandCameraClassifier) or 1-D labels (VPLClassifier)
        image_shape, max_examples, ax, n_cols
            As in :meth:`from_predictions`.

        Returns
        -------
        display : ErrorExamplesDisplay
        """
        model, window = model_and_window(estimator)
        X = np.asarray(X)
        if hasattr(model, "recognise"):
            r = model.recognise(X)
            y_pred, margin = r.table(), r.margin
        else:
            y_pred = model.predict(X)
            margin = _margin(model.channel_outputs(X))
        shape = resolve_shape(X.shape[1], image_shape, window)
        return cls.from_predictions(X, y, y_pred, margin=margin, image_shape=shape,
                                    max_examples=max_examples, ax=ax, n_cols=n_cols)

    def plot(self, *, ax=None, n_cols=8, cmap="gray"):
        """Draw the windows.

        Parameters
        ----------
        ax : array of Axes, optional
        n_cols : int, default=8
        cmap : str, default="gray"

        Returns
        -------
        self : ErrorExamplesDisplay
        """
        n = len(self.windows)
        if ax is None:
            n_rows, cols = grid(max(n, 1), n_cols)
            fig, axes = image_grid(n_rows, cols, self.image_shape, title_lines=2)
            axes = np.ravel(axes)
        else:
            axes = np.ravel(np.asarray(ax, dtype=object))
            if len(axes) < n:
                raise ValueError(f"ax has {len(axes)} Axes but {n} windows are drawn.")
            fig = axes[0].figure
        self.images_ = []
        lo = float(self.windows.min()) if n else 0.0
        hi = float(self.windows.max()) if n else 1.0
        for k in range(n):
            a = axes[k]
            self.images_.append(a.imshow(self.windows[k].reshape(self.image_shape), cmap=cmap,
                                         vmin=lo, vmax=hi, interpolation="nearest"))
            image_axes(a)
            caption = (f"#{self.shown_[k]}: {plain(self.true_labels[k])}\n-> "
                       f"{plain(self.pred_labels[k])}")
            if self.margins is not None and np.isfinite(self.margins[k]):
                caption += f" (m {self.margins[k]:.2f})"
            a.set_title(caption, fontsize=7)
        if n == 0:
            axes[0].text(0.5, 0.5, "no errors", ha="center", va="center",
                         transform=axes[0].transAxes)
            axes[0].set_axis_off()
            hide_unused(axes, 1)
        else:
            hide_unused(axes, n)
        if ax is None:
            more = len(self.indices) - n
            fig.suptitle(f"Misrecognised windows: {len(self.indices)}"
                         + (f" ({n} shown, spread over the true classes)" if more > 0 else "")
                         + "; caption: row, true -> predicted"
                         + (" (m: margin)" if self.margins is not None else ""), fontsize=9)
        self.axes_, self.figure_ = axes, fig
        return self
