"""Parameter sweeps: the paper's Fig. 8 grid (N_VQ x N_PCA) and any other, with baselines.

A sweep runs one protocol (leave-one-out, stratified k-fold, group k-fold, view split) for
every configuration of a grid of :class:`vplnet.HandCameraClassifier` parameters and for the
baselines of :func:`vplnet.evaluation.baselines` (the plan, :mod:`._plan`), and scores each
as :func:`vplnet.evaluation.task_report` does.  The unit of work is one (configuration, fold)
fit on the fold runner (:func:`~vplnet.evaluation._runner.run_folds`), so the folds of all
configurations share the workers: joblib on one machine, or a Dask distributed cluster
(``scheduler="tcp://HOST:PORT"``).  Every fit is seeded by the configuration alone and runs
with one BLAS thread, so the rates do not depend on where or in which order the fits ran.

A results file (CSV or JSON, :mod:`._results`) is rewritten atomically after every finished
configuration; rerunning the same sweep on the same file skips what is done.
"""

from __future__ import annotations

import numbers
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from vplnet.data import data_checksum
from vplnet.evaluation._checks import check_int, target_table
from vplnet.evaluation._plan import FIG8_GRID, plan
from vplnet.evaluation._progress import SweepProgress
from vplnet.evaluation._protocols import PROTOCOLS, ProtocolError, make_folds
from vplnet.evaluation._results import (
    ResultRow,
    SweepResult,
    check_writable,
    config_of,
    signature_mismatch,
)
from vplnet.evaluation._runner import dask_client, run_folds
from vplnet.nets import HandCameraClassifier

__all__ = ["sweep"]


def sweep(X, targets, *, grid=None, estimator=None, protocol="loo", n_splits=5, groups=None,
          poses=None, every=4, baselines=True, n_jobs=None, scheduler=None,
          connect_timeout=10.0, results=None, resume=True, overwrite=False,
          callback: Callable[[SweepProgress], None] | None = None, random_state=0,
          blas_threads=1, data_name=None) -> SweepResult:
    """Score every configuration of a grid (and the baselines) under one protocol.

    Parameters
    ----------
    X : array-like of shape (n_samples, n_features)
        Windows.
    targets : table
        Target table (gesture, object, stability), see :func:`vplnet.parse_targets`.
    grid : dict or list of dict, default=FIG8_GRID
        Parameter name -> list of values (or a list of such dicts, concatenated), over
        the parameters of `estimator`; the paper's Fig. 8 is
        ``{"n_vq": range(1, 15), "n_pca": [4, 6, 8, 12], "n_llm": [20]}``.  Values must be
        JSON scalars (int, float, str, bool, None).
    estimator : estimator, default=HandCameraClassifier(random_state=random_state)
        The unfitted classifier whose parameters the grid sets (cloned per fit).
    protocol : {"loo", "stratified", "group", "view"}, default="loo"
        See :func:`make_splitter`; ``"stratified"`` shuffles with `random_state`, as
        ``vplnet evaluate`` does.
    n_splits, groups, poses, every
        See :func:`make_splitter`.
    baselines : bool, default=True
        Also run the baselines of :func:`baselines` (eigenspace 1-NN, raw-pixel 1-NN,
        PCA + SVM) and, for every curve of the grid without one, the plain-PCA point
        N_VQ = 1 (the paper's baseline, the left end of its Fig. 8 curves).
    n_jobs : int or None, default=None
        joblib workers for the (configuration, fold) fits; None means 1, -1 all cores.
        Ignored with `scheduler`.
    scheduler : str or distributed.Client, optional
        Run the fits on a Dask distributed cluster: its scheduler's address
        (``"tcp://HOST:PORT"``) or a connected client.  The rows equal a local run's.
    connect_timeout : float, default=10
        Seconds to wait for the scheduler.
    results : str or path-like, optional
        Results file (``.json``: JSON, else CSV), rewritten atomically after every
        finished configuration.  An existing file of the same data (checksum), protocol,
        folds and seed is resumed: its configurations are not computed again.
    resume : bool, default=True
        Resume an existing compatible `results` file; with False an existing file is an
        error unless `overwrite`.
    overwrite : bool, default=False
        Replace an existing `results` file whatever it holds.
    callback : callable, optional
        Called as ``callback(progress)`` with a :class:`SweepProgress` after each finished
        configuration, after the results file was written (an exception there stops the
        sweep; what was finished stays in the file).
    random_state : int or None, default=0
        Seed of the default estimator, of the baselines and of the stratified shuffle.
        An explicit `estimator` keeps its own ``random_state``.
    blas_threads : int or None, default=1
        BLAS threads (and threads of the compiled kernels) per fit; with 1 the rows do not
        depend on `n_jobs` or the cluster, and parallel fits do not oversubscribe cores.
    data_name : str, optional
        Free-text name of the data, stored in ``meta["data"]`` (e.g. for the plot title).

    Returns
    -------
    SweepResult

    Raises
    ------
    ValueError
        A bad grid, protocol or argument; a results file of other data, protocol, folds or
        seed (unless `overwrite`), or one that is not a sweep file.  A bad protocol
        argument is a :class:`ProtocolError`.
    FileExistsError
        `results` exists and neither `resume` nor `overwrite` is set.
    ConnectionError
        The Dask scheduler cannot be reached within `connect_timeout`.
    ImportError
        `scheduler` without dask.distributed installed (``pip install "vplnet[dask]"``).

    Examples
    --------
    >>> from vplnet.data import make_hand_camera_set
    >>> from vplnet.evaluation import sweep
    >>> d = make_hand_camera_set(24, 15, random_state=0)
    >>> r = sweep(d.X, d.targets, grid={"n_vq": [1, 2], "n_pca": [4]}, protocol="stratified",
    ...           n_splits=3, baselines=False)
    >>> [(row.n_vq, row.n_pca) for row in r.rows]
    [(1, 4), (2, 4)]
    """

    t0 = time.perf_counter()
    X, Y = _check_args(X, targets, protocol, random_state, blas_threads, groups, poses)
    if estimator is None:
        estimator = HandCameraClassifier(random_state=random_state)
    configs = plan(estimator, FIG8_GRID if grid is None else grid, baselines, random_state)
    folds = make_folds(X, Y, protocol, n_splits=n_splits, groups=groups, poses=poses,
                       every=every, random_state=random_state if protocol == "stratified"
                       else None)
    meta = _meta(X, Y, protocol, n_splits, groups, poses, every, random_state, configs,
                 data_name)
    path = None if results is None else Path(results)
    done, extra_rows = _resume(path, configs, meta, resume, overwrite)
    todo = [c for c in configs if c.key not in done]
    run = _Run(configs, done, extra_rows, meta, path, callback, t0)
    tasks = [(c.estimator, train, test) for c in todo for train, test in folds]
    if tasks:
        client = None
        if scheduler is not None:
            client = scheduler if hasattr(scheduler, "submit") else \
                dask_client(str(scheduler), connect_timeout)
        runner = run_folds(tasks, X, Y, n_jobs=n_jobs, client=client,
                           blas_threads=blas_threads)
        try:
            run.collect(runner, todo, folds, X, Y)
        finally:
            runner.close()
            if client is not None and client is not scheduler:
                client.close()
    run.save()
    return SweepResult(run.rows(), meta, computed=run.computed,
                       wall_seconds=time.perf_counter() - t0)


def _check_args(X, targets, protocol, random_state, blas_threads, groups, poses):
    """The windows and the target table, checked; ValueError naming a bad argument."""
    if protocol not in PROTOCOLS:
        raise ProtocolError(f"protocol={protocol!r} is unknown; expected one of "
                            f"{list(PROTOCOLS)}.", "protocol")
    if random_state is not None and (isinstance(random_state, bool)
                                     or not isinstance(random_state, numbers.Integral)):
        raise ValueError(f"random_state={random_state!r} should be an int or None (it is "
                         "stored in the results file).")
    if blas_threads is not None:
        check_int("blas_threads", blas_threads, 1)
    X = np.asarray(X)
    if X.ndim != 2:
        raise ValueError(f"X has shape {X.shape}; expected (n_samples, n_features).")
    Y = target_table(targets, name="targets")
    if len(Y) != len(X):
        raise ValueError(f"X has {len(X)} rows but targets has {len(Y)}; one target row per "
                         "window.")
    for name, v in (("groups", groups), ("poses", poses)):
        if v is not None and len(v) != len(X):
            raise ValueError(f"{name} has {len(v)} entries but X has {len(X)} rows.")
    return X, Y


def _meta(X, Y, protocol, n_splits, groups, poses, every, random_state, configs, data_name):
    """What a results file records of the run (see :attr:`SweepResult.meta`)."""
    checksum = data_checksum(X, Y)
    if protocol == "group":
        checksum = data_checksum(X, np.column_stack([Y, np.asarray(groups, dtype=object)]))
    elif protocol == "view":
        checksum = data_checksum(X, np.column_stack([Y, np.asarray(poses, dtype=object)]))
    meta = {
        "protocol": protocol,
        "n_splits": n_splits if protocol in ("stratified", "group") else None,
        "random_state": None if random_state is None else int(random_state),
        "data_checksum": checksum,
        "n_windows_total": len(X),
        "grid": [{"label": c.label, "n_vq": c.n_vq, "n_pca": c.n_pca, "n_llm": c.n_llm,
                  "params": c.params} for c in configs],
        "data": data_name,
    }
    if protocol == "view":
        meta["every"] = every
    return meta


def _resume(path, configs, meta, resume, overwrite):
    """The rows of an existing results file: ``(done, extra)``, those the plan asks for by
    key and the others (kept, and added to ``meta["grid"]``)."""
    done, extra = {}, []
    if path is None:
        return done, extra
    check_writable(path)
    if not path.exists() or overwrite:
        return done, extra
    if not resume:
        raise FileExistsError(f"results file {path} exists; resume it (resume=True) or "
                              "replace it (overwrite=True)")
    old = SweepResult.from_file(path)
    if old.rows:
        problem = signature_mismatch(path, old.meta, meta)
        if problem:
            raise ValueError(problem)
    planned = {c.key for c in configs}
    for r in old.rows:
        if r.key in planned:
            done[r.key] = r
        else:
            extra.append(r)
    meta["grid"] += [config_of(r) for r in extra]
    return done, extra


class _Run:
    """The rows of a running sweep: gathers the folds' predictions into rows as the fits
    finish, rewrites the results file after every finished configuration, and reports."""

    def __init__(self, configs, done, extra_rows, meta, path, callback, t0):
        self.configs, self.done, self.extra_rows = configs, done, extra_rows
        self.meta, self.path, self.callback, self.t0 = meta, path, callback, t0
        self.resumed = sum(c.key in done for c in configs)
        self.computed = 0

    def rows(self):
        """The rows so far: the plan's in plan order, then those of the file it lacks."""
        return [self.done[c.key] for c in self.configs if c.key in self.done] \
            + self.extra_rows

    def save(self):
        if self.path is not None:
            SweepResult(self.rows(), self.meta).save(self.path)

    def collect(self, runner, todo, folds, X, Y):
        """Consume ``run_folds``' ``(task, (prediction, seconds))``; the tasks are the
        folds of `todo`'s configurations, configuration by configuration."""
        n_folds = len(folds)
        remaining = [n_folds] * len(todo)
        preds = [np.full((len(X), 3), None, dtype=object) for _ in todo]
        seconds = [0.0] * len(todo)
        tested = np.zeros(len(X), dtype=bool)
        for _, test in folds:
            tested[test] = True
        for ti, (pred, secs) in runner:
            ci, fold = divmod(ti, n_folds)
            preds[ci][folds[fold][1]] = np.asarray(pred, dtype=object)
            seconds[ci] += secs
            remaining[ci] -= 1
            if not remaining[ci]:
                self._finish(todo[ci], Y[tested], preds[ci][tested], seconds[ci])
                preds[ci] = None

    def _finish(self, c, y_true, y_pred, seconds):
        row = ResultRow.from_predictions(
            c.label, y_true, y_pred, model=c.model, n_vq=c.n_vq, n_pca=c.n_pca,
            n_llm=c.n_llm, params=c.params, protocol=self.meta["protocol"],
            n_splits=self.meta["n_splits"], random_state=self.meta["random_state"],
            seconds=seconds)
        self.done[c.key] = row
        self.computed += 1
        self.save()
        if self.callback is not None:
            elapsed = time.perf_counter() - self.t0
            n_done = self.resumed + self.computed
            total = len(self.configs)
            eta = elapsed / self.computed * (total - n_done)
            self.callback(SweepProgress(self.done[c.key], n_done, total, self.resumed,
                                        elapsed, eta))
