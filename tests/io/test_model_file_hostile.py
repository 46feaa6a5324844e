"""Hostile model files (issue 9, items 4, 5, 8, 10): every crafted member kind is refused
with a ModelFileError naming the file, before its data are read, fast and in bounded
memory; the reader is fuzzed with Hypothesis (any bytes load or raise ModelFileError)."""

import hashlib
import io
import json
import os
import struct
import time
import zipfile
import zlib

import numpy as np
import pytest
from hostile import bounded, probe
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vplnet import HandCameraClassifier
from vplnet.cli import main
from vplnet.data import Window
from vplnet.io import ModelFileError, load_model, model_info, save_model

TABLE = [["left", "", ""], ["right", "", ""], ["", "cube", "stable"],
         ["", "cube", "unstable"], ["", "bolt", "semi-stable"], ["", "bolt", "stable"]]
WINDOW = Window(size=(4, 3))  # 12 features


def fitted_model(seed=0):
    rng = np.random.default_rng(seed)
    centres = rng.normal(0, 4, (len(TABLE), 12))
    X = np.vstack([c + rng.normal(0, 0.3, (6, 12)) for c in centres])
    Y = np.array([row for row in TABLE for _ in range(6)], dtype=object)
    return HandCameraClassifier(n_vq=3, n_pca=2, n_llm=2, random_state=seed).fit(X, Y)


class Quiet(bytes):
    """Bytes that Hypothesis and pytest report by their length only."""

    def __repr__(self):
        return f"<{len(self)} bytes>"


class QuietTuple(tuple):
    def __repr__(self):
        return f"<{len(self)} items>"


@pytest.fixture(scope="module")
def good_bytes(tmp_path_factory):
    path = tmp_path_factory.mktemp("good") / "model.npz"
    save_model(fitted_model(), path, window=WINDOW)
    return Quiet(path.read_bytes())


@pytest.fixture
def model_path(tmp_path, good_bytes):
    path = tmp_path / "model.npz"
    path.write_bytes(good_bytes)
    return path


def members_of(data):
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        return {n: zf.read(n) for n in zf.namelist()}


def npy(a):
    buf = io.BytesIO()
    np.save(buf, a, allow_pickle=False)
    return buf.getvalue()


def npy_header(dtype, shape):
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        buf, {"descr": np.dtype(dtype).str, "fortran_order": False, "shape": tuple(shape)})
    return buf.getvalue()


# -- a hand-made zip writer: lying sizes, raw deflate streams, any external attributes ----


def stored(name, data, **kw):
    return dict(name=name, raw=data, method=0, crc=zlib.crc32(data), size=len(data), **kw)


def build_zip(members):
    out, central = io.BytesIO(), []
    for m in members:
        name = m["name"].encode("utf-8")
        offset = out.tell()
        crc, raw, size = m["crc"], m["raw"], m.get("declared_size", m["size"])
        csize = m.get("declared_csize", len(raw))
        out.write(struct.pack("<IHHHHHIIIHH", 0x04034B50, 20, 0, m["method"], 0, 0x21,
                              crc, csize, size, len(name), 0))
        out.write(name)
        out.write(raw)
        central.append(struct.pack("<IHHHHHHIIIHHHHHII", 0x02014B50, 0x031E, 20, 0,
                                   m["method"], 0, 0x21, crc, csize, size, len(name), 0, 0,
                                   0, 0, m.get("external_attr", 0o100644 << 16), offset)
                       + name)
    start = out.tell()
    for c in central:
        out.write(c)
    out.write(struct.pack("<IHHHHIIH", 0x06054B50, 0, 0, len(central), len(central),
                          out.tell() - start, start, 0))
    return out.getvalue()


def deflated_zeros(prefix, n_zeros):
    """A raw deflate stream of ``prefix`` + ``n_zeros`` zero bytes, made in ~0.1 s for
    hundreds of MB (one full-flush block of 1 MiB of zeros, repeated), and its CRC-32."""
    mib = 1 << 20
    c = zlib.compressobj(9, zlib.DEFLATED, -15)
    head = c.compress(prefix) + c.flush(zlib.Z_FULL_FLUSH)
    block = c.compress(bytes(mib)) + c.flush(zlib.Z_FULL_FLUSH)
    k, rest = divmod(n_zeros, mib)
    tail = c.compress(bytes(rest)) + c.flush()
    crc = zlib.crc32(prefix)
    zero_mib = bytes(mib)
    for _ in range(k):
        crc = zlib.crc32(zero_mib, crc)
    crc = zlib.crc32(bytes(rest), crc)
    return head + block * k + tail, crc


def rezip(data, *, replace=None, meta=None, extra=(), drop=()):
    """The archive ``data`` rebuilt (stored members) with members replaced, the metadata
    edited, extra hand-made members added."""
    members = members_of(data)
    if meta is not None:
        m = json.loads(members["metadata.json"])
        meta(m)
        members["metadata.json"] = json.dumps(m).encode()
    members.update(replace or {})
    out = [stored(n, b) for n, b in members.items() if n not in drop]
    return build_zip(out + list(extra))


def assert_refused(path, match, *, seconds=1.0, megabytes=32):
    before = os.stat(path)
    with bounded(seconds, megabytes):
        with pytest.raises(ModelFileError, match=match) as info:
            load_model(path)
    assert str(path) in str(info.value)
    after = os.stat(path)
    assert (after.st_size, after.st_mtime_ns) == (before.st_size, before.st_mtime_ns)
    return info.value


# -- item 4: the zip bomb -----------------------------------------------------------------

BOMB_BYTES = 256 * 2**20


@pytest.fixture(scope="module")
def bomb(good_bytes, tmp_path_factory):
    """vq/centres.npy deflated: 256 MiB of zeros in about 0.25 MB, the metadata made
    consistent with it (n_features_in and every (n_cells, d) entry), as a crafted file
    would be."""
    members = members_of(good_bytes)
    meta = json.loads(members["metadata.json"])
    n_cells = meta["n_cells"]
    d = BOMB_BYTES // (8 * n_cells)
    header = npy_header("<f8", (n_cells, d))
    raw, crc = deflated_zeros(header, n_cells * d * 8)
    sha = hashlib.sha256()
    zero_mib = bytes(1 << 20)
    left = n_cells * d * 8
    while left:
        n = min(left, len(zero_mib))
        sha.update(zero_mib[:n])
        left -= n
    meta["n_features_in"] = meta["n_descriptor_features"] = d
    meta["window"] = None
    meta["arrays"]["vq/centres"] = {"dtype": "<f8", "shape": [n_cells, d],
                                    "sha256": sha.hexdigest()}
    members["metadata.json"] = json.dumps(meta).encode()
    members.pop("vq/centres.npy")
    bomb_member = dict(name="vq/centres.npy", raw=raw, method=8, crc=crc,
                       size=len(header) + n_cells * d * 8)
    # the bomb first, so that a reader in member order meets it before anything else
    data = build_zip([stored("metadata.json", members.pop("metadata.json")), bomb_member]
                     + [stored(n, b) for n, b in members.items()])
    path = tmp_path_factory.mktemp("bomb") / "bomb.npz"
    path.write_bytes(data)
    assert path.stat().st_size < 2**20
    return path


def test_a_deflate_bomb_is_refused_fast_in_bounded_memory(bomb):
    e = assert_refused(bomb, r"member 'vq/centres\.npy' is compressed \(deflate, \d+ bytes "
                             r"that unpack to 268435\d+\)")
    assert "uncompressed" in str(e)


def test_a_deflate_bomb_is_refused_by_predict_in_one_line(bomb, tmp_path, capsys):
    image = tmp_path / "a.png"
    from PIL import Image

    Image.new("L", (8, 6), 128).save(image)
    t0 = time.perf_counter()
    assert main(["predict", str(bomb), str(image)]) == 1
    assert time.perf_counter() - t0 < 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is compressed (deflate" in err[0]


def test_a_stored_member_that_claims_more_than_the_file_holds(good_bytes, tmp_path):
    n_cells = json.loads(members_of(good_bytes)["metadata.json"])["n_cells"]
    d = 50_000_000
    header = npy_header("<f8", (n_cells, d))
    liar = dict(name="vq/centres.npy", raw=header + bytes(64), method=0, crc=0,
                size=len(header) + n_cells * d * 8,
                declared_csize=len(header) + n_cells * d * 8)

    def edit(m):
        m["n_features_in"] = m["n_descriptor_features"] = d
        m["window"] = None
        m["arrays"]["vq/centres"]["shape"] = [n_cells, d]

    path = tmp_path / "liar.npz"
    path.write_bytes(rezip(good_bytes, meta=edit, drop=["vq/centres.npy"], extra=[liar]))
    assert_refused(path, r"member 'vq/centres\.npy' declares \d+ bytes.*the file is only")


def test_a_member_whose_size_disagrees_with_the_metadata(good_bytes, tmp_path):
    members = members_of(good_bytes)
    big = np.zeros((3, 5000))  # the metadata says (3, 12)
    blob = npy(big)
    path = tmp_path / "m.npz"
    path.write_bytes(rezip(good_bytes, replace={"vq/centres.npy": blob}))
    assert len(blob) > len(members["vq/centres.npy"])
    assert_refused(path, r"member 'vq/centres\.npy' holds \d+ bytes; the metadata's dtype "
                         r"<f8 and shape \[3, 12\] need \d+")


def test_an_entry_of_the_wrong_shape_is_refused_before_reading(good_bytes, tmp_path):
    def edit(m):
        m["arrays"]["vq/centres"]["shape"] = [3, 10**9]

    path = tmp_path / "m.npz"
    path.write_bytes(rezip(good_bytes, meta=edit))
    assert_refused(path, r"array 'vq/centres' has shape \(3, 1000000000\); expected "
                         r"\(3, 12\) from the metadata")


@pytest.mark.parametrize("dtype, match", [
    ("|O", r"array 'vq/centres' has dtype object, which needs pickle"),
    ("<i8", r"array 'vq/centres' has dtype int64; expected floats"),
    ("<V100000000", r"array 'vq/centres' has dtype .*; expected floats"),
    ("not a dtype", r"array 'vq/centres': field 'arrays' gives dtype 'not a dtype'"),
    (["<f8", 3], r"array 'vq/centres': field 'arrays' gives dtype \['<f8', 3\]"),
])
def test_an_entry_of_the_wrong_dtype_is_refused_before_reading(good_bytes, tmp_path, dtype,
                                                               match):
    def edit(m):
        m["arrays"]["vq/centres"]["dtype"] = dtype

    path = tmp_path / "m.npz"
    path.write_bytes(rezip(good_bytes, meta=edit))
    assert_refused(path, match)


def test_a_header_that_disagrees_with_the_entry(good_bytes, tmp_path):
    # same byte count, other dtype: the .npy header is checked against the metadata
    members = members_of(good_bytes)
    a = np.load(io.BytesIO(members["vq/centres.npy"]))
    path = tmp_path / "m.npz"
    path.write_bytes(rezip(good_bytes, replace={"vq/centres.npy": npy(a.view("<i8"))}))
    assert_refused(path, r"array 'vq/centres' has dtype <i8 and shape \[3, 12\]; the "
                         r"metadata says <f8 and \[3, 12\]")


def test_trailing_bytes_after_the_array(good_bytes, tmp_path):
    blob = members_of(good_bytes)["vq/centres.npy"] + b"\0" * 8
    path = tmp_path / "m.npz"
    path.write_bytes(rezip(good_bytes, replace={"vq/centres.npy": blob}))
    assert_refused(path, r"member 'vq/centres\.npy' holds \d+ bytes")


# -- member kinds -------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["../evil.npy", "/etc/evil.npy", "a/../../evil.npy",
                                  "a\\..\\evil.npy", "C:evil.npy"])
def test_a_member_with_an_unsafe_name(good_bytes, tmp_path, name):
    path = tmp_path / "m.npz"
    path.write_bytes(rezip(good_bytes, extra=[stored(name, npy(np.zeros(2)))]))
    assert_refused(path, r"has an unsafe name")


@pytest.mark.parametrize("mode, kind", [(0o120777, "symbolic link"), (0o010644, "FIFO"),
                                        (0o020644, "character device"),
                                        (0o060644, "block device"), (0o040755, "folder")])
def test_a_member_that_is_not_a_plain_file(good_bytes, tmp_path, mode, kind):
    members = members_of(good_bytes)
    odd = stored("vq/centres.npy", members["vq/centres.npy"], external_attr=mode << 16)
    path = tmp_path / "m.npz"
    path.write_bytes(rezip(good_bytes, drop=["vq/centres.npy"], extra=[odd]))
    assert_refused(path, rf"member 'vq/centres\.npy' is a {kind}")


def test_a_member_listed_twice(good_bytes, tmp_path):
    members = members_of(good_bytes)
    twice = stored("metadata.json", members["metadata.json"])
    path = tmp_path / "m.npz"
    path.write_bytes(rezip(good_bytes, extra=[twice]))
    assert_refused(path, r"member 'metadata\.json' appears 2 times")


def test_too_many_members(good_bytes, tmp_path):
    extra = [stored(f"x/{i}.txt", b"") for i in range(5000)]
    path = tmp_path / "m.npz"
    path.write_bytes(rezip(good_bytes, extra=extra))
    assert_refused(path, r"5\d{3} members; expected at most")


def test_an_encrypted_member(good_bytes, tmp_path):
    data = bytearray(rezip(good_bytes))
    # set the "encrypted" flag bit of every header
    for sig, off in ((b"PK\x03\x04", 6), (b"PK\x01\x02", 8)):
        i = data.find(sig)
        while i >= 0:
            data[i + off] |= 1
            i = data.find(sig, i + 4)
    path = tmp_path / "m.npz"
    path.write_bytes(bytes(data))
    assert_refused(path, r"is encrypted")


# -- metadata ---------------------------------------------------------------------------


@pytest.mark.parametrize("depth", [100, 100_000])
def test_deeply_nested_metadata(good_bytes, tmp_path, depth, capsys):
    def edit(m):
        m["params"]["deep"] = "@"

    text = json.dumps(json.loads(members_of(good_bytes)["metadata.json"]))
    text = text.replace('"n_llm": 2', '"n_llm": 2, "deep": ' + "[" * depth + "]" * depth, 1)
    path = tmp_path / "m.npz"
    path.write_bytes(rezip(good_bytes, replace={"metadata.json": text.encode()}))
    assert_refused(path, r"metadata\.json nests (\d+|too many) levels deep; expected at "
                         r"most \d+")
    assert main(["inspect", str(path)]) == 1
    captured = capsys.readouterr()
    assert captured.out == "" and len(captured.err.strip().splitlines()) == 1
    assert "Traceback" not in captured.err and "RecursionError" not in captured.err


def test_huge_metadata_is_refused_before_parsing(good_bytes, tmp_path):
    text = b'{"format": "vplnet-model", "pad": "' + b"x" * (40 * 2**20) + b'"}'
    path = tmp_path / "m.npz"
    path.write_bytes(rezip(good_bytes, replace={"metadata.json": text}))
    assert_refused(path, r"metadata\.json is \d+ bytes; expected at most", megabytes=8)


def test_a_metadata_bomb_is_bounded_by_what_is_read(good_bytes, tmp_path):
    # metadata.json may be deflated; its declared size is small, the stream is not
    raw, crc = deflated_zeros(b'{"format": "', 200 * 2**20)
    m = dict(name="metadata.json", raw=raw, method=8, crc=crc, size=1000)
    path = tmp_path / "m.npz"
    path.write_bytes(rezip(good_bytes, drop=["metadata.json"], extra=[m]))
    assert_refused(path, r"metadata\.json is damaged")


@pytest.mark.parametrize("edit, field", [
    (lambda m: m.update(params=["n_vq", 3]), "'params' is ['n_vq', 3]; expected a JSON object"),
    (lambda m: m.update(channels="gesture"), "'channels' is 'gesture'; expected a JSON object"),
    (lambda m: m["channels"]["groups"].update(gesture=None),
     "'channels.groups.gesture' is None; expected a list of names"),
    (lambda m: m["channels"].update(names=[1, 2]), "'channels.names' is [1, 2]; expected a "
                                                   "list of names (strings)"),
    (lambda m: m.update(descriptor={"name": 3}), "'descriptor.name' is 3; expected the "
                                                 "descriptor's name"),
    (lambda m: m.update(created=20260101), "'created' is 20260101; expected a date"),
    (lambda m: m.update(n_cells="3"), "'n_cells' is '3'; expected the number of cells"),
])
def test_inspect_with_a_field_of_the_wrong_type(good_bytes, tmp_path, capsys, edit, field):
    """One error line naming the field, and nothing printed before it."""
    path = tmp_path / "m.npz"
    path.write_bytes(rezip(good_bytes, meta=edit))
    assert main(["inspect", str(path)]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    line = captured.err.strip()
    assert "\n" not in line and "Traceback" not in line
    assert line.startswith(f"vplnet inspect: error: {path}: field {field}"), line


# -- item 8: the stored window against the model's input --------------------------------


def test_a_window_that_does_not_make_the_models_input(good_bytes, tmp_path, capsys):
    def edit(m):
        m["window"]["size"] = [8000, 6000]

    path = tmp_path / "m.npz"
    path.write_bytes(rezip(good_bytes, meta=edit))
    assert_refused(path, r"field 'window' makes 8000 x 6000 = 48000000 features, but "
                         r"field 'n_features_in' is 12")
    with pytest.raises(ModelFileError, match="48000000 features"):
        model_info(path)
    image = tmp_path / "a.png"
    from PIL import Image

    Image.new("L", (8, 6), 128).save(image)
    with bounded(2.0, 64):
        assert main(["predict", str(path), str(image)]) == 1
    err = capsys.readouterr().err
    assert "48000000 features" in err and len(err.strip().splitlines()) == 1


# -- item 5: the model file itself is not a regular file ---------------------------------


TARGETS = ("fifo", "/dev/zero", "symlink to /dev/zero")
KINDS = {"fifo": "is a FIFO (named pipe), not a regular file",
         "/dev/zero": "is a character device, not a regular file",
         "symlink to /dev/zero": "is a character device (a symbolic link to /dev/zero), "
                                 "not a regular file"}


@pytest.fixture(scope="module")
def not_regular(tmp_path_factory):
    """load_model, model_info and ``vplnet inspect`` on a FIFO, /dev/zero and a link to it,
    all in one probe interpreter."""
    root = tmp_path_factory.mktemp("special")
    paths = {"fifo": root / "fifo.npz", "/dev/zero": "/dev/zero",
             "symlink to /dev/zero": root / "zero.npz"}
    os.mkfifo(paths["fifo"])
    paths["symlink to /dev/zero"].symlink_to("/dev/zero")
    cases = []
    for target, path in paths.items():
        for call in ("load_model", "model_info"):
            cases.append({"id": f"{call} {target}", "unblock": [str(paths["fifo"])],
                          "code": "from vplnet.io import ModelFileError, " + call + "\n"
                                  f"try:\n    {call}({str(path)!r})\n"
                                  "except ModelFileError as e:\n    result = str(e)\n"})
        cases.append({"id": f"inspect {target}", "unblock": [str(paths["fifo"])],
                      "code": "from vplnet.cli import main\n"
                              f"result = main(['inspect', {str(path)!r}])\n"})
    return probe(cases)


@pytest.mark.parametrize("call", ["load_model", "model_info"])
@pytest.mark.parametrize("target", TARGETS)
def test_a_model_path_that_is_not_a_regular_file(not_regular, call, target):
    r = not_regular[f"{call} {target}"]
    assert not r.get("hung"), f"{call}({target}) hung"
    assert "error" not in r, r["error"]
    assert KINDS[target] in r["result"] and r["seconds"] < 1.0


@pytest.mark.parametrize("target", TARGETS)
def test_cli_inspect_of_a_fifo_and_a_device(not_regular, target):
    r = not_regular[f"inspect {target}"]
    assert not r.get("hung"), f"inspect {target} hung"
    assert r.get("result") == 1 and r["out"] == "", r
    assert len(r["err"].strip().splitlines()) == 1 and KINDS[target] in r["err"]


# -- Hypothesis: any bytes load or raise ModelFileError ----------------------------------

FUZZ = settings(max_examples=120, deadline=2000, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])


def check_any_outcome(path):
    """load_model and model_info either succeed or raise ModelFileError naming the file,
    within a time and memory bound; never anything else."""
    for call in (load_model, model_info):
        with bounded(2.0, 64):
            try:
                call(path)
            except ModelFileError as e:
                assert str(path) in str(e)


@pytest.fixture(scope="module")
def fuzz_path(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz") / "model.npz"


@FUZZ
@given(data=st.binary(max_size=4096))
def test_fuzz_arbitrary_bytes(fuzz_path, data):
    fuzz_path.write_bytes(data)
    check_any_outcome(fuzz_path)


@FUZZ
@given(edits=st.lists(st.tuples(st.floats(0, 1, exclude_max=True), st.integers(0, 255)),
                      min_size=1, max_size=12),
       cut=st.one_of(st.none(), st.floats(0, 1)))
def test_fuzz_damaged_model_files(fuzz_path, good_bytes, edits, cut):
    data = bytearray(good_bytes)
    for where, value in edits:
        data[int(where * len(data))] = value
    if cut is not None:
        data = data[:int(cut * len(data))]
    fuzz_path.write_bytes(bytes(data))
    check_any_outcome(fuzz_path)


JSON = st.recursive(
    st.none() | st.booleans() | st.integers(-2**70, 2**70) | st.floats() | st.text(max_size=8),
    lambda kids: st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=6), kids,
                                                              max_size=4),
    max_leaves=12)


def _paths(value, prefix=()):
    yield prefix
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from _paths(v, prefix + (i,))


@pytest.fixture(scope="module")
def good_meta(good_bytes):
    meta = json.loads(members_of(good_bytes)["metadata.json"])
    return QuietTuple((meta, sorted(_paths(meta), key=repr)))


@FUZZ
@given(data=st.data())
def test_fuzz_metadata_fields(fuzz_path, good_bytes, good_meta, capsys, data):
    """Any JSON value in any metadata field: load_model and model_info give a model or a
    ModelFileError, and ``vplnet inspect`` exit 0 or one error line (exit 1)."""
    meta, paths = good_meta
    meta = json.loads(json.dumps(meta))
    where = data.draw(st.sampled_from(paths[1:]))
    value = data.draw(JSON)
    node = meta
    for k in where[:-1]:
        node = node[k]
    node[where[-1]] = value
    fuzz_path.write_bytes(rezip(good_bytes, replace={
        "metadata.json": json.dumps(meta, allow_nan=True).encode()}))
    check_any_outcome(fuzz_path)
    capsys.readouterr()
    rc = main(["inspect", str(fuzz_path)])
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    if rc == 0:
        assert err == ""
    else:
        assert rc == 1 and out == "" and len(err.strip().splitlines()) == 1
        assert err.startswith("vplnet inspect: error: ") and str(fuzz_path) in err
