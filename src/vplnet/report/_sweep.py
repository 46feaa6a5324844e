"""The sweep part of a report: a results file read through the sweep's own reader, and its
Fig. 8 pictures."""

from __future__ import annotations

import math
from pathlib import Path

from vplnet.evaluation import SweepResult
from vplnet.plots import SweepDisplay

__all__ = ["read_sweep", "sweep_figures"]


def read_sweep(path) -> SweepResult:
    """A sweep results file, as :meth:`vplnet.evaluation.SweepResult.from_file` reads it.

    Parameters
    ----------
    path : str or path-like
        A file written by ``vplnet sweep`` (:class:`vplnet.evaluation.SweepResult`, CSV or
        JSON), or any CSV with the columns ``model, n_vq, n_pca, n_llm, scene,
        stability`` (rates in [0, 1]; empty ``n_*`` cells for a baseline; ``plain=True``
        of the reader).

    Returns
    -------
    SweepResult
        Its rows (:class:`vplnet.evaluation.ResultRow`); ``meta == {"plain": True}`` for a
        plain CSV.

    Raises
    ------
    ValueError
        A missing or unreadable file, missing columns, or a bad value, naming the file,
        the line and the column.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"sweep results file {path} does not exist or is not a file")
    return SweepResult.from_file(path, plain=True)


def sweep_figures(result, source):
    """The Fig. 8 pictures (scene, then stability) of a sweep: ``[(metric, display),
    ...]`` and the notes on what could not be drawn."""
    out, notes = [], []
    for metric in ("scene", "stability"):
        try:
            if result.meta.get("plain"):
                disp = _plain_display(result.rows, metric, source)
            else:
                disp = SweepDisplay.from_results(result, metric=metric)
        except ValueError as exc:
            notes.append(f"sweep {source}: no {metric} curves ({exc})")
            continue
        out.append((metric, disp))
    return out, notes


def _plain_display(rows, metric, source):
    """Fig. 8 of a plain CSV of rates: one curve per (N_PCA, N_LLM) of the VPL rows, the
    other rows as baselines, titled with the file's name."""
    vpl = [r for r in rows if r.model == "VPL" and r.n_vq is not None
           and not math.isnan(getattr(r, metric))]
    if not vpl:
        raise ValueError(f"no VPL row with a {metric} rate")
    keys = sorted({(r.n_pca, r.n_llm) for r in vpl}, key=str)
    one_llm = len({k[1] for k in keys}) == 1
    curves = {}
    for k in keys:
        pts = sorted((r for r in vpl if (r.n_pca, r.n_llm) == k), key=lambda r: r.n_vq)
        label = f"N_PCA={k[0]}" + ("" if one_llm else f", N_LLM={k[1]}")
        curves[label] = ([r.n_vq for r in pts], [getattr(r, metric) for r in pts])
    base = {r.label: getattr(r, metric) for r in rows
            if r.model != "VPL" and not math.isnan(getattr(r, metric))}
    what = "Fig. 8" if metric == "scene" else "stability rate"
    return SweepDisplay(curves, base, metric=metric,
                        title=f"{what}: {Path(source).name}").plot()
