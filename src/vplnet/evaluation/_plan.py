"""The plan of a sweep: grid points -> configurations, each with its estimator."""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass
from typing import Any

import numpy as np
from sklearn.base import clone

from vplnet.evaluation._baselines import baselines as make_baselines
from vplnet.evaluation._results import GRID_KEYS, PLAIN_PCA, row_key
from vplnet.features import WindowDescriptor

__all__ = ["FIG8_GRID", "SweepTask", "grid_points", "json_value", "plan"]

#: The grid of the paper's Fig. 8: N_VQ = 1..14 against N_PCA = 4, 6, 8, 12 (N_LLM = 20).
FIG8_GRID: dict[str, tuple] = {"n_vq": tuple(range(1, 15)), "n_pca": (4, 6, 8, 12),
                               "n_llm": (20,)}


@dataclass
class SweepTask:
    """One configuration of a sweep: its row's identity and the unfitted estimator.

    Attributes
    ----------
    label, model : str
        As in :class:`ResultRow`.
    n_vq, n_pca, n_llm : int or None
        The VPL's parameters; None for a baseline.
    params : dict
        The estimator's other parameters, as JSON values.
    estimator : estimator object
        What every fold of the configuration clones and fits.
    """

    label: str
    model: str
    n_vq: Any
    n_pca: Any
    n_llm: Any
    params: dict
    estimator: Any

    @property
    def key(self):
        """What identifies the configuration (as :attr:`ResultRow.key`)."""
        return row_key(self.label, self.n_vq, self.n_pca, self.n_llm, self.params)


def json_value(name, v, *, strict=True):
    """`v` as a JSON value (tuples as lists); else ValueError, or with ``strict=False``
    its ``repr`` (a parameter of the base estimator that JSON cannot hold)."""
    if isinstance(v, np.generic):
        v = v.item()
    if v is None or isinstance(v, (bool, int, float, str)):
        return v
    if isinstance(v, (list, tuple)):
        return [json_value(name, x, strict=strict) for x in v]
    if isinstance(v, WindowDescriptor):  # a descriptor is its JSON parameters
        return v.to_dict()
    if not strict:
        return repr(v)
    raise ValueError(f"grid parameter {name!r}: value {v!r} is a {type(v).__name__}; a "
                     "sweep takes int, float, str, bool, None or lists of them (stored as "
                     "JSON).")


def grid_points(grid):
    """The list of parameter dicts of `grid` (a dict of lists, or a list of such dicts)."""
    if isinstance(grid, dict):
        grid = [grid]
    if not isinstance(grid, (list, tuple)) or not grid:
        raise ValueError(f"grid={grid!r} should be a dict of parameter -> list of values, "
                         "or a non-empty list of such dicts.")
    points = []
    for g in grid:
        if not isinstance(g, dict) or not g:
            raise ValueError(f"grid entry {g!r} should be a non-empty dict of parameter -> "
                             "list of values.")
        keys = [k for k in g if k != "n_vq"] + (["n_vq"] if "n_vq" in g else [])
        values = []
        for k in keys:
            v = g[k]
            if isinstance(v, (str, bytes)) or not hasattr(v, "__iter__"):
                raise ValueError(f"grid parameter {k!r}: {v!r} should be a list of values.")
            v = list(v)
            for x in v:
                json_value(k, x)
            if not v:
                raise ValueError(f"grid parameter {k!r} has no values.")
            values.append(v)
        points += [dict(zip(keys, combo)) for combo in itertools.product(*values)]
    return points


def plan(estimator, grid, baselines, random_state):
    """The configurations of a sweep, in row order, each once.

    Parameters
    ----------
    estimator : estimator
        The unfitted classifier whose parameters the grid sets.
    grid : dict or list of dict
        See :func:`~vplnet.evaluation.sweep`.
    baselines : bool
        Add the plain-PCA point (N_VQ = 1) of every curve that lacks it, first, and the
        baselines of :func:`~vplnet.evaluation.baselines` on the estimator's descriptor,
        last.
    random_state : int or None
        Seed of the baselines.

    Returns
    -------
    list of SweepTask

    Raises
    ------
    ValueError
        A bad grid: not a dict of lists, an unknown parameter, a value JSON cannot hold or
        a grid point the estimator refuses.
    """
    base = estimator.get_params(deep=False)
    configs, seen = [], set()

    def add(cfg):
        if cfg.key not in seen:
            seen.add(cfg.key)
            configs.append(cfg)

    points = grid_points(grid)
    for p in points:
        unknown = sorted(set(p) - set(base))
        if unknown:
            raise ValueError(
                f"grid parameter {unknown[0]!r} is not a parameter of "
                f"{type(estimator).__name__}; expected some of {sorted(base)}.")
    if baselines:
        # plain PCA (N_VQ = 1) for every curve that lacks it, as the paper's Fig. 8 has it
        def rest_key(p):
            return json.dumps({k: json_value(k, v) for k, v in p.items() if k != "n_vq"},
                              sort_keys=True)

        have = {rest_key(p) for p in points if p.get("n_vq", base.get("n_vq")) == 1}
        extra = []
        for p in points:
            rest = {k: v for k, v in p.items() if k != "n_vq"}
            s = rest_key(p)
            if s not in have:
                have.add(s)
                extra.append({**rest, "n_vq": 1})
        points = extra + points
    for p in points:
        est = clone(estimator).set_params(**p)
        if hasattr(est, "_validate_params"):
            try:
                est._validate_params()
            except (ValueError, TypeError) as exc:
                raise ValueError(f"grid point {p}: {exc}") from None
        params = {k: json_value(k, v, strict=False)
                  for k, v in est.get_params(deep=False).items()}
        n_vq, n_pca, n_llm = (params.pop(k, None) for k in GRID_KEYS)
        add(SweepTask(PLAIN_PCA if n_vq == 1 else "VPL", "VPL", n_vq, n_pca, n_llm, params,
                    est))
    if baselines:
        # the baselines see what the swept VPL sees: the same descriptor stage
        for label, est in make_baselines(random_state=random_state,
                                         descriptor=base.get("descriptor")).items():
            if label == PLAIN_PCA:
                continue  # the grid's N_VQ = 1 rows
            add(SweepTask(label, "baseline", None, None, None,
                        {"random_state": json_value("random_state", random_state),
                         "descriptor": json_value("descriptor", base.get("descriptor"),
                                                   strict=False)}, est))
    return configs


# ----------------------------------------------------------------------------------------
