"""Parameter sweeps: the paper's Fig. 8 grid (N_VQ x N_PCA) and any other, with baselines.

A sweep runs one protocol (leave-one-out, stratified k-fold, group k-fold, view split) for
every configuration of a grid of :class:`vplnet.HandCameraClassifier` parameters and for the
baselines of :func:`vplnet.evaluation.baselines`, and scores each as
:func:`vplnet.evaluation.task_report` does.  The unit of work is one (configuration, fold)
fit, so the folds of all configurations share the workers: joblib on one machine, or a Dask
distributed cluster (``scheduler="tcp://HOST:PORT"``).  Every fit is seeded by the
configuration alone and runs with one BLAS thread, so the rates do not depend on where or in
which order the fits ran.

A results file (CSV or JSON) is rewritten atomically after every finished configuration;
rerunning the same sweep on the same file skips what is done.
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import math
import numbers
import os
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
from sklearn.base import clone

from vplnet._atomic import write_text_atomically

__all__ = ["FIG8_GRID", "SweepProgress", "SweepResult", "SweepRow", "sweep"]

#: The grid of the paper's Fig. 8: N_VQ = 1..14 against N_PCA = 4, 6, 8, 12 (N_LLM = 20).
FIG8_GRID: dict[str, tuple] = {"n_vq": tuple(range(1, 15)), "n_pca": (4, 6, 8, 12),
                               "n_llm": (20,)}

_FORMAT = "vplnet-sweep"
_VERSION = 1
_GRID_KEYS = ("n_vq", "n_pca", "n_llm")
_PLAIN_PCA = "plain PCA (VPL N_VQ=1)"
_DASK_EXTRA = 'pip install "vplnet[dask]"'
_MAX_RESULTS_BYTES = 256 * 2**20  # a results file (a Fig. 8 sweep's is about 20 KB)


# ----------------------------------------------------------------------------------------
# rows and results


@dataclass(frozen=True)
class SweepRow:
    """The scores of one configuration of a sweep.

    Attributes
    ----------
    label : str
        ``"VPL"``, ``"plain PCA (VPL N_VQ=1)"`` for the VPL rows with one cell, or the
        name of a baseline (see :func:`vplnet.evaluation.baselines`).
    model : str
        ``"VPL"`` for the rows of the grid, ``"baseline"`` for the baselines.
    n_vq, n_pca, n_llm : int or None
        The VPL's parameters; None for a baseline.
    params : dict
        The other parameters of the configuration (solvers, seed, ...), JSON values.
    protocol : str
        ``"loo"``, ``"stratified"``, ``"group"`` or ``"view"``.
    n_splits : int or None
        Folds of ``"stratified"`` / ``"group"``; None otherwise.
    random_state : int or None
        Seed of the estimators (and of the stratified shuffle).
    scene : float
        Gesture + object accuracy (the paper's first figure, plotted in its Fig. 8).
    stability : float
        Stability accuracy on the object windows recognised as an object (the second
        figure); NaN where there are none.
    gesture, object : float
        Scene accuracy on the gesture windows and on the object windows (NaN where none).
    n_windows, n_gestures, n_objects, n_stability : int
        Windows scored, of which gesture and object windows, and object windows whose
        stability was scored.
    seconds : float
        Fit + predict time of all folds of the configuration, summed over the workers
        (not wall time); not compared by ``==``.
    """

    label: str
    model: str
    n_vq: int | None
    n_pca: int | None
    n_llm: int | None
    params: dict
    protocol: str
    n_splits: int | None
    random_state: int | None
    scene: float
    stability: float
    gesture: float
    object: float
    n_windows: int
    n_gestures: int
    n_objects: int
    n_stability: int
    seconds: float = field(default=float("nan"), compare=False)

    @property
    def key(self) -> tuple:
        """What identifies the configuration: label, n_vq, n_pca, n_llm and params."""
        return _key(self.label, self.n_vq, self.n_pca, self.n_llm, self.params)

    def __eq__(self, other):
        # NaN rates (no stability labels) compare equal to NaN, so that a row equals itself
        # and a row read back from its file.
        if not isinstance(other, SweepRow):
            return NotImplemented
        for f in fields(self):
            if not f.compare:
                continue
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
                continue
            if a != b:
                return False
        return True

    __hash__ = None

    def describe(self) -> str:
        """``"VPL n_vq=3 n_pca=8 n_llm=20"``, or the baseline's name."""
        if self.model != "VPL":
            return self.label
        return f"VPL n_vq={self.n_vq} n_pca={self.n_pca} n_llm={self.n_llm}"


def _key(label, n_vq, n_pca, n_llm, params):
    return (label, n_vq, n_pca, n_llm, json.dumps(params, sort_keys=True))


# CSV columns: the row's fields, the params as JSON, and the data checksum of the run.
_INT_FIELDS = {"n_vq", "n_pca", "n_llm", "n_splits", "random_state", "n_windows",
               "n_gestures", "n_objects", "n_stability"}
_FLOAT_FIELDS = {"scene", "stability", "gesture", "object", "seconds"}
_ROW_FIELDS = tuple(f.name for f in fields(SweepRow))
_CSV_COLUMNS = _ROW_FIELDS + ("data_checksum",)
# what must agree between a results file and a run that resumes it
_SIGNATURE = ("protocol", "n_splits", "random_state", "data_checksum", "n_windows_total")


@dataclass
class SweepResult:
    """The rows of a sweep and what they were computed on.

    Attributes
    ----------
    rows : list of SweepRow
        One row per configuration: the grid's in grid order, then the baselines, then any
        rows of a resumed file that the grid did not ask for.
    meta : dict
        ``protocol``, ``n_splits``, ``random_state``, ``data_checksum``
        (:func:`vplnet.io.data_checksum` of the windows and the target table, with the
        groups or poses as a fourth column under ``"group"`` / ``"view"``),
        ``n_windows_total`` and ``grid`` (the configurations asked for), plus ``data`` (a
        free-text name of the data set).
    computed : int
        Configurations computed by this run (the rest came from the results file).
    wall_seconds : float
        Wall time of this run.
    """

    rows: list
    meta: dict
    computed: int = 0
    wall_seconds: float = float("nan")

    # -- views ----------------------------------------------------------------------------

    @property
    def vpl_rows(self) -> list:
        """The rows of the VPL grid (``model == "VPL"``)."""
        return [r for r in self.rows if r.model == "VPL"]

    @property
    def baseline_rows(self) -> list:
        """The rows of the scikit-learn baselines (``model == "baseline"``)."""
        return [r for r in self.rows if r.model == "baseline"]

    def best(self, metric="scene", *, model="VPL"):
        """The row with the highest `metric` (first of ties, in row order).

        Parameters
        ----------
        metric : {"scene", "stability", "gesture", "object"}, default="scene"
        model : {"VPL", "baseline", None}, default="VPL"
            Among the VPL rows, the baselines, or (None) all rows.

        Returns
        -------
        SweepRow or None
            None when no row has a finite `metric`.
        """
        _check_metric(metric)
        rows = [r for r in self.rows if model is None or r.model == model]
        rows = [r for r in rows if not math.isnan(getattr(r, metric))]
        return max(rows, key=lambda r: getattr(r, metric)) if rows else None

    def format_table(self, *, metric="scene") -> str:
        """The rows as a plain-text table; the best VPL row by `metric` is marked ``*``."""
        _check_metric(metric)
        best = self.best(metric)
        head = ("", "classifier", "N_VQ", "N_PCA", "N_LLM", "gesture+object", "stability",
                "gestures", "objects", "fit time")
        body = []
        for r in self.rows:
            def n(v):
                return "-" if v is None else str(v)

            n_g_ok = "-" if math.isnan(r.gesture) else \
                f"{round(r.gesture * r.n_gestures)}/{r.n_gestures}"
            n_o_ok = "-" if math.isnan(r.object) else \
                f"{round(r.object * r.n_objects)}/{r.n_objects}"
            body.append(("*" if r is best else "", r.label, n(r.n_vq), n(r.n_pca),
                         n(r.n_llm), _pct(r.scene), _pct(r.stability), n_g_ok, n_o_ok,
                         "-" if math.isnan(r.seconds) else f"{r.seconds:.1f} s"))
        widths = [max(len(row[i]) for row in (head, *body)) for i in range(len(head))]

        def line(cells):
            return "  ".join(c.ljust(w) if i < 2 else c.rjust(w)
                             for i, (c, w) in enumerate(zip(cells, widths))).rstrip()

        return "\n".join([line(head), line(tuple("-" * w for w in widths))]
                         + [line(b) for b in body])

    # -- files ----------------------------------------------------------------------------

    def to_csv(self, path) -> None:
        """Write the rows as CSV (one row per configuration), atomically.

        Every row carries its protocol, folds, seed, parameters (``params`` as JSON) and
        the data checksum, so the file alone says what it was computed on.  Floats are
        written exactly (``repr``); NaN as ``nan``; a missing value as an empty cell.
        """
        buf = io.StringIO(newline="")
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(_CSV_COLUMNS)
        for r in self.rows:
            d = asdict(r)
            d["params"] = json.dumps(r.params, sort_keys=True)
            d["data_checksum"] = self.meta.get("data_checksum", "")
            w.writerow(["" if d[c] is None else (repr(d[c]) if isinstance(d[c], float)
                                                  else d[c]) for c in _CSV_COLUMNS])
        write_text_atomically(path, buf.getvalue())

    def to_json(self, path) -> None:
        """Write the rows and `meta` as one JSON document, atomically (NaN as null)."""
        doc = {"format": _FORMAT, "version": _VERSION, "meta": _jsonable(self.meta),
               "rows": [_jsonable(asdict(r)) for r in self.rows]}
        write_text_atomically(path, json.dumps(doc, indent=1, allow_nan=False) + "\n")

    def save(self, path) -> None:
        """:meth:`to_json` for a ``.json`` path, else :meth:`to_csv`."""
        (self.to_json if Path(path).suffix.lower() == ".json" else self.to_csv)(path)

    @classmethod
    def from_file(cls, path) -> SweepResult:
        """Read a results file written by :meth:`to_csv` or :meth:`to_json`.

        Parameters
        ----------
        path : str or path-like
            ``.json``: the JSON document; any other suffix: CSV.

        Returns
        -------
        SweepResult
            With ``computed=0``.  A CSV file gives the `meta` its rows carry (protocol,
            folds, seed, data checksum); the grid is then the rows' configurations.

        Raises
        ------
        ValueError
            A file that is not a sweep results file, naming the file and what is wrong.
        """
        from vplnet._files import FileRefused, read_bounded

        path = Path(path)
        try:  # a regular file of bounded size (never a FIFO or a device)
            text = read_bounded(path, max_bytes=_MAX_RESULTS_BYTES,
                                expected="a sweep results file").decode("utf-8")
        except FileRefused as exc:
            raise ValueError(f"results file {path} {exc.reason}") from None
        except UnicodeDecodeError:
            raise ValueError(f"{path} is not a vplnet sweep results file (not UTF-8 text)") \
                from None
        try:
            if path.suffix.lower() == ".json":
                return cls._from_json(path, text)
            return cls._from_csv(path, text)
        except RecursionError:
            raise ValueError(f"{path} is not a vplnet sweep results file: it nests too many "
                             "levels deep") from None

    @classmethod
    def _from_json(cls, path, text):
        try:
            doc = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path} is not a vplnet sweep results file: invalid JSON "
                             f"({exc})") from None
        if not isinstance(doc, dict) or doc.get("format") != _FORMAT:
            raise ValueError(f"{path} is not a vplnet sweep results file (no "
                             f"\"format\": \"{_FORMAT}\")")
        if doc.get("version") != _VERSION:
            raise ValueError(f"{path}: sweep file version {doc.get('version')!r}; this "
                             f"vplnet reads version {_VERSION}")
        rows = []
        for i, d in enumerate(doc.get("rows", [])):
            if not isinstance(d, dict) or set(d) != set(_ROW_FIELDS):
                raise ValueError(f"{path}: row {i} should have the fields "
                                 f"{list(_ROW_FIELDS)}")
            d = {k: (float("nan") if k in _FLOAT_FIELDS and v is None else v)
                 for k, v in d.items()}
            rows.append(SweepRow(**d))
        meta = doc.get("meta", {})
        if not isinstance(meta, dict):
            raise ValueError(f"{path}: \"meta\" should be an object")
        return cls(rows=rows, meta=meta)

    @classmethod
    def _from_csv(cls, path, text):
        reader = csv.reader(io.StringIO(text, newline=""))
        header = next(reader, None)
        if header is None or tuple(header) != _CSV_COLUMNS:
            raise ValueError(f"{path} is not a vplnet sweep results file: its header should "
                             f"be {','.join(_CSV_COLUMNS)}")
        rows, checksums = [], set()
        for line, cells in enumerate(reader, start=2):
            if not cells:
                continue
            if len(cells) != len(_CSV_COLUMNS):
                raise ValueError(f"{path}, line {line}: {len(cells)} cells, expected "
                                 f"{len(_CSV_COLUMNS)}")
            d = dict(zip(_CSV_COLUMNS, cells))
            checksums.add(d.pop("data_checksum"))
            try:
                for k in _INT_FIELDS:
                    d[k] = None if d[k] == "" else int(d[k])
                for k in _FLOAT_FIELDS:
                    d[k] = float(d[k])
                d["params"] = json.loads(d["params"])
            except (ValueError, json.JSONDecodeError) as exc:
                raise ValueError(f"{path}, line {line}: {exc}") from None
            rows.append(SweepRow(**d))
        meta = {}
        if rows:
            first = rows[0]
            for name in ("protocol", "n_splits", "random_state"):
                values = {getattr(r, name) for r in rows}
                if len(values) > 1:
                    raise ValueError(f"{path}: the rows mix {name} values {sorted(values, key=str)}")
                meta[name] = getattr(first, name)
            if len(checksums) > 1:
                raise ValueError(f"{path}: the rows mix data checksums")
            meta["data_checksum"] = checksums.pop()
            meta["n_windows_total"] = None  # not stored in CSV; the checksum covers it
            meta["grid"] = [_config_of(r) for r in rows]
        return cls(rows=rows, meta=meta)


def _config_of(row):
    return {"label": row.label, "n_vq": row.n_vq, "n_pca": row.n_pca, "n_llm": row.n_llm,
            "params": row.params}


def _pct(v):
    return "n/a" if v is None or math.isnan(v) else f"{100.0 * v:.1f} %"


def _check_metric(metric):
    if metric not in ("scene", "stability", "gesture", "object"):
        raise ValueError(f"metric={metric!r} is unknown; expected one of 'scene', "
                         "'stability', 'gesture', 'object'.")


def _jsonable(v):
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, float) and math.isnan(v):
        return None
    if isinstance(v, np.generic):
        return _jsonable(v.item())
    return v


def _check_writable(path) -> None:
    """Raise ``ValueError`` naming `path` if a results file cannot be written there."""
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise ValueError(f"results file {path} is a folder; expected a file path")
    if not parent.is_dir():
        raise ValueError(f"results file {path}: the folder {parent} does not exist")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=parent)
    except OSError as exc:
        raise ValueError(f"results file {path} cannot be written ({exc.strerror})") from None
    os.close(fd)
    os.unlink(tmp)


# ----------------------------------------------------------------------------------------
# progress


@dataclass(frozen=True)
class SweepProgress:
    """What a sweep's `callback` is told after each finished configuration.

    Attributes
    ----------
    row : SweepRow
        The configuration just finished.
    done, total : int
        Configurations finished (including those taken from the results file) and planned.
    resumed : int
        Configurations taken from the results file.
    elapsed : float
        Seconds since this run started.
    eta : float
        Estimated seconds left, from this run's rate; NaN before the first finished one.
    """

    row: SweepRow
    done: int
    total: int
    resumed: int
    elapsed: float
    eta: float

    def __str__(self):
        r = self.row
        rate = (self.done - self.resumed) / self.elapsed if self.elapsed > 0 else 0.0
        notes = ([f"{60 * rate:.1f}/min"] if rate > 0 else []) \
            + ([] if math.isnan(self.eta) else [f"ETA {_duration(self.eta)}"])
        notes = f"  ({', '.join(notes)})" if notes else ""
        return (f"[{self.done}/{self.total}] {r.describe()}: {_pct(r.scene)} / "
                f"{_pct(r.stability)}{notes}")


def _duration(seconds):
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


# ----------------------------------------------------------------------------------------
# the plan


@dataclass
class _Config:
    label: str
    model: str
    n_vq: Any
    n_pca: Any
    n_llm: Any
    params: dict
    estimator: Any

    @property
    def key(self):
        return _key(self.label, self.n_vq, self.n_pca, self.n_llm, self.params)


def _json_value(name, v, *, strict=True):
    """`v` as a JSON value (tuples as lists); else ValueError, or with ``strict=False``
    its ``repr`` (a parameter of the base estimator that JSON cannot hold)."""
    if isinstance(v, np.generic):
        v = v.item()
    if v is None or isinstance(v, (bool, int, float, str)):
        return v
    if isinstance(v, (list, tuple)):
        return [_json_value(name, x, strict=strict) for x in v]
    from vplnet.features import WindowDescriptor

    if isinstance(v, WindowDescriptor):  # a descriptor is its JSON parameters
        return v.to_dict()
    if not strict:
        return repr(v)
    raise ValueError(f"grid parameter {name!r}: value {v!r} is a {type(v).__name__}; a "
                     "sweep takes int, float, str, bool, None or lists of them (stored as "
                     "JSON).")


def _grid_points(grid):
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
                _json_value(k, x)
            if not v:
                raise ValueError(f"grid parameter {k!r} has no values.")
            values.append(v)
        points += [dict(zip(keys, combo)) for combo in itertools.product(*values)]
    return points


def _plan(estimator, grid, baselines, random_state):
    base = estimator.get_params(deep=False)
    configs, seen = [], set()

    def add(cfg):
        if cfg.key not in seen:
            seen.add(cfg.key)
            configs.append(cfg)

    points = _grid_points(grid)
    for p in points:
        unknown = sorted(set(p) - set(base))
        if unknown:
            raise ValueError(
                f"grid parameter {unknown[0]!r} is not a parameter of "
                f"{type(estimator).__name__}; expected some of {sorted(base)}.")
    if baselines:
        # plain PCA (N_VQ = 1) for every curve that lacks it, as the paper's Fig. 8 has it
        def rest_key(p):
            return json.dumps({k: _json_value(k, v) for k, v in p.items() if k != "n_vq"},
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
        params = {k: _json_value(k, v, strict=False)
                  for k, v in est.get_params(deep=False).items()}
        n_vq, n_pca, n_llm = (params.pop(k, None) for k in _GRID_KEYS)
        add(_Config(_PLAIN_PCA if n_vq == 1 else "VPL", "VPL", n_vq, n_pca, n_llm, params,
                    est))
    if baselines:
        from vplnet.evaluation._baselines import baselines as make_baselines

        # the baselines see what the swept VPL sees: the same descriptor stage
        for label, est in make_baselines(random_state=random_state,
                                         descriptor=base.get("descriptor")).items():
            if label == _PLAIN_PCA:
                continue  # the grid's N_VQ = 1 rows
            add(_Config(label, "baseline", None, None, None,
                        {"random_state": _json_value("random_state", random_state),
                         "descriptor": _json_value("descriptor", base.get("descriptor"),
                                                   strict=False)}, est))
    return configs


# ----------------------------------------------------------------------------------------
# one task: fit on a fold's training part, predict its test part


def _fit_predict(estimator, X, Y, train, test, blas_threads):
    """Fit a clone of `estimator` on ``X[train]`` and predict ``X[test]``; the seconds.

    With `blas_threads`, BLAS and the compiled (numba) kernels use at most that many
    threads: joblib's workers get that from joblib already (``NUMBA_NUM_THREADS``), a
    Dask worker process does not, and two workers' kernels each running one thread per
    core would share the cores.  numba's thread count is per calling thread, so this
    leaves the worker's other threads alone; the kernels' results do not depend on it.
    """
    from vplnet.evaluation._protocols import _LimitedBlas

    start = time.perf_counter()
    if blas_threads is None:
        model = clone(estimator).fit(X[train], Y[train])
        pred = np.asarray(model.predict(X[test]), dtype=object)
        return pred, time.perf_counter() - start
    import numba

    before = numba.get_num_threads()
    numba.set_num_threads(min(blas_threads, before))
    try:
        model = clone(_LimitedBlas(estimator, threads=blas_threads)).fit(X[train], Y[train])
        pred = np.asarray(model.predict(X[test]), dtype=object)
    finally:
        numba.set_num_threads(before)
    return pred, time.perf_counter() - start


def _run_joblib(tasks, X, Y, n_jobs, blas_threads):
    """Yield ``(task_index, (pred, seconds))`` as the tasks finish."""
    from joblib import Parallel, delayed

    from vplnet.evaluation._workers import workers_die_with_parent

    with workers_die_with_parent():  # the backend is chosen and started in here
        parallel = Parallel(n_jobs=n_jobs, return_as="generator_unordered")
        # The task function is looked up at call time, so tests can count the calls.
        gen = parallel(delayed(_indexed)(i, _fit_predict, est, X, Y, train, test,
                                         blas_threads)
                       for i, (est, train, test) in enumerate(tasks))
    try:
        for item in gen:  # not ``yield from``: that would close `gen` outside the filter
            yield item
    finally:
        import warnings

        with warnings.catch_warnings():  # "N tasks ... have been cancelled": we asked for it
            warnings.filterwarnings("ignore", message=".*have been cancelled",
                                    category=UserWarning)
            gen.close()


def _indexed(i, func, *args):
    return i, func(*args)


def _dask_client(address, timeout):
    try:
        from distributed import Client
    except ImportError as exc:
        raise ImportError(
            f"scheduler={address!r} needs dask.distributed, which is not installed; "
            f"{_DASK_EXTRA}") from exc
    scheme, sep, rest = address.partition("://")
    if not sep or scheme not in ("tcp", "tls", "ws", "wss", "ucx", "inproc") or not rest:
        # before a Client exists: one that fails to start hangs in its shutdown
        raise ValueError(f"scheduler={address!r} is not a Dask scheduler address; expected "
                         "tcp://HOST:PORT")
    try:
        return Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise ConnectionError(
            f"cannot reach the Dask scheduler at {address} within {timeout:g} s: {exc}; "
            "check that it runs (dask scheduler) and the address (tcp://HOST:PORT)") from None
    except ValueError as exc:
        raise ValueError(f"scheduler={address!r} is not a Dask scheduler address "
                         f"(tcp://HOST:PORT): {exc}") from None


def _run_dask(tasks, X, Y, client, blas_threads):
    """Yield ``(task_index, (pred, seconds))`` as the tasks finish on a Dask cluster."""
    from distributed import as_completed

    futures = []
    try:
        X_f, Y_f = client.scatter([X, Y], broadcast=True)
        futures = [client.submit(_indexed, i, _fit_predict, est, X_f, Y_f, train, test,
                                 blas_threads, pure=False)
                   for i, (est, train, test) in enumerate(tasks)]
        for fut in as_completed(futures, loop=client.loop):
            yield fut.result()
    finally:
        pending = [f for f in futures if not f.done()]
        if pending:
            client.cancel(pending)


# ----------------------------------------------------------------------------------------
# the sweep


def _splits(X, Y, protocol, n_splits, groups, poses, every, random_state):
    from vplnet.evaluation._splits import make_splitter, warn_absent_classes

    cv = make_splitter(protocol, n_splits=n_splits, groups=groups, poses=poses, every=every,
                       random_state=random_state if protocol == "stratified" else None)
    if protocol == "group":
        folds = [(np.asarray(a), np.asarray(b)) for a, b in cv]
    elif protocol == "view":
        folds = list(cv.split())
    else:
        folds = list(cv.split(X, Y))
    warn_absent_classes(Y, None if protocol == "loo" else folds, protocol)
    return folds


def _signature_mismatch(path, old, new):
    for name in _SIGNATURE:
        a, b = old.get(name), new.get(name)
        if name == "n_windows_total" and a is None:
            continue  # CSV files do not store it; the checksum covers the data
        if a != b:
            what = {"data_checksum": "other data", "protocol": "another protocol",
                    "n_splits": "another number of folds", "random_state": "another seed",
                    "n_windows_total": "a set of another size"}[name]
            return (f"results file {path} was made on {what} ({name} {a!r} there, {b!r} "
                    "here); refusing to resume it -- choose another file, or overwrite it "
                    "(overwrite=True, vplnet sweep --overwrite)")
    return None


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
        seed (unless `overwrite`), or one that is not a sweep file.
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
    from vplnet.evaluation._splits import PROTOCOLS, _check_int, _table
    from vplnet.io import data_checksum

    t0 = time.perf_counter()
    if protocol not in PROTOCOLS:
        raise ValueError(f"protocol={protocol!r} is unknown; expected one of {list(PROTOCOLS)}.")
    if random_state is not None and (isinstance(random_state, bool)
                                     or not isinstance(random_state, numbers.Integral)):
        raise ValueError(f"random_state={random_state!r} should be an int or None (it is "
                         "stored in the results file).")
    if blas_threads is not None:
        _check_int("blas_threads", blas_threads, 1)
    X = np.asarray(X)
    if X.ndim != 2:
        raise ValueError(f"X has shape {X.shape}; expected (n_samples, n_features).")
    Y = _table(targets, name="targets")
    if len(Y) != len(X):
        raise ValueError(f"X has {len(X)} rows but targets has {len(Y)}; one target row per "
                         "window.")
    for name, v in (("groups", groups), ("poses", poses)):
        if v is not None and len(v) != len(X):
            raise ValueError(f"{name} has {len(v)} entries but X has {len(X)} rows.")
    if estimator is None:
        from vplnet.nets import HandCameraClassifier

        estimator = HandCameraClassifier(random_state=random_state)
    configs = _plan(estimator, FIG8_GRID if grid is None else grid, baselines, random_state)
    folds = _splits(X, Y, protocol, n_splits, groups, poses, every, random_state)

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

    done: dict = {}
    extra_rows: list = []
    path = None if results is None else Path(results)
    if path is not None:
        _check_writable(path)
        if path.exists() and not overwrite:
            if not resume:
                raise FileExistsError(
                    f"results file {path} exists; resume it (resume=True) or replace it "
                    "(overwrite=True, vplnet sweep --overwrite)")
            old = SweepResult.from_file(path)
            if old.rows:
                problem = _signature_mismatch(path, old.meta, meta)
                if problem:
                    raise ValueError(problem)
            planned = {c.key for c in configs}
            for r in old.rows:
                if r.key in planned:
                    done[r.key] = r
                else:
                    extra_rows.append(r)
            if extra_rows:
                meta["grid"] += [_config_of(r) for r in extra_rows]

    resumed = sum(c.key in done for c in configs)
    todo = [c for c in configs if c.key not in done]
    total = len(configs)

    def current_rows():
        return [done[c.key] for c in configs if c.key in done] + extra_rows

    def save():
        if path is not None:
            SweepResult(current_rows(), meta).save(path)

    tasks, owner = [], []
    for ci, c in enumerate(todo):
        for train, test in folds:
            tasks.append((c.estimator, train, test))
            owner.append(ci)
    remaining = [len(folds)] * len(todo)
    preds = [np.full((len(X), 3), None, dtype=object) for _ in todo]
    tested = np.zeros(len(X), dtype=bool)
    for _, test in folds:
        tested[test] = True
    seconds = [0.0] * len(todo)
    computed = 0
    client = None
    if tasks and scheduler is not None:
        client = scheduler if hasattr(scheduler, "submit") else \
            _dask_client(str(scheduler), connect_timeout)
    if tasks:
        runner = (_run_dask(tasks, X, Y, client, blas_threads) if client is not None
                  else _run_joblib(tasks, X, Y, n_jobs, blas_threads))
        from vplnet.evaluation._metrics import task_report

        try:
            for ti, (pred, secs) in runner:
                ci = owner[ti]
                preds[ci][tasks[ti][2]] = pred
                seconds[ci] += secs
                remaining[ci] -= 1
                if remaining[ci]:
                    continue
                c = todo[ci]
                rep = task_report(Y[tested], preds[ci][tested])
                row = SweepRow(
                    label=c.label, model=c.model, n_vq=c.n_vq, n_pca=c.n_pca, n_llm=c.n_llm,
                    params=c.params, protocol=protocol, n_splits=meta["n_splits"],
                    random_state=meta["random_state"], scene=rep.scene,
                    stability=rep.stability, gesture=rep.gesture, object=rep.object,
                    n_windows=int(tested.sum()), n_gestures=rep.n_gestures,
                    n_objects=rep.n_objects, n_stability=rep.n_stability,
                    seconds=seconds[ci])
                preds[ci] = None
                done[c.key] = row
                computed += 1
                save()
                if callback is not None:
                    elapsed = time.perf_counter() - t0
                    n_done = resumed + computed
                    eta = elapsed / computed * (total - n_done)
                    callback(SweepProgress(row, n_done, total, resumed, elapsed, eta))
        finally:
            runner.close()
            if client is not None and client is not scheduler:
                client.close()
    save()
    return SweepResult(current_rows(), meta, computed=computed,
                       wall_seconds=time.perf_counter() - t0)
