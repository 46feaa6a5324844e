"""The paper's Fig. 8: recognition rate against N_VQ, one curve per N_PCA, from a sweep."""

from __future__ import annotations

import json
import math
import os

import numpy as np

from vplnet.evaluation import SweepResult
from vplnet.plots._common import SaveMixin, pyplot

__all__ = ["SweepDisplay"]

_METRICS = {"scene": "gesture + object recognition rate (%)",
            "stability": "stability rate (%)",
            "gesture": "gesture recognition rate (%)",
            "object": "object recognition rate (%)"}
_PROTOCOLS = {"loo": "leave-one-out", "stratified": "{k}-fold stratified",
              "group": "{k}-fold by group", "view": "view split"}


def _curve_key(row):
    return (row.n_pca, row.n_llm, json.dumps(row.params, sort_keys=True))


def _curve_label(key, keys):
    n_pca, n_llm, params = key
    parts = [f"N_PCA={n_pca}"]
    if len({k[1] for k in keys}) > 1:
        parts.append(f"N_LLM={n_llm}")
    if len({k[2] for k in keys}) > 1:
        mine = json.loads(params)
        varying = sorted({name for k in keys for name, v in json.loads(k[2]).items()
                          if any(json.loads(o[2]).get(name) != v for o in keys)})
        parts += [f"{name}={mine.get(name)}" for name in varying]
    return ", ".join(parts)


# The curves: solid, a colour of matplotlib's cycle and a marker each, the two cycles of
# coprime lengths (10 and 9; "*" is the best point's), so that no two of the first 90
# curves look alike.  The baselines: no marker, never solid, a grey of their own (evenly
# spaced from near-black to mid-grey over however many there are) and one of three dash
# styles in turn, so that neighbours in the legend differ in both and no two baselines
# share (colour, style, marker).
_CURVE_MARKERS = "osD^v<>ph"
_BASELINE_STYLES = ("--", ":", "-.")


def _curve_style(i):
    """``(colour, marker)`` of the ``i``-th curve."""
    return f"C{i % 10}", _CURVE_MARKERS[i % len(_CURVE_MARKERS)]


def _baseline_style(i, n):
    """``(colour, linestyle)`` of the ``i``-th of ``n`` baselines: distinct greys."""
    grey = 0.1 + 0.5 * i / (n - 1) if n > 1 else 0.1
    return f"{grey:.4f}", _BASELINE_STYLES[i % len(_BASELINE_STYLES)]


class SweepDisplay(SaveMixin):
    """The paper's Fig. 8 from a sweep: a rate against N_VQ, one curve per N_PCA.

    Build it with :meth:`from_results`; :meth:`plot` draws it (and returns itself), with
    the baselines as labelled horizontal lines and the best VPL configuration marked.
    Matplotlib is imported only when drawing (``pip install "vplnet[plot]"``).

    Parameters
    ----------
    curves : dict of str to (ndarray, ndarray)
        Curve label (e.g. ``"N_PCA=8"``) -> (N_VQ values, rates in [0, 1]), in plot order.
    baselines : dict of str to float
        Baseline label -> rate in [0, 1].
    metric : str, default="scene"
        Which rate: ``"scene"`` (the paper's Fig. 8), ``"stability"``, ``"gesture"``,
        ``"object"``; names the y axis.
    title : str, optional
        Axes title.
    best : (str, int, float), optional
        Curve label, N_VQ and rate of the point to mark as the best configuration.

    Attributes
    ----------
    figure_ : matplotlib Figure
    ax_ : matplotlib Axes
    lines_ : dict of str to matplotlib Line2D
        The curves, by label.
    baseline_lines_ : dict of str to matplotlib Line2D
        The baselines' horizontal lines, by label.

    Examples
    --------
    >>> from vplnet.data import make_hand_camera_set
    >>> from vplnet.evaluation import sweep
    >>> from vplnet.plots import SweepDisplay
    >>> d = make_hand_camera_set(24, 15, random_state=0)
    >>> r = sweep(d.X, d.targets, grid={"n_vq": [1, 2], "n_pca": [4, 6]},
    ...           protocol="stratified", n_splits=3)
    >>> disp = SweepDisplay.from_results(r)
    >>> sorted(disp.lines_)
    ['N_PCA=4', 'N_PCA=6']
    """

    def __init__(self, curves, baselines=None, *, metric="scene", title=None, best=None):
        if metric not in _METRICS:
            raise ValueError(f"metric={metric!r} is unknown; expected one of {list(_METRICS)}.")
        self.curves = {str(k): (np.asarray(x, dtype=float), np.asarray(y, dtype=float))
                       for k, (x, y) in dict(curves).items()}
        self.baselines = {str(k): float(v) for k, v in dict(baselines or {}).items()}
        self.metric = metric
        self.title = title
        self.best = best

    @classmethod
    def from_results(cls, result, *, metric="scene", ax=None, title=None):
        """Draw Fig. 8 from a sweep result (or its results file).

        Parameters
        ----------
        result : SweepResult or str or path-like
            What :func:`vplnet.evaluation.sweep` returned, or a results file it wrote.
        metric : {"scene", "stability", "gesture", "object"}, default="scene"
            The rate on the y axis; ``"scene"`` (gesture + object) is the paper's Fig. 8.
        ax : matplotlib Axes, optional
            Where to draw; default a new figure.
        title : str, optional
            Default: the metric, the protocol and the data.

        Returns
        -------
        SweepDisplay
            Drawn (``figure_``, ``ax_``, ``lines_`` set).

        Raises
        ------
        ValueError
            No VPL rows with a finite `metric` (e.g. ``"stability"`` on a set without
            stability labels), or an unknown `metric`.
        """
        if metric not in _METRICS:
            raise ValueError(f"metric={metric!r} is unknown; expected one of {list(_METRICS)}.")
        if isinstance(result, (str, os.PathLike)):
            result = SweepResult.from_file(result)
        rows = [r for r in result.vpl_rows if not math.isnan(getattr(r, metric))]
        if not rows:
            raise ValueError(f"the sweep has no VPL row with a {metric} rate to plot "
                             f"({len(result.vpl_rows)} VPL rows, all NaN or none).")
        groups = {}
        for r in rows:
            groups.setdefault(_curve_key(r), []).append(r)
        keys = sorted(groups, key=lambda k: (k[0], k[1], k[2]))
        curves = {}
        for k in keys:
            pts = sorted(groups[k], key=lambda r: r.n_vq)
            curves[_curve_label(k, keys)] = ([r.n_vq for r in pts],
                                             [getattr(r, metric) for r in pts])
        baselines = {r.label: getattr(r, metric) for r in result.baseline_rows
                     if not math.isnan(getattr(r, metric))}
        best_row = result.best(metric)
        best = (_curve_label(_curve_key(best_row), keys), best_row.n_vq,
                getattr(best_row, metric))
        if title is None:
            title = cls._default_title(result, metric)
        return cls(curves, baselines, metric=metric, title=title, best=best).plot(ax=ax)

    @staticmethod
    def _default_title(result, metric):
        meta = result.meta
        proto = _PROTOCOLS.get(meta.get("protocol"), str(meta.get("protocol")))
        proto = proto.format(k=meta.get("n_splits"))
        n = result.rows[0].n_windows if result.rows else meta.get("n_windows_total")
        data = f"{meta['data']} ({n} windows)" if meta.get("data") else f"{n} windows"
        what = "Fig. 8" if metric == "scene" else f"{metric} rate"
        return f"{what}: {proto}\n{data}"

    def plot(self, ax=None):
        """Draw the curves, the baselines and the best point.

        Parameters
        ----------
        ax : matplotlib Axes, optional
            Default: a new figure of 7 x 4.5 inches.

        Returns
        -------
        self : SweepDisplay
        """
        plt = pyplot()
        if ax is None:
            fig, ax = plt.subplots(figsize=(7.5, 4.8), layout="constrained")
        else:
            fig = ax.figure
        self.lines_ = {}
        for i, (label, (x, y)) in enumerate(self.curves.items()):
            color, marker = _curve_style(i)
            (line,) = ax.plot(x, 100.0 * y, color=color, marker=marker, markersize=4.5,
                              linestyle="-", linewidth=1.5, label=label)
            self.lines_[label] = line
        self.baseline_lines_ = {}
        x_all = np.concatenate([x for x, _ in self.curves.values()]) if self.curves \
            else np.array([1.0])
        ranked = sorted(self.baselines.items(), key=lambda kv: -kv[1])
        for i, (label, v) in enumerate(ranked):
            color, style = _baseline_style(i, len(ranked))
            line = ax.axhline(100.0 * v, color=color, linestyle=style, linewidth=1.1,
                              label=f"{label}: {100 * v:.1f} %")
            self.baseline_lines_[label] = line
        if self.best is not None:
            _, bx, by = self.best
            ax.plot([bx], [100.0 * by], marker="*", markersize=14, color="gold",
                    markeredgecolor="black", linestyle="none", zorder=5,
                    label=f"best VPL: N_VQ={bx}, {self.best[0]}: {100 * by:.1f} %")
        ticks = np.unique(x_all)
        ax.set_xticks(ticks if len(ticks) <= 20 else ticks[:: int(np.ceil(len(ticks) / 20))])
        ax.set_xlim(ticks.min() - 0.5, ticks.max() + 0.5)
        ax.set_xlabel("N_VQ (reference vectors; 1 = plain PCA)")
        ax.set_ylabel(_METRICS[self.metric])
        ax.grid(True, alpha=0.3)
        if self.title:
            ax.set_title(self.title, fontsize=10)
        ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=8, frameon=False)
        self.figure_, self.ax_ = fig, ax
        return self
