"""Model files: a fitted VPL as numpy arrays plus JSON metadata, in one zip (``.npz``).

The layout (format ``"vplnet-model"``, version 2; version 1 files, written before the
descriptor stage, still load):

* ``metadata.json`` -- a plain zip member of UTF-8 JSON: format name and version, the
  vplnet version that wrote it, the estimator class and its ``get_params()``, the classes /
  channel names and their layout, ``n_features_in``, the processing window
  (:meth:`~vplnet.data.Window.to_dict` or null), the fitted descriptor
  (:meth:`~vplnet.features.WindowDescriptor.to_dict`: its name and JSON parameters, or null
  for the paper's raw windows; version 2) and ``n_descriptor_features``, the length of the
  vectors the nets see (version 2), the training data's checksum (sha256 hex
  or null), the creation time, the fitted state's values (``state``), and the name, dtype,
  shape and sha256 of every array;
* ``<name>.npy`` -- one member per array, in numpy's ``.npy`` format, never an object
  array.

So the file is an ordinary ``.npz``: ``np.load(path, allow_pickle=False)`` reads every array
(and ``["metadata.json"]`` gives the JSON bytes), and ``zipfile`` reads the metadata alone.
The members are stored uncompressed: the arrays are dense float64 that deflate shrinks by a
few per cent only, while stored members load at disk speed; zip's CRC-32 and the per-array
sha256 in the metadata still detect a damaged file.

The estimator's arrays and fields are its state (``_get_state`` / ``_from_state``, see
:mod:`vplnet.nets._state` and :mod:`vplnet.nets._vpl_state`); this module writes them in
the container and reads them back through :mod:`vplnet.io._reader`, which bounds and
checks the file before any array is read.  The rebuilt estimator's inference
(``predict``, ``decision_function``, ``channel_outputs``, ``recognise``, ``features``,
``reconstruction_error``) gives bit-identical results.
"""

import datetime
import hashlib
import io
import json
import os
import zipfile
from pathlib import Path

import numpy as np
from sklearn.exceptions import NotFittedError
from sklearn.utils.validation import check_is_fitted

from vplnet._atomic import atomic_path
from vplnet._version import __version__
from vplnet.data import Window
from vplnet.io._reader import (
    ESTIMATORS,
    FORMAT,
    FORMAT_VERSION,
    METADATA,
    ModelFileError,
    open_model,
    read_arrays,
    read_metadata,
    refuse_pickles,
)
from vplnet.nets._state import StateError

__all__ = ["ModelFileError", "load_model", "model_info", "save_model"]

# the metadata's first fields, in their order; the estimator's other fields follow
_HEADER = ("format", "format_version", "vplnet_version", "created", "estimator", "params",
           "params_not_stored", "n_features_in", "feature_names_in", "window", "descriptor",
           "n_descriptor_features", "data_checksum")
_MAX_EXTRA = 64 * 1024  # characters of JSON of save_model's extra=


def _check_model(model, path):
    name = type(model).__name__
    if ESTIMATORS.get(name) is not type(model):
        raise ModelFileError(
            path, f"cannot save a {name}; expected a fitted VPLClassifier or "
                  "HandCameraClassifier.")
    try:
        check_is_fitted(model)
    except NotFittedError:
        raise ModelFileError(
            path, f"the {name} is not fitted (no fitted attributes); call fit before "
                  "save_model.") from None
    if not hasattr(model, "_packed"):
        raise ModelFileError(path, f"the {name} is not fitted (no trained nets); call fit "
                                   "before save_model.")


def save_model(model, path, *, window=None, data_checksum=None, extra=None):
    """Write a fitted classifier to ``path`` atomically (no pickle).

    The file is written to a temporary file in the same folder, flushed to disk and moved
    onto ``path`` with :func:`os.replace`; on any error the temporary file is removed and
    a file already at ``path`` is left as it was.

    Parameters
    ----------
    model : VPLClassifier or HandCameraClassifier
        Fitted.  It is not changed.
    path : str or path-like
        The file, written exactly there (no suffix is added; ``.npz`` is customary).
    window : Window, optional
        The preprocessing that made the model's input windows; stored so that a later
        ``predict`` can use the same steps.  Its ``n_features`` must equal the model's.
    data_checksum : str, optional
        sha256 hex digest of the training data (see :func:`vplnet.data.data_checksum`).
    extra : dict, optional
        A JSON object (str keys; str, numbers, bools, None, lists and objects) stored as
        the metadata's ``extra`` field, e.g. where the model came from (what
        ``vplnet live --teach`` records: the set, its rows and checksum, the scores);
        :func:`model_info` returns it.  Not stored when None (the file is then the same as
        without the argument).  At most 64 KiB of JSON.

    Returns
    -------
    path : pathlib.Path

    Raises
    ------
    ModelFileError
        An unfitted or unsupported model, a bad ``window`` or ``data_checksum``, a folder
        that does not exist; the message names the file.
    """
    path = Path(os.fspath(path))
    _check_model(model, path)
    if window is not None:
        if not isinstance(window, Window):
            raise ModelFileError(
                path, f"window={window!r} is not a vplnet.data.Window; expected a Window "
                      "or None.")
        if window.n_features != model.n_features_in_:
            raise ModelFileError(
                path, f"window {window.size[0]} x {window.size[1]} makes "
                      f"{window.n_features} features, but the model was fitted on "
                      f"{model.n_features_in_}; expected the window that made its input.")
    if data_checksum is not None:
        ok = isinstance(data_checksum, str) and len(data_checksum) == 64 and all(
            ch in "0123456789abcdef" for ch in data_checksum)
        if not ok:
            raise ModelFileError(
                path, f"data_checksum={data_checksum!r} is not a sha256 hex digest; expected "
                      "64 lower-case hexadecimal digits (see vplnet.data.data_checksum) or "
                      "None.")
    if extra is not None:
        if not isinstance(extra, dict):
            raise ModelFileError(path, f"extra={extra!r} is not a dict; expected a JSON "
                                       "object (a dict with str keys) or None.")
        try:
            size = len(json.dumps(extra, allow_nan=False, ensure_ascii=False))
        except (TypeError, ValueError) as e:
            raise ModelFileError(path, f"extra is not plain JSON ({e}); expected str keys "
                                       "and str, number, bool, None, list or dict values."
                                 ) from None
        if size > _MAX_EXTRA:
            raise ModelFileError(path, f"extra is {size} characters of JSON; expected at "
                                       f"most {_MAX_EXTRA}.")
    folder = path.parent
    if not folder.is_dir():
        raise ModelFileError(path, f"folder {str(folder)!r} does not exist; create it first.")
    if path.is_dir():
        raise ModelFileError(path, "is a folder; expected a file name.")

    try:
        arrays, values = model._get_state()
    except StateError as e:
        raise ModelFileError(path, str(e)) from None
    container = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "vplnet_version": __version__,
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "estimator": type(model).__name__,
        "window": None if window is None else window.to_dict(),
        "data_checksum": data_checksum,
    }
    meta = {k: container[k] if k in container else values.pop(k) for k in _HEADER}
    meta.update(values)
    blobs = {}
    entries = {}
    for name, a in arrays.items():
        a = np.ascontiguousarray(a)
        buf = io.BytesIO()
        np.lib.format.write_array(buf, a, allow_pickle=False)
        blobs[name + ".npy"] = buf.getvalue()
        entries[name] = {"dtype": a.dtype.str, "shape": list(a.shape),
                         "sha256": hashlib.sha256(a.tobytes()).hexdigest()}
    meta["arrays"] = entries
    if extra is not None:
        meta["extra"] = json.loads(json.dumps(extra))  # a copy: plain JSON, as read back
    text = json.dumps(meta, indent=1, allow_nan=False, ensure_ascii=False).encode("utf-8")

    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        with zipfile.ZipFile(f, "w", compression=zipfile.ZIP_STORED) as zf:
            zf.writestr(METADATA, text)
            for member, blob in blobs.items():
                zf.writestr(member, blob)
        f.flush()
        os.fsync(f.fileno())
    _fsync_folder(folder)
    return path


def _fsync_folder(folder):
    """Make the rename durable where the platform allows it (best effort)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def model_info(path):
    """The metadata of a model file, without loading its arrays.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    info : dict
        The parsed ``metadata.json`` (see the module notes) plus ``"path"`` and
        ``"file_size"`` (bytes).

    Raises
    ------
    ModelFileError
        Not a model file, damaged or truncated, or of a newer format version.
    """
    path = Path(os.fspath(path))
    with open_model(path) as zf:
        meta = read_metadata(zf, path)
        meta["file_size"] = zf.file_size
    meta["path"] = str(path)
    return meta


def _build(meta, arrays, path):
    """The estimator of the metadata's class from its state (ModelFileError naming the
    file where the state is not one that vplnet wrote)."""
    try:
        return ESTIMATORS[meta["estimator"]]._from_state(arrays, meta)
    except StateError as e:
        raise ModelFileError(path, str(e)) from None
    except (KeyError, TypeError, ValueError, AttributeError) as e:
        # ValueError includes scikit-learn's InvalidParameterError
        what = f"missing field {e}" if isinstance(e, KeyError) else str(e)
        raise ModelFileError(
            path, f"the fitted state in the metadata is inconsistent ({what}); expected a "
                  f"{meta['estimator']} as written by vplnet.io.save_model.") from None


def load_model(path):
    """Read a classifier written by :func:`save_model` (no pickle, no code executed).

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    model : VPLClassifier or HandCameraClassifier
        Fitted; its inference gives the same results as the saved model's, bit for bit.
        The window and data checksum it was saved with are in :func:`model_info`
        (``Window.from_dict(model_info(path)["window"])``).

    Raises
    ------
    ModelFileError
        Not a model file (foreign), damaged, truncated or corrupted, of a newer format
        version, with a member that needs pickle, with missing or inconsistent arrays, or
        of an unknown estimator class; the message names the file and the field.
    """
    path = Path(os.fspath(path))
    with open_model(path) as zf:
        meta = read_metadata(zf, path)
        refuse_pickles(zf, path)
        arrays = read_arrays(zf, path, meta)
    return _build(meta, arrays, path)
