"""Result rows and their files: one :class:`ResultRow` per scored configuration, the
:class:`SweepResult` table of them, and its CSV / JSON format (written atomically, read back
exactly, checked against the run that resumes it)."""

from __future__ import annotations

import csv
import io
import json
import math
import os
import tempfile
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from vplnet._atomic import write_text_atomically
from vplnet._files import FileRefused, read_bounded
from vplnet.evaluation._metrics import TaskReport, task_report

__all__ = ["GRID_KEYS", "PLAIN_PCA", "ResultRow", "SweepResult", "check_writable",
           "config_of",
           "percent", "row_key", "signature_mismatch"]

#: The label of the VPL rows with one cell: the paper's plain-PCA baseline.
PLAIN_PCA = "plain PCA (VPL N_VQ=1)"
_FORMAT = "vplnet-sweep"
_VERSION = 1
#: The VPL parameters a row holds as its own fields.
GRID_KEYS = ("n_vq", "n_pca", "n_llm")
_MAX_RESULTS_BYTES = 256 * 2**20  # a results file (a Fig. 8 sweep's is about 20 KB)
# the columns of a plain CSV of rates (not a file of vplnet sweep) that the reader takes
_PLAIN_COLUMNS = ("model", "n_vq", "n_pca", "n_llm", "scene", "stability")


@dataclass(frozen=True, eq=False)
class ResultRow:
    """The scores of one classifier (one configuration) under one protocol.

    The one row of every table of results: the paper's table
    (:func:`~vplnet.evaluation.paper_table`), a sweep (:class:`SweepResult`) and the report.

    Attributes
    ----------
    label : str
        ``"VPL"``, ``"plain PCA (VPL N_VQ=1)"`` for a VPL with one cell, or the name of a
        baseline (see :func:`vplnet.evaluation.baselines`), or any other row label.
    model : str
        ``"VPL"`` for a :class:`vplnet.HandCameraClassifier`, ``"baseline"`` otherwise.
    n_vq, n_pca, n_llm : int or None
        The VPL's parameters; None for a baseline.
    params : dict
        The classifier's other parameters (a sweep's: JSON values: solvers, seed, ...).
    protocol : str or None
        ``"loo"``, ``"stratified"``, ``"group"`` or ``"view"``; None where not recorded.
    n_splits : int or None
        Folds of ``"stratified"`` / ``"group"``; None otherwise.
    random_state : int or None
        Seed of the estimators (and of the stratified shuffle).
    scene : float
        Gesture + object accuracy over the scored windows (the paper's first figure,
        plotted in its Fig. 8).
    stability : float
        Stability accuracy on the object windows recognised as an object (the second
        figure); NaN where there are none.
    gesture, object : float
        Scene accuracy on the gesture windows and on the object windows (NaN where none).
    n_windows, n_gestures, n_objects, n_stability : int
        Windows scored, of which gesture and object windows, and object windows whose
        stability was scored.
    seconds : float
        Time of the cross-validation: wall time in the paper's table and the report; in a
        sweep, fit + predict time of all folds summed over the workers.
    paper : PaperResult or None
        The paper's figures for this configuration, where it has them.
    features : str or None
        The descriptor the classifier ran on, as ``--features`` names it (``"raw"``,
        ``"hog:power=0.5"``), where recorded.
    scores : TaskReport or None
        The full scores (recall per class, confusions, the split of the errors) where
        this process computed them; None for a row read from a file.

    Rows compare equal when their configuration and rates are (NaN equal to NaN);
    `seconds`, `paper` and `scores` are not compared.
    """

    label: str
    model: str = "VPL"
    n_vq: int | None = None
    n_pca: int | None = None
    n_llm: int | None = None
    params: dict = field(default_factory=dict)
    protocol: str | None = None
    n_splits: int | None = None
    random_state: int | None = None
    scene: float = float("nan")
    stability: float = float("nan")
    gesture: float = float("nan")
    object: float = float("nan")
    n_windows: int = 0
    n_gestures: int = 0
    n_objects: int = 0
    n_stability: int = 0
    seconds: float = field(default=float("nan"), compare=False)
    paper: Any = field(default=None, compare=False)
    features: str | None = None
    scores: TaskReport | None = field(default=None, compare=False, repr=False)

    @classmethod
    def from_predictions(cls, label, y_true, y_pred, *, estimator=None,
                         **fields_) -> ResultRow:
        """Score predictions with :func:`~vplnet.evaluation.task_report` into a row.

        Parameters
        ----------
        label : str
            Row label.
        y_true, y_pred : array-like of shape (n_samples, 3)
            True and predicted targets (gesture, object, stability; ``""`` where not
            applicable), e.g. of :func:`~vplnet.evaluation.cross_validate_predict`.
        estimator : estimator object, optional
            The classifier that made `y_pred`: it gives `model`, `n_vq`, `n_pca`, `n_llm`
            (a :class:`vplnet.HandCameraClassifier`'s; a baseline has none) and `params`
            (its other ``get_params(deep=False)``), unless given.
        **fields_
            The row's other fields (`model`, `n_vq`, `n_pca`, `n_llm`, `params`,
            `protocol`, `seconds`, `paper`, ...).

        Returns
        -------
        ResultRow
            With the rates and counts of the report and the report itself (`scores`).

        Raises
        ------
        ValueError
            Tables not of shape (n_samples, 3), or as :func:`task_report`.
        """
        for name, Y in (("y_true", y_true), ("y_pred", y_pred)):
            shape = np.shape(Y) if not hasattr(Y, "columns") else (len(Y), len(Y.columns))
            if len(shape) != 2 or shape[1] != 3:
                raise ValueError(f"{name} has shape {shape}; expected (n_samples, 3) with "
                                 "columns gesture, object, stability.")
        r = task_report(y_true, y_pred)
        if estimator is not None:
            fields_ = {**_estimator_fields(estimator), **fields_}
        return cls(label=label, **fields_, scene=r.scene, stability=r.stability,
                   gesture=r.gesture, object=r.object, n_windows=r.n_gestures + r.n_objects,
                   n_gestures=r.n_gestures, n_objects=r.n_objects, n_stability=r.n_stability,
                   scores=r)

    @property
    def key(self) -> tuple:
        """What identifies the configuration: label, n_vq, n_pca, n_llm and params."""
        return row_key(self.label, self.n_vq, self.n_pca, self.n_llm, self.params)

    @property
    def config(self) -> str:
        """``"N_VQ=12 N_PCA=8 N_LLM=20"`` for a VPL row, else ``""``."""
        if None in (self.n_vq, self.n_pca, self.n_llm):
            return ""
        return f"N_VQ={self.n_vq} N_PCA={self.n_pca} N_LLM={self.n_llm}"

    @property
    def gesture_errors(self) -> int:
        """Misrecognised gesture windows."""
        return self.n_gestures - round(self.gesture * self.n_gestures) if self.n_gestures \
            else 0

    @property
    def object_errors(self) -> int:
        """Misrecognised object windows."""
        return self.n_objects - round(self.object * self.n_objects) if self.n_objects else 0

    def __eq__(self, other):
        # NaN rates (no stability labels) compare equal to NaN, so that a row equals itself
        # and a row read back from its file.
        if not isinstance(other, ResultRow):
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


def _estimator_fields(estimator):
    params = dict(estimator.get_params(deep=False) if hasattr(estimator, "get_params") else {})
    if all(k in params for k in GRID_KEYS):
        return {"model": "VPL", **{k: params.pop(k) for k in GRID_KEYS}, "params": params}
    return {"model": "baseline", "params": params}


def row_key(label, n_vq, n_pca, n_llm, params):
    """The key of a configuration: its label, N_VQ, N_PCA, N_LLM and params (as JSON)."""
    return (label, n_vq, n_pca, n_llm, json.dumps(params, sort_keys=True))


# the fields a results file holds, in its column order (then the data checksum of the run)
_ROW_FIELDS = ("label", "model", "n_vq", "n_pca", "n_llm", "params", "protocol", "n_splits",
               "random_state", "scene", "stability", "gesture", "object", "n_windows",
               "n_gestures", "n_objects", "n_stability", "seconds")
_INT_FIELDS = {"n_vq", "n_pca", "n_llm", "n_splits", "random_state", "n_windows",
               "n_gestures", "n_objects", "n_stability"}
_FLOAT_FIELDS = {"scene", "stability", "gesture", "object", "seconds"}
_CSV_COLUMNS = _ROW_FIELDS + ("data_checksum",)
# what must agree between a results file and a run that resumes it
_SIGNATURE = ("protocol", "n_splits", "random_state", "data_checksum", "n_windows_total")


def _file_fields(row):
    return {k: getattr(row, k) for k in _ROW_FIELDS}
_SIGNATURE = ("protocol", "n_splits", "random_state", "data_checksum", "n_windows_total")


@dataclass
class SweepResult:
    """The rows of a sweep and what they were computed on.

    Attributes
    ----------
    rows : list of ResultRow
        One row per configuration: the grid's in grid order, then the baselines, then any
        rows of a resumed file that the grid did not ask for.
    meta : dict
        ``protocol``, ``n_splits``, ``random_state``, ``data_checksum``
        (:func:`vplnet.data.data_checksum` of the windows and the target table, with the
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
        ResultRow or None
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
                         n(r.n_llm), percent(r.scene), percent(r.stability), n_g_ok, n_o_ok,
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
            d = _file_fields(r)
            d["params"] = json.dumps(r.params, sort_keys=True)
            d["data_checksum"] = self.meta.get("data_checksum", "")
            w.writerow(["" if d[c] is None else (repr(d[c]) if isinstance(d[c], float)
                                                  else d[c]) for c in _CSV_COLUMNS])
        write_text_atomically(path, buf.getvalue())

    def to_json(self, path) -> None:
        """Write the rows and `meta` as one JSON document, atomically (NaN as null)."""
        doc = {"format": _FORMAT, "version": _VERSION, "meta": _jsonable(self.meta),
               "rows": [_jsonable(_file_fields(r)) for r in self.rows]}
        write_text_atomically(path, json.dumps(doc, indent=1, allow_nan=False) + "\n")

    def save(self, path) -> None:
        """:meth:`to_json` for a ``.json`` path, else :meth:`to_csv`."""
        (self.to_json if Path(path).suffix.lower() == ".json" else self.to_csv)(path)

    @classmethod
    def from_file(cls, path, *, plain=False) -> SweepResult:
        """Read a results file written by :meth:`to_csv` or :meth:`to_json`.

        Parameters
        ----------
        path : str or path-like
            ``.json``: the JSON document; any other suffix: CSV.
        plain : bool, default=False
            Also read a CSV of rates made by other means: the columns ``model, n_vq,
            n_pca, n_llm, scene, stability`` (and ``label``, optional; others ignored),
            rates in [0, 1], empty ``n_*`` cells for a baseline.

        Returns
        -------
        SweepResult
            With ``computed=0``.  A CSV file gives the `meta` its rows carry (protocol,
            folds, seed, data checksum); the grid is then the rows' configurations.  A
            plain CSV gives ``meta == {"plain": True}`` and rows with only the rates it
            has (the others NaN or 0).

        Raises
        ------
        ValueError
            A file that is not a sweep results file, naming the file and what is wrong.
        """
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
            return cls._from_csv(path, text, plain)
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
            rows.append(ResultRow(**d))
        meta = doc.get("meta", {})
        if not isinstance(meta, dict):
            raise ValueError(f"{path}: \"meta\" should be an object")
        return cls(rows=rows, meta=meta)

    @classmethod
    def _from_csv(cls, path, text, plain=False):
        reader = csv.reader(io.StringIO(text, newline=""))
        header = next(reader, None)
        if header is None or tuple(header) != _CSV_COLUMNS:
            if plain and not {"params", "data_checksum"} <= set(header or ()):
                return cls._from_plain_csv(path, text)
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
            rows.append(ResultRow(**d))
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
            meta["grid"] = [config_of(r) for r in rows]
        return cls(rows=rows, meta=meta)


    @classmethod
    def _from_plain_csv(cls, path, text):
        reader = csv.DictReader(io.StringIO(text, newline=""))
        missing = [c for c in _PLAIN_COLUMNS if c not in (reader.fieldnames or ())]
        if missing:
            raise ValueError(f"{path} is not a sweep results file of vplnet sweep, nor a CSV "
                             f"with the columns {', '.join(_PLAIN_COLUMNS)} (it lacks "
                             f"{', '.join(missing)})")
        rows = [_plain_row(path, line, d) for line, d in enumerate(reader, start=2)]
        if not rows:
            raise ValueError(f"{path}: the sweep results file has no rows")
        return cls(rows=rows, meta={"plain": True})


def _plain_row(path, line, d):
    """The :class:`ResultRow` of one line of a plain CSV of rates."""
    row = {"label": (d.get("label") or d["model"]).strip(), "model": d["model"].strip()}
    for k in GRID_KEYS:
        v = (d[k] or "").strip()
        try:
            row[k] = None if v == "" else int(v)
        except ValueError:
            raise ValueError(f"{path}, line {line}, column {k}: {v!r} is not an "
                             "integer") from None
    for k in ("scene", "stability"):
        v = (d[k] or "").strip()
        try:
            row[k] = float("nan") if v == "" else float(v)
        except ValueError:
            raise ValueError(f"{path}, line {line}, column {k}: {v!r} is not a "
                             "number") from None
        if not (math.isnan(row[k]) or 0.0 <= row[k] <= 1.0):
            raise ValueError(f"{path}, line {line}, column {k}: {row[k]} is not a rate "
                             "in [0, 1]")
    return ResultRow(**row)


def config_of(row):
    """The ``meta["grid"]`` entry of a row's configuration."""
    return {"label": row.label, "n_vq": row.n_vq, "n_pca": row.n_pca, "n_llm": row.n_llm,
            "params": row.params}


def percent(v):
    """A rate as ``"91.0 %"``; ``"n/a"`` for None or NaN."""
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


def check_writable(path) -> None:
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


def signature_mismatch(path, old, new):
    """Why a results file of `old` meta cannot be resumed by a run of `new` meta (protocol,
    folds, seed, data checksum, set size), or None when it can."""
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
                    "(overwrite=True)")
    return None


