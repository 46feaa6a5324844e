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
  or null), the creation time, and the name, dtype, shape and sha256 of every array;
* ``<name>.npy`` -- one member per array, in numpy's ``.npy`` format, never an object
  array.

So the file is an ordinary ``.npz``: ``np.load(path, allow_pickle=False)`` reads every array
(and ``["metadata.json"]`` gives the JSON bytes), and ``zipfile`` reads the metadata alone.
The members are stored uncompressed: the arrays are dense float64 that deflate shrinks by a
few per cent only, while stored members load at disk speed; zip's CRC-32 and the per-array
sha256 in the metadata still detect a damaged file.

Loading executes no code from the file: JSON is parsed, ``.npy`` headers are checked before
any data is read, and a member whose dtype needs pickle is refused without unpickling.
Loading is bounded, so a crafted file is refused fast and in little memory: only a regular
file of at most 4 GiB is opened (never a FIFO or a device); the archive has at most 1024
members, each a plain file with a safe name, listed once, not encrypted, stored within the
file, and every array member is stored uncompressed (a deflated member could unpack to any
size); ``metadata.json`` is at most 16 MiB, nested at most 32 levels, and is read in chunks
up to its declared size; every array's dtype and shape in the metadata must agree with the
shapes the metadata implies and with its member's size before its data are read, and then
exactly that many bytes are read into the array; the stored window must make
``n_features_in`` features. The estimator is rebuilt from the arrays, so its inference
(``predict``, ``decision_function``, ``channel_outputs``, ``recognise``, ``features``,
``reconstruction_error``) gives bit-identical results. The nested estimators are restored
in a reduced form, enough for their inference (``predict`` / ``transform`` /
``reconstruction_error``): ``quantizer_`` has no ``labels_``; each of ``llm_nets_`` has
``quantizer_ = None`` (its node placement on the training data is not kept).
"""

from __future__ import annotations

import datetime
import hashlib
import io
import json
import math
import os
import struct
import zipfile
import zlib
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from vplnet._atomic import atomic_path

__all__ = ["ModelFileError", "data_checksum", "load_model", "model_info", "save_model"]

FORMAT = "vplnet-model"
FORMAT_VERSION = 2  # 2: the descriptor stage (fields "descriptor", "n_descriptor_features")
_METADATA = "metadata.json"
_ESTIMATORS = ("HandCameraClassifier", "VPLClassifier")
# Bounds of what a model file may hold (see docs/security.md, "Files vplnet reads").
_MAX_METADATA = 16 * 2**20  # bytes of metadata.json; a larger metadata member is not ours
_MAX_JSON_DEPTH = 32  # nesting of metadata.json (vplnet writes about 6 levels)
_MAX_FILE = 4 * 2**30  # bytes of the whole file
_MAX_MEMBERS = 1024  # zip members (vplnet writes about 16)
_MAX_NPY_HEADER = 4096  # bytes of a .npy member's header (vplnet's are 128)


class ModelFileError(ValueError):
    """A model file that cannot be written or read; the message names the file.

    Attributes
    ----------
    path : str
        The file.
    """

    def __init__(self, path, message):
        self.path = str(path)
        super().__init__(f"{path}: {message}")


# ----------------------------------------------------------------------------------------
# checksum


def data_checksum(X, y=None, *, n_rows=None):
    """sha256 of training data: the bytes, shape and dtype of ``X`` (and ``y``).

    Parameters
    ----------
    X : array-like, or an iterator of 2-D arrays
        The windows; or their row blocks in order (e.g. the ``X`` parts of
        :meth:`vplnet.data.ImageSet.iter_batches`), for data that do not fit in memory:
        the checksum is then that of the blocks stacked.
    y : array-like, optional
        The labels or target table; object arrays (e.g. tables of str) are hashed as
        their ``str`` values.
    n_rows : int, required when ``X`` is an iterator
        The total number of rows of the blocks (the hash starts with the shape).

    Returns
    -------
    checksum : str
        64 hexadecimal digits.  The same data in the same dtype and shape gives the same
        checksum, in any memory layout.

    Raises
    ------
    ValueError
        Blocks without ``n_rows``, blocks of different widths or dtypes, or blocks whose
        rows do not add up to ``n_rows``.
    """
    h = hashlib.sha256(b"vplnet-data-checksum-1\n")
    if isinstance(X, Iterator):
        _update_blocks(h, "X", X, n_rows)
    else:
        _update(h, "X", X)
    _update(h, "y", y)
    return h.hexdigest()


def _as_bytes_array(a):
    a = np.asarray(a)
    if a.dtype.hasobject:
        a = np.vectorize(lambda v: "" if v is None else str(v), otypes=[str])(a) \
            if a.size else a.astype(str)
    return np.ascontiguousarray(a)


def _update(h, name, a):
    if a is None:
        h.update(f"{name}:none\n".encode())
        return
    a = _as_bytes_array(a)
    h.update(f"{name}:{a.dtype.str}:{list(a.shape)}\n".encode())
    h.update(a.tobytes())


def _update_blocks(h, name, blocks, n_rows):
    if n_rows is None:
        raise ValueError("data_checksum of row blocks needs n_rows (the total number of rows).")
    first = None
    seen = 0
    for block in blocks:
        block = _as_bytes_array(block)
        if block.ndim != 2:
            raise ValueError(f"data_checksum: a block has shape {block.shape}; expected 2-D.")
        if first is None:
            first = block
            h.update(f"{name}:{block.dtype.str}:{[int(n_rows), block.shape[1]]}\n".encode())
        elif block.shape[1] != first.shape[1] or block.dtype != first.dtype:
            raise ValueError(
                f"data_checksum: a block of {block.shape[1]} columns ({block.dtype}) after "
                f"blocks of {first.shape[1]} ({first.dtype}); all blocks must match.")
        h.update(block.tobytes())
        seen += len(block)
    if first is None or seen != n_rows:
        raise ValueError(f"data_checksum: the blocks hold {seen} rows; n_rows={n_rows}.")


# ----------------------------------------------------------------------------------------
# saving


def _classes():
    from vplnet.nets import HandCameraClassifier, VPLClassifier

    return {"HandCameraClassifier": HandCameraClassifier, "VPLClassifier": VPLClassifier}


def _jsonable(v):
    """``v`` as JSON (tuples as lists), or raise TypeError."""
    if v is None or isinstance(v, (bool, str)):
        return v
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v)
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    raise TypeError(type(v).__name__)


def _params(est):
    """``(params, not_stored)``: JSON-able ``get_params(deep=False)``; others become None."""
    out, skipped = {}, []
    for k, v in sorted(est.get_params(deep=False).items()):
        try:
            out[k] = _jsonable(v)
        except TypeError:
            out[k], skipped = None, skipped + [k]
    return out, skipped


def _str_list(a):
    return [str(v) for v in a]


def _order(a):
    """The memory order of ``a`` (``"F"`` or ``"C"``): a product's rounding depends on it."""
    return "F" if a.flags.f_contiguous and not a.flags.c_contiguous else "C"


def _state(model, path):
    """``(metadata_part, arrays)`` of a fitted VPL."""
    pk = model._packed[np.dtype(np.float64)]
    n_cells, n_features = pk.means.shape
    pca, llm = model.pca_nets_, model.llm_nets_
    q_max = pk.comps.shape[1]
    ev = np.zeros((n_cells, q_max))
    for c, p in enumerate(pca):
        if p is not None:
            ev[c, :p.n_components_] = p.explained_variance_
    vq = model.quantizer_
    arrays = {
        "cell_sizes": np.asarray(model.cell_sizes_, dtype=np.int64),
        "vq/centres": pk.refs,
        "vq/centres_sq": pk.refs_sq,
        "vq/win_frequencies": np.asarray(vq.win_frequencies_, dtype=np.float64),
        "pca/means": pk.means,
        "pca/components": pk.comps,
        "pca/bias": pk.bias,
        "pca/n_components": np.array([0 if p is None else p.n_components_ for p in pca],
                                     dtype=np.int64),
        "pca/explained_variance": ev,
        "llm/n_nodes": np.array([len(c) for c in pk.centres], dtype=np.int64),
        "llm/centres": np.concatenate(pk.centres),
        "llm/outputs": np.concatenate(pk.outputs),
        "llm/jacobians": np.concatenate(pk.jacobians),
        "llm/sigmas": np.asarray(pk.sigmas, dtype=np.float64),
    }
    state = {
        "fit_dtype": model.reference_vectors_.dtype.name,
        "tie_seed": int(model._tie_seed),
        "cell_tau": float(getattr(model, "_cell_tau", 0.0)),  # cell_assignment="soft"
        "quantizer": {"params": _params(vq)[0], "tie_seed": int(vq._tie_seed),
                      "inertia": float(vq.inertia_), "n_iter": int(vq.n_iter_)},
        "pca": [None if p is None else {"params": _params(p)[0], "n_iter": int(p.n_iter_),
                                        "solver": str(getattr(p, "solver_", p.solver)),
                                        "components_order": _order(p.components_)}
                for p in pca],
        "llm": [{"params": _params(m)[0], "n_iter": int(m.n_iter_)} for m in llm],
    }
    meta = {"n_cells": int(n_cells), "q_max": int(q_max)}
    if type(model).__name__ == "VPLClassifier":
        classes = np.asarray(model.classes_)
        kind = classes.dtype.kind
        if kind == "O":
            if not all(isinstance(v, str) for v in classes):
                raise ModelFileError(
                    path, f"classes_ of {type(model).__name__} hold non-str objects "
                          f"({sorted({type(v).__name__ for v in classes})}); only numbers, "
                          "bools and str can be stored without pickle.")
            arrays["classes"] = classes.astype(str)
        elif kind in "biufUS":
            arrays["classes"] = classes
        else:
            raise ModelFileError(
                path, f"classes_ have dtype {classes.dtype}; expected numbers, bools or str.")
        state["classes_dtype"] = "object" if kind == "O" else arrays["classes"].dtype.str
        meta["classes"] = classes.tolist() if kind in "biufO" else _str_list(classes)
        meta["channels"] = {"names": _str_list(classes), "groups": None}
    else:
        meta["classes"] = None
        meta["channels"] = {
            "names": _str_list(model.channel_names_),
            "groups": {"gesture": _str_list(model.gesture_classes_),
                       "object": _str_list(model.object_classes_),
                       "stability": _str_list(model.stability_classes_)},
        }
    meta["n_channels"] = len(meta["channels"]["names"])
    meta["state"] = state
    return meta, arrays


def _check_model(model, path):
    from sklearn.exceptions import NotFittedError
    from sklearn.utils.validation import check_is_fitted

    classes = _classes()
    name = type(model).__name__
    if classes.get(name) is not type(model):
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


def save_model(model, path, *, window=None, data_checksum=None):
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
        sha256 hex digest of the training data (see :func:`data_checksum`).

    Returns
    -------
    path : pathlib.Path

    Raises
    ------
    ModelFileError
        An unfitted or unsupported model, a bad ``window`` or ``data_checksum``, a folder
        that does not exist; the message names the file.
    """
    from vplnet._version import __version__
    from vplnet.data import Window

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
                      "64 lower-case hexadecimal digits (see vplnet.io.data_checksum) or "
                      "None.")
    folder = path.parent
    if not folder.is_dir():
        raise ModelFileError(path, f"folder {str(folder)!r} does not exist; create it first.")
    if path.is_dir():
        raise ModelFileError(path, "is a folder; expected a file name.")

    part, arrays = _state(model, path)
    params, not_stored = _params(model)
    descriptor, fitted_descriptor = _descriptor_dicts(model, path)
    params["descriptor"] = descriptor
    not_stored = [k for k in not_stored if k != "descriptor"]
    meta = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "vplnet_version": __version__,
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "estimator": type(model).__name__,
        "params": params,
        "params_not_stored": not_stored,
        "n_features_in": int(model.n_features_in_),
        "feature_names_in": (_str_list(model.feature_names_in_)
                             if hasattr(model, "feature_names_in_") else None),
        "window": None if window is None else window.to_dict(),
        "descriptor": fitted_descriptor,
        "n_descriptor_features": int(model.reference_vectors_.shape[1]),
        "data_checksum": data_checksum,
        **{k: v for k, v in part.items() if k != "state"},
        "n_training_windows": int(np.sum(model.cell_sizes_)),
        "state": part["state"],
    }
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
    text = json.dumps(meta, indent=1, allow_nan=False, ensure_ascii=False).encode("utf-8")

    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        with zipfile.ZipFile(f, "w", compression=zipfile.ZIP_STORED) as zf:
            zf.writestr(_METADATA, text)
            for member, blob in blobs.items():
                zf.writestr(member, blob)
        f.flush()
        os.fsync(f.fileno())
    _fsync_folder(folder)
    return path


def _descriptor_dicts(model, path):
    """``(descriptor parameter, fitted descriptor)`` as JSON dicts (or None): only the
    descriptors of :mod:`vplnet.features`, whose state is their parameters, are stored."""
    from vplnet.features import WindowDescriptor

    out = []
    for what, d in (("descriptor", model.descriptor), ("descriptor_",
                                                         getattr(model, "descriptor_", None))):
        if d is None:
            out.append(None)
            continue
        if not isinstance(d, WindowDescriptor):
            raise ModelFileError(
                path, f"the model's {what} {d!r} cannot be stored in a model file: only the "
                      "descriptors of vplnet.features (e.g. HOG(), Raw()), whose state is "
                      "their JSON parameters, can; refit with one of them.")
        try:
            out.append(d.to_dict())
        except TypeError as e:
            raise ModelFileError(path, f"the model's {what} cannot be stored: {e}.") from None
    return tuple(out)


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


# ----------------------------------------------------------------------------------------
# reading


class _ModelZip(zipfile.ZipFile):
    """A zip archive over a file object that it closes with itself."""

    def __init__(self, file, size):
        self.file_size = size  # bytes of the whole file, from fstat of the open file
        self._own_file = file
        try:
            super().__init__(file)
        except BaseException:
            file.close()
            raise

    def close(self):
        try:
            super().close()
        finally:
            self._own_file.close()


def _open(path):
    """The zip archive at ``path``, or a ModelFileError saying what the file is.

    Only a regular file of at most ``_MAX_FILE`` bytes is opened (a FIFO, a device or a
    symbolic link to one is refused without blocking), and its members are checked
    (:func:`_check_members`) before any is read.
    """
    from vplnet._files import FileRefused, open_regular

    path = Path(os.fspath(path))
    try:
        f = open_regular(path, max_bytes=_MAX_FILE, expected="a vplnet model file")
    except FileRefused as e:
        raise ModelFileError(path, e.reason + ".") from None
    try:
        size = os.fstat(f.fileno()).st_size
        head = f.read(4)
        f.seek(0)
    except OSError as e:
        f.close()
        raise ModelFileError(path, f"cannot be read ({e.strerror or e}).") from None
    try:
        zf = _ModelZip(f, size)
    except (zipfile.BadZipFile, OSError, ValueError, EOFError, KeyError,
            IndexError, struct.error, NotImplementedError, RuntimeError) as e:
        if head == b"PK\x03\x04":
            raise ModelFileError(
                path, f"is a damaged or truncated zip archive ({e}); expected a complete "
                      "vplnet model file (write it again).") from None
        raise ModelFileError(
            path, f"is not a vplnet model file: not a zip/npz archive (starts with "
                  f"{head!r}); expected a file written by vplnet.io.save_model.") from None
    try:
        _check_members(zf, path)
    except BaseException:
        zf.close()
        raise
    return zf


_ZIP_KINDS = {0o120000: "symbolic link", 0o010000: "FIFO", 0o020000: "character device",
              0o060000: "block device", 0o040000: "folder", 0o140000: "socket"}


def _check_members(zf, path):
    """Refuse what no vplnet model file holds, from the central directory alone: too many
    members, a name listed twice or unsafe (absolute, ``..``, backslash, NUL), a member
    that is not a plain file (symbolic link, device, FIFO, folder), an encrypted member,
    array members that are compressed (vplnet stores them; a deflated member could unpack
    to any size), and members whose stored bytes do not fit in the file."""
    infos = zf.infolist()
    if len(infos) > _MAX_MEMBERS:
        raise ModelFileError(path, f"the archive has {len(infos)} members; expected at most "
                                   f"{_MAX_MEMBERS} (a vplnet model file has about 16).")
    seen = {}
    stored_total = 0
    for info in infos:
        name = info.filename
        seen[name] = seen.get(name, 0) + 1
        parts = name.replace("\\", "/").split("/")
        if (not name or name.startswith("/") or "\\" in name or "\0" in name
                or ".." in parts or ":" in parts[0]):
            raise ModelFileError(path, f"member {name!r} has an unsafe name (absolute, "
                                       "'..', a backslash or a NUL); refused.")
        mode = info.external_attr >> 16
        kind = _ZIP_KINDS.get(mode & 0o170000)
        if kind is None and name.endswith("/"):
            kind = "folder"
        if kind is not None:
            raise ModelFileError(path, f"member {name!r} is a {kind} (mode {mode:o}); a "
                                       "vplnet model file holds plain file members only; "
                                       "refused.")
        if info.flag_bits & 0x1:
            raise ModelFileError(path, f"member {name!r} is encrypted; a vplnet model file "
                                       "is not; refused.")
        if name != _METADATA and info.compress_type != zipfile.ZIP_STORED:
            method = {zipfile.ZIP_DEFLATED: "deflate", zipfile.ZIP_BZIP2: "bzip2",
                      zipfile.ZIP_LZMA: "lzma"}.get(info.compress_type,
                                                    f"method {info.compress_type}")
            raise ModelFileError(
                path, f"member {name!r} is compressed ({method}, {info.compress_size} "
                      f"bytes that unpack to {info.file_size}); vplnet model files store "
                      "their arrays uncompressed; refused.")
        if name == _METADATA and info.compress_type not in (zipfile.ZIP_STORED,
                                                            zipfile.ZIP_DEFLATED):
            raise ModelFileError(path, f"member {name!r} uses compression method "
                                       f"{info.compress_type}; expected stored or deflate.")
        end = info.header_offset + info.compress_size
        stored_total += info.compress_size
        if info.compress_type == zipfile.ZIP_STORED and info.compress_size != info.file_size:
            raise ModelFileError(path, f"member {name!r} is stored with {info.compress_size} "
                                       f"bytes but declares {info.file_size}; refused.")
        if end > zf.file_size or stored_total > zf.file_size:
            raise ModelFileError(
                path, f"member {name!r} declares {info.compress_size} bytes at offset "
                      f"{info.header_offset}, but the file is only {zf.file_size} bytes "
                      "(a damaged or crafted archive); refused.")
    twice = sorted(n for n, k in seen.items() if k > 1)
    if twice:
        raise ModelFileError(path, f"member {twice[0]!r} appears {seen[twice[0]]} times in "
                                   "the archive; refused (which one is meant?).")


def _read_metadata(zf, path):
    try:
        info = zf.getinfo(_METADATA)
    except KeyError:
        raise ModelFileError(
            path, f"is not a vplnet model file: the archive has no {_METADATA} member "
                  f"(members: {sorted(zf.namelist())[:5]}); expected a file written by "
                  "vplnet.io.save_model.") from None
    if info.file_size > _MAX_METADATA:
        raise ModelFileError(path, f"{_METADATA} is {info.file_size} bytes; expected at "
                                   f"most {_MAX_METADATA}.")
    try:  # in chunks, at most the declared size: zipfile stops there (a longer stream
        # fails its CRC), and a deflated member is never unpacked further than a chunk
        parts, total = [], 0
        with zf.open(info) as f:
            while total <= _MAX_METADATA:
                part = f.read(1 << 20)
                if not part:
                    break
                parts.append(part)
                total += len(part)
        raw = b"".join(parts)
    except (zipfile.BadZipFile, OSError, EOFError, ValueError, zlib.error) as e:
        raise ModelFileError(path, f"{_METADATA} is damaged ({e}).") from None
    if len(raw) > _MAX_METADATA:
        raise ModelFileError(path, f"{_METADATA} is over {_MAX_METADATA} bytes; expected at "
                                   f"most {_MAX_METADATA}.")
    try:
        meta = json.loads(raw.decode("utf-8"))
    except RecursionError:
        raise ModelFileError(path, f"{_METADATA} nests too many levels deep; expected at "
                                   f"most {_MAX_JSON_DEPTH}.") from None
    except (UnicodeDecodeError, ValueError) as e:
        raise ModelFileError(path, f"{_METADATA} is not valid UTF-8 JSON ({e}).") from None
    depth = _json_depth(meta)
    if depth > _MAX_JSON_DEPTH:
        raise ModelFileError(path, f"{_METADATA} nests {depth} levels deep; expected at most "
                                   f"{_MAX_JSON_DEPTH}.")
    if not isinstance(meta, dict):
        raise ModelFileError(path, f"{_METADATA} holds a {type(meta).__name__}; expected a "
                                   "JSON object.")
    fmt = meta.get("format")
    if fmt != FORMAT:
        raise ModelFileError(
            path, f"field 'format' is {fmt!r}; expected {FORMAT!r} (not a vplnet model "
                  "file).")
    version = meta.get("format_version")
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise ModelFileError(
            path, f"field 'format_version' is {version!r}; expected a positive integer.")
    if version > FORMAT_VERSION:
        from vplnet._version import __version__

        raise ModelFileError(
            path, f"field 'format_version' is {version}: written by a newer vplnet "
                  f"{meta.get('vplnet_version', '?')}; this vplnet {__version__} reads "
                  f"format version {FORMAT_VERSION} and older; upgrade vplnet.")
    name = meta.get("estimator")
    if name not in _ESTIMATORS:
        raise ModelFileError(
            path, f"field 'estimator' is {name!r}; expected one of {list(_ESTIMATORS)}.")
    if meta.get("window") is not None:
        from vplnet.data import Window

        try:
            window = Window.from_dict(meta["window"])
        except (ValueError, TypeError) as e:
            raise ModelFileError(path, f"field 'window' is {meta['window']!r}: {e}") from None
        n_in = meta.get("n_features_in")
        if window.n_features != n_in:  # before a window of any size is cut from an image
            raise ModelFileError(
                path, f"field 'window' makes {window.size[0]} x {window.size[1]} = "
                      f"{window.n_features} features, but field 'n_features_in' is "
                      f"{n_in!r}; expected the window that made the model's input.")
    return meta


def _json_depth(value):
    """How many levels of lists and objects ``value`` nests (0 for a scalar), counted
    without recursion and only up to one past ``_MAX_JSON_DEPTH``."""
    depth, level = 0, [value]
    while depth <= _MAX_JSON_DEPTH:
        containers = [x for x in level if isinstance(x, (list, dict))]
        if not containers:
            break
        depth += 1
        level = [v for x in containers for v in (x.values() if isinstance(x, dict) else x)]
    return depth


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
    with _open(path) as zf:
        meta = _read_metadata(zf, path)
        meta["file_size"] = zf.file_size
    meta["path"] = str(path)
    return meta


def _field(meta, path, key, kind, what):
    v = meta.get(key)
    if kind is int:
        ok = isinstance(v, int) and not isinstance(v, bool) and v >= 0
    else:
        ok = isinstance(v, kind)
    if not ok:
        raise ModelFileError(path, f"field {key!r} is {v!r}; expected {what}.")
    return v


def _expected_shapes(meta, path):
    n_cells = _field(meta, path, "n_cells", int, "the number of cells (an integer >= 1)")
    _field(meta, path, "n_features_in", int, "the number of input features")
    # the nets live in the descriptor's output space (format 1: the windows themselves)
    key = "n_descriptor_features" if "n_descriptor_features" in meta else "n_features_in"
    d = _field(meta, path, key, int, "the number of features the nets see")
    if meta.get("descriptor") is None and d != meta["n_features_in"]:
        raise ModelFileError(
            path, f"field 'n_descriptor_features' is {d} but n_features_in is "
                  f"{meta['n_features_in']}; without a descriptor the nets see the windows "
                  "themselves, so they must be equal.")
    q = _field(meta, path, "q_max", int, "the padded number of components")
    C = _field(meta, path, "n_channels", int, "the number of channels")
    if n_cells < 1 or d < 1 or C < 1:
        raise ModelFileError(path, f"fields n_cells={n_cells}, n_features_in={d}, "
                                   f"n_channels={C}; expected each >= 1.")
    L = None  # total LLM nodes, known from llm/n_nodes
    shapes = {
        "cell_sizes": ("i", (n_cells,)),
        "vq/centres": ("f", (n_cells, d)),
        "vq/centres_sq": ("f", (n_cells,)),
        "vq/win_frequencies": ("f", (n_cells,)),
        "pca/means": ("f", (n_cells, d)),
        "pca/components": ("f", (n_cells, q, d)),
        "pca/bias": ("f", (n_cells, q)),
        "pca/n_components": ("i", (n_cells,)),
        "pca/explained_variance": ("f", (n_cells, q)),
        "llm/n_nodes": ("i", (n_cells,)),
        "llm/centres": ("f", (L, q)),
        "llm/outputs": ("f", (L, C)),
        "llm/jacobians": ("f", (L, C, q)),
        "llm/sigmas": ("f", (n_cells,)),
    }
    if meta["estimator"] == "VPLClassifier":
        shapes["classes"] = (None, (C,))
    return shapes


def _entry_dtype(path, name, entry, kind):
    """The dtype of array ``name`` that the metadata gives, checked against ``kind``
    ("f" floats, "i" integers, None: the classes' numbers, bools or str)."""
    text = entry.get("dtype")
    try:
        if not isinstance(text, str):
            raise TypeError
        dtype = np.dtype(text)
    except Exception:  # noqa: BLE001 -- numpy raises TypeError, ValueError, SyntaxError...
        raise ModelFileError(path, f"array {name!r}: field 'arrays' gives dtype {text!r}, "
                                   "which is not a numpy dtype; expected e.g. '<f8'.") from None
    if dtype.hasobject:
        raise ModelFileError(path, f"array {name!r} has dtype object, which needs pickle to "
                                   "load; refused (vplnet model files hold plain numeric "
                                   "and str arrays only).")
    allowed = {"f": "f", "i": "iu", None: "biufUS"}[kind]
    if dtype.kind not in allowed or dtype.names is not None or dtype.subdtype is not None \
            or dtype.itemsize == 0 or (dtype.kind in "biuf" and dtype.itemsize > 16):
        what = {"f": "floats", "i": "integers", None: "numbers, bools or str"}[kind]
        raise ModelFileError(path, f"array {name!r} has dtype {dtype}; expected {what}.")
    return dtype


def _check_entries(zf, path, shapes, entries):
    """Check every array's entry in the metadata against the shapes the metadata implies,
    and every member's size against its entry, before any array data is read (so no
    member can make the reader allocate more than the file holds)."""
    free = {}  # the size that the metadata leaves open (LLM nodes), from the first entry
    for name, (kind, shape) in shapes.items():
        entry = entries.get(name)
        if not isinstance(entry, dict):
            raise ModelFileError(path, f"field 'arrays' has no entry for {name!r}; the "
                                       "file is incomplete.")
        dtype = _entry_dtype(path, name, entry, kind)
        got = entry.get("shape")
        if not isinstance(got, list) or not all(
                isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in got):
            raise ModelFileError(path, f"array {name!r}: field 'arrays' gives shape {got!r}; "
                                       "expected a list of non-negative integers.")
        want = tuple(free.setdefault("L", got[0] if got else -1) if v is None else v
                     for v in shape)
        if tuple(got) != want:
            raise ModelFileError(
                path, f"array {name!r} has shape {tuple(got)}; expected {want} from the "
                      "metadata (n_cells, n_features_in, q_max, n_channels).")
        member = name + ".npy"
        try:
            info = zf.getinfo(member)
        except KeyError:
            raise ModelFileError(path, f"array {name!r} is missing (no member {member!r}); "
                                       "the file is incomplete.") from None
        nbytes = math.prod(got) * dtype.itemsize
        if not 10 <= info.file_size - nbytes <= _MAX_NPY_HEADER:
            raise ModelFileError(
                path, f"member {member!r} holds {info.file_size} bytes; the metadata's dtype "
                      f"{dtype.str} and shape {got} need {nbytes} plus a header of at most "
                      f"{_MAX_NPY_HEADER}; refused.")


def _read_array(zf, path, name, entry):
    """Array ``name`` read from its member: the ``.npy`` header first (no object dtype,
    the dtype and shape of the metadata's ``entry``), then exactly its bytes, in chunks
    into the array (no copy of the member in memory), then its sha256."""
    member = name + ".npy"
    try:
        info = zf.getinfo(member)
    except KeyError:
        raise ModelFileError(path, f"array {name!r} is missing (no member {member!r}); "
                                   "the file is incomplete.") from None
    try:
        with zf.open(info) as f:
            major, _ = np.lib.format.read_magic(f)
            if major not in (1, 2, 3):
                raise ValueError(f"unsupported .npy version {major}")
            header = (np.lib.format.read_array_header_1_0 if major == 1
                      else np.lib.format.read_array_header_2_0)
            shape, fortran, dtype = header(f, max_header_size=_MAX_NPY_HEADER)
            if dtype.hasobject:
                raise ModelFileError(
                    path, f"array {name!r} has dtype {dtype} which needs pickle to load; "
                          "refused (vplnet model files hold plain numeric and str arrays "
                          "only).")
            if entry is not None:
                want = (entry.get("dtype"), entry.get("shape"))
                if (dtype.str, list(shape)) != want:
                    raise ModelFileError(
                        path, f"array {name!r} has dtype {dtype.str} and shape "
                              f"{list(shape)}; the metadata says {want[0]} and {want[1]}.")
            count = math.prod(shape)
            if count * dtype.itemsize > info.file_size:
                raise ValueError(f"its header announces {count * dtype.itemsize} bytes of "
                                 f"data in a member of {info.file_size}")
            a = np.empty(count, dtype=dtype)
            view = memoryview(a.view(np.uint8)) if a.nbytes else memoryview(b"")
            pos, chunk = 0, 1 << 20
            while pos < len(view):
                n = f.readinto(view[pos:pos + chunk])
                if not n:
                    raise EOFError("the member ends inside the array data")
                pos += n
            if f.read(1):
                raise ModelFileError(
                    path, f"member {member!r} holds {info.file_size} bytes, more than its "
                          f"header and {a.nbytes} bytes of data; refused.")
    except ModelFileError:
        raise
    except Exception as e:  # noqa: BLE001 -- any header/data error is a damaged file
        raise ModelFileError(path, f"array {name!r} is damaged ({e}).") from None
    a = a.reshape(shape[::-1]).T if fortran else a.reshape(shape)
    if entry is not None:
        digest = hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()
        if digest != entry.get("sha256"):
            raise ModelFileError(
                path, f"array {name!r} is corrupted: its sha256 is {digest[:12]}..., the "
                      f"metadata says {str(entry.get('sha256'))[:12]}...")
    return a


def _npy_dtype(buf):
    major, _ = np.lib.format.read_magic(buf)
    if major == 1:
        _, _, dtype = np.lib.format.read_array_header_1_0(buf)
    elif major == 2:
        _, _, dtype = np.lib.format.read_array_header_2_0(buf)
    else:
        raise ValueError(f"unsupported .npy version {major}")
    return dtype


def _refuse_pickles(zf, path):
    """Refuse the file if any ``.npy`` member's dtype needs pickle (headers only)."""
    for info in zf.infolist():
        if not info.filename.endswith(".npy"):
            continue
        try:
            with zf.open(info) as f:
                dtype = _npy_dtype(io.BytesIO(f.read(min(info.file_size, 1 << 16))))
        except Exception:  # noqa: BLE001 -- a damaged header is reported when read
            continue
        if dtype.hasobject:
            raise ModelFileError(
                path, f"member {info.filename!r} holds an object array (dtype {dtype}), "
                      "which needs pickle to load; refused (vplnet model files hold "
                      "plain numeric and str arrays only).")


def _read_arrays(zf, path, meta):
    shapes = _expected_shapes(meta, path)
    entries = meta.get("arrays")
    if not isinstance(entries, dict):
        raise ModelFileError(path, f"field 'arrays' is {entries!r}; expected a mapping of "
                                   "array names to dtype, shape and sha256.")
    _check_entries(zf, path, shapes, entries)
    arrays = {}
    for name, (kind, shape) in shapes.items():
        a = _read_array(zf, path, name, entries[name])
        if kind is not None and a.dtype.kind not in (kind + "u" if kind == "i" else kind):
            raise ModelFileError(path, f"array {name!r} has dtype {a.dtype}; expected "
                                       f"{'integers' if kind == 'i' else 'floats'}.")
        arrays[name] = a
    n_nodes = arrays["llm/n_nodes"]
    if (n_nodes < 1).any():
        raise ModelFileError(path, f"array 'llm/n_nodes' is {n_nodes.tolist()}; expected "
                                   "at least one node per cell.")
    shapes = {k: (s[0], tuple(int(n_nodes.sum()) if v is None else v for v in s[1]))
              for k, s in shapes.items()}
    for name, (_, shape) in shapes.items():
        if arrays[name].shape != shape:
            raise ModelFileError(
                path, f"array {name!r} has shape {arrays[name].shape}; expected {shape} "
                      f"from the metadata (n_cells, n_features_in, q_max, n_channels).")
        if arrays[name].dtype.kind == "f" and not np.isfinite(arrays[name]).all():
            raise ModelFileError(path, f"array {name!r} has NaN or infinite values; "
                                       "expected finite numbers.")
    q = arrays["pca/n_components"]
    if (q < 0).any() or (q > meta["q_max"]).any():
        raise ModelFileError(path, f"array 'pca/n_components' is {q.tolist()}; expected "
                                   f"values in [0, {meta['q_max']}].")
    return arrays


def _tuples(params):
    return {k: tuple(v) if isinstance(v, list) else v for k, v in params.items()}


def _descriptor(d, path, field):
    from vplnet.features import descriptor_from_dict

    try:
        return descriptor_from_dict(d)
    except ValueError as e:
        raise ModelFileError(path, f"field {field!r}: {e}") from None


def _build(meta, arrays, path):
    from sklearn.utils._param_validation import InvalidParameterError

    from vplnet.nets import AEVQuantizer, LocalLinearMap, SangerPCA
    from vplnet.nets._vpl import _Packed

    cls = _classes()[meta["estimator"]]
    state = _field(meta, path, "state", dict, "a JSON object with the fitted state")
    try:
        params = dict(_field(meta, path, "params", dict, "a JSON object"))
        if params.get("descriptor") is not None:
            params["descriptor"] = _descriptor(params["descriptor"], path, "params.descriptor")
        model = cls(**_tuples(params))
        model._validate_params()
        fit_dtype = np.dtype(state["fit_dtype"])
        n_cells, n_in, q_max = meta["n_cells"], meta["n_features_in"], meta["q_max"]
        model.descriptor_ = None
        d = n_in
        if meta.get("descriptor") is not None:
            model.descriptor_ = _descriptor(meta["descriptor"], path, "descriptor")
            try:
                model.descriptor_.fitted_for(n_in)
            except ValueError as e:
                raise ModelFileError(path, f"field 'descriptor' does not fit n_features_in="
                                           f"{n_in}: {e}") from None
            d = model.descriptor_.n_features_out_
        if d != meta.get("n_descriptor_features", n_in):
            raise ValueError(f"the descriptor makes {d} features but n_descriptor_features="
                             f"{meta.get('n_descriptor_features')!r}")
        if q_max != min(model.n_pca, d):
            raise ValueError(f"q_max={q_max} but min(n_pca, n_features) = "
                             f"{min(model.n_pca, d)}")
        names = meta["channels"]["names"]
        if len(names) != meta["n_channels"]:
            raise ValueError(f"{len(names)} channel names for n_channels="
                             f"{meta['n_channels']}")
        model.n_features_in_ = n_in
        if meta.get("feature_names_in") is not None:
            model.feature_names_in_ = np.array(meta["feature_names_in"], dtype=object)
        if cls.__name__ == "VPLClassifier":
            classes = arrays["classes"]
            if state["classes_dtype"] == "object":
                classes = classes.astype(object)
            model.classes_ = classes
        else:
            g = meta["channels"]["groups"]
            model.gesture_classes_ = np.array(g["gesture"], dtype=object)
            model.object_classes_ = np.array(g["object"], dtype=object)
            model.stability_classes_ = np.array(g["stability"], dtype=object)
            model.channel_names_ = np.array(
                [f"gesture:{v}" for v in g["gesture"]] + [f"object:{v}" for v in g["object"]]
                + [f"stability:{v}" for v in g["stability"]], dtype=object)
            if model.channel_names_.tolist() != names:
                raise ValueError("channel names do not match the channel groups")

        refs = arrays["vq/centres"]
        sizes = arrays["cell_sizes"].astype(np.intp)
        vq_state = state["quantizer"]
        vq = AEVQuantizer(**_tuples(vq_state["params"]))
        vq.cluster_centers_ = refs.copy()
        vq.n_features_in_ = d
        vq.n_nodes_ = n_cells
        vq.win_frequencies_ = arrays["vq/win_frequencies"]
        vq.inertia_ = float(vq_state["inertia"])
        vq.n_iter_ = int(vq_state["n_iter"])
        vq._tie_seed = int(vq_state["tie_seed"])

        if len(state["pca"]) != n_cells or len(state["llm"]) != n_cells:
            raise ValueError(f"state has {len(state['pca'])} PCA and {len(state['llm'])} "
                             f"LLM nets for n_cells={n_cells}")
        means, comps = arrays["pca/means"], arrays["pca/components"]
        bounds = np.concatenate([[0], np.cumsum(arrays["llm/n_nodes"])])
        centres, outputs, jacobians, sigmas = [], [], [], []
        pca_nets, llm_nets = [], []
        for c in range(n_cells):
            q = int(arrays["pca/n_components"][c])
            ps = state["pca"][c]
            if (ps is None) != (q == 0):
                raise ValueError(f"cell {c}: PCA net state {ps!r} for {q} components")
            if ps is None:
                pca_nets.append(None)
            else:
                p = SangerPCA(**_tuples(ps["params"]))
                p.components_ = comps[c, :q].copy(order=ps.get("components_order", "C"))
                p.mean_ = means[c].copy()
                p.explained_variance_ = arrays["pca/explained_variance"][c, :q].copy()
                p.n_components_ = q
                p.n_samples_seen_ = int(sizes[c])
                p.n_features_in_ = d
                p.n_iter_ = int(ps["n_iter"])
                solver = ps.get("solver", p.solver)  # older files: their solver parameter
                if solver not in ("gha", "exact", "randomized"):
                    raise ValueError(f"cell {c}: PCA solver {solver!r}, expected 'gha', "
                                     "'exact' or 'randomized'")
                p.solver_ = solver
                pca_nets.append(p)
            rows = slice(int(bounds[c]), int(bounds[c + 1]))
            centres.append(arrays["llm/centres"][rows])
            outputs.append(arrays["llm/outputs"][rows])
            jacobians.append(arrays["llm/jacobians"][rows])
            sigmas.append(float(arrays["llm/sigmas"][c]))
            ls = state["llm"][c]
            m = LocalLinearMap(**_tuples(ls["params"]))
            m.centers_ = centres[-1].copy()
            m.outputs_ = outputs[-1].copy()
            m.jacobians_ = jacobians[-1].copy()
            m.sigma_ = sigmas[-1]
            m.quantizer_ = None
            m.n_nodes_ = len(m.centers_)
            m.n_features_in_ = q_max
            m.n_iter_ = int(ls["n_iter"])
            m._single_output = False
            llm_nets.append(m)

        model.quantizer_ = vq
        model.pca_nets_ = pca_nets
        model.llm_nets_ = llm_nets
        model.reference_vectors_ = refs.astype(fit_dtype)
        model.n_cells_ = n_cells
        model.cell_sizes_ = sizes
        args = (refs, means, comps, centres, outputs, jacobians, sigmas)
        model._packed = {}
        for dt in (np.float64, np.float32):
            pk = _Packed(*args, dt)
            # the stored derived arrays, so that inference is bit-identical whatever the
            # summation order of einsum on this machine
            pk.refs_sq = np.ascontiguousarray(arrays["vq/centres_sq"], dtype=dt)
            pk.bias = np.ascontiguousarray(arrays["pca/bias"], dtype=dt)
            model._packed[np.dtype(dt)] = pk
        model._tie_seed = int(state["tie_seed"])
        model._cell_tau = float(state.get("cell_tau", 0.0))
        if model.cell_assignment == "soft" and not model._cell_tau > 0:
            raise ValueError(f"cell_tau={state.get('cell_tau')!r}; cell_assignment='soft' "
                             "needs the positive scale learned in fit")
    except ModelFileError:
        raise
    except (InvalidParameterError, KeyError, TypeError, ValueError, AttributeError) as e:
        what = f"missing field {e}" if isinstance(e, KeyError) else str(e)
        raise ModelFileError(
            path, f"the fitted state in the metadata is inconsistent ({what}); expected a "
                  f"{meta['estimator']} as written by vplnet.io.save_model.") from None
    return model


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
    with _open(path) as zf:
        meta = _read_metadata(zf, path)
        _refuse_pickles(zf, path)
        arrays = _read_arrays(zf, path, meta)
    return _build(meta, arrays, path)
