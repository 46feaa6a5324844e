"""Reading a model file: the container, its bounds, and the checks before any array is read.

A crafted file is refused fast and in little memory: only a regular file of at most 4 GiB
is opened (never a FIFO or a device); the archive has at most 1024 members, each a plain
file with a safe name, listed once, not encrypted, stored within the file, and every array
member is stored uncompressed (a deflated member could unpack to any size);
``metadata.json`` is at most 16 MiB, nested at most 32 levels, and is read in chunks up to
its declared size; every array's dtype and shape in the metadata must agree with the
shapes the metadata implies (:func:`expected_shapes`) and with its member's size before
its data are read, and then exactly that many bytes are read into the array, whose sha256
must match; the stored window must make ``n_features_in`` features.  No code from the file
is executed: JSON is parsed, ``.npy`` headers are checked before any data is read, and a
member whose dtype needs pickle is refused without unpickling.
"""

import hashlib
import io
import json
import math
import os
import struct
import zipfile
import zlib
from pathlib import Path

import numpy as np

from vplnet._files import FileRefused, open_regular
from vplnet._version import __version__
from vplnet.data import Window
from vplnet.nets import HandCameraClassifier, VPLClassifier

__all__ = ["ESTIMATORS", "FORMAT", "FORMAT_VERSION", "METADATA", "ModelFileError",
           "expected_shapes", "open_model", "read_arrays", "read_metadata", "refuse_pickles"]

FORMAT = "vplnet-model"
FORMAT_VERSION = 2  # 2: the descriptor stage (fields "descriptor", "n_descriptor_features")
METADATA = "metadata.json"
# the estimators a model file may hold, by the name in its field "estimator"
ESTIMATORS = {"HandCameraClassifier": HandCameraClassifier, "VPLClassifier": VPLClassifier}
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


def open_model(path):
    """The zip archive at ``path``, or a ModelFileError saying what the file is.

    Only a regular file of at most ``_MAX_FILE`` bytes is opened (a FIFO, a device or a
    symbolic link to one is refused without blocking), and its members are checked
    (:func:`_check_members`) before any is read.
    """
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
        if name != METADATA and info.compress_type != zipfile.ZIP_STORED:
            method = {zipfile.ZIP_DEFLATED: "deflate", zipfile.ZIP_BZIP2: "bzip2",
                      zipfile.ZIP_LZMA: "lzma"}.get(info.compress_type,
                                                    f"method {info.compress_type}")
            raise ModelFileError(
                path, f"member {name!r} is compressed ({method}, {info.compress_size} "
                      f"bytes that unpack to {info.file_size}); vplnet model files store "
                      "their arrays uncompressed; refused.")
        if name == METADATA and info.compress_type not in (zipfile.ZIP_STORED,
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


def read_metadata(zf, path):
    try:
        info = zf.getinfo(METADATA)
    except KeyError:
        raise ModelFileError(
            path, f"is not a vplnet model file: the archive has no {METADATA} member "
                  f"(members: {sorted(zf.namelist())[:5]}); expected a file written by "
                  "vplnet.io.save_model.") from None
    if info.file_size > _MAX_METADATA:
        raise ModelFileError(path, f"{METADATA} is {info.file_size} bytes; expected at "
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
        raise ModelFileError(path, f"{METADATA} is damaged ({e}).") from None
    if len(raw) > _MAX_METADATA:
        raise ModelFileError(path, f"{METADATA} is over {_MAX_METADATA} bytes; expected at "
                                   f"most {_MAX_METADATA}.")
    try:
        meta = json.loads(raw.decode("utf-8"))
    except RecursionError:
        raise ModelFileError(path, f"{METADATA} nests too many levels deep; expected at "
                                   f"most {_MAX_JSON_DEPTH}.") from None
    except (UnicodeDecodeError, ValueError) as e:
        raise ModelFileError(path, f"{METADATA} is not valid UTF-8 JSON ({e}).") from None
    depth = _json_depth(meta)
    if depth > _MAX_JSON_DEPTH:
        raise ModelFileError(path, f"{METADATA} nests {depth} levels deep; expected at most "
                                   f"{_MAX_JSON_DEPTH}.")
    if not isinstance(meta, dict):
        raise ModelFileError(path, f"{METADATA} holds a {type(meta).__name__}; expected a "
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
        raise ModelFileError(
            path, f"field 'format_version' is {version}: written by a newer vplnet "
                  f"{meta.get('vplnet_version', '?')}; this vplnet {__version__} reads "
                  f"format version {FORMAT_VERSION} and older; upgrade vplnet.")
    name = meta.get("estimator")
    if not isinstance(name, str) or name not in ESTIMATORS:
        raise ModelFileError(
            path, f"field 'estimator' is {name!r}; expected one of {list(ESTIMATORS)}.")
    if meta.get("window") is not None:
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


def _field(meta, path, key, kind, what):
    v = meta.get(key)
    if kind is int:
        ok = isinstance(v, int) and not isinstance(v, bool) and v >= 0
    else:
        ok = isinstance(v, kind)
    if not ok:
        raise ModelFileError(path, f"field {key!r} is {v!r}; expected {what}.")
    return v


def expected_shapes(meta, path):
    """``{name: (kind, shape)}`` of every array the metadata implies, from its integer
    fields (each checked): ``kind`` ``"f"`` floats, ``"i"`` integers or None (the classes'
    numbers, bools or str); ``None`` in a shape is the LLM nodes of all cells (the sum of
    ``llm/n_nodes``).  These are the arrays of a VPL's state
    (:mod:`vplnet.nets._vpl_state`); ``tests/io/test_model_format.py`` checks that the
    nets hand over exactly these.
    """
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


def refuse_pickles(zf, path):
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


def read_arrays(zf, path, meta):
    shapes = expected_shapes(meta, path)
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
