"""Model files: round trips give identical inference; damaged, foreign, newer and pickled
files are refused with a clear error naming the file; saving is atomic."""

import io
import json
import os
import zipfile

import numpy as np
import pytest

import vplnet.io._model_file as model_file
from vplnet import HandCameraClassifier, SangerPCA, VPLClassifier
from vplnet.cli import main
from vplnet.data import Window, data_checksum
from vplnet.io import ModelFileError, _reader, load_model, model_info, save_model

PARAMS = [
    {},
    {"vq_algorithm": "wta", "pca_solver": "gha", "llm_solver": "online", "llm_mode": "soft"},
    {"vq_algorithm": "fscl", "llm_mode": "soft"},
    {"pca_solver": "gha", "llm_solver": "online"},
]
TABLE = [["left", "", ""], ["right", "", ""], ["", "cube", "stable"],
         ["", "cube", "unstable"], ["", "bolt", "semi-stable"], ["", "bolt", "stable"]]


def blobs(seed, n_classes=3, per_class=15, d=12, dtype=np.float64):
    rng = np.random.default_rng(seed)
    centres = rng.normal(0, 4, (n_classes, d))
    X = np.vstack([c + rng.normal(0, 1, (per_class, d)) for c in centres]).astype(dtype)
    y = np.repeat(np.arange(n_classes), per_class)
    return X, y


def table_data(seed, per_row=6, d=20):
    rng = np.random.default_rng(seed)
    centres = rng.normal(0, 4, (len(TABLE), d))
    X = np.vstack([c + rng.normal(0, 0.3, (per_row, d)) for c in centres])
    Y = np.array([row for row in TABLE for _ in range(per_row)], dtype=object)
    return X, Y


def test_inputs(X, seed):
    """Training windows, fresh windows and a far-off one, as float64 and float32."""
    rng = np.random.default_rng(seed + 1)
    T = np.vstack([X, X[:5] + rng.normal(0, 2, (5, X.shape[1])), X[:1] + 100])
    return [T.astype(np.float64), T.astype(np.float32)]


test_inputs.__test__ = False


def assert_same_inference(a, b, X, seed):
    for T in test_inputs(X, seed):
        np.testing.assert_array_equal(a.predict(T), b.predict(T))
        np.testing.assert_array_equal(a.channel_outputs(T), b.channel_outputs(T))
        assert a.channel_outputs(T).dtype == b.channel_outputs(T).dtype == T.dtype
        for x, y in zip(a.features(T), b.features(T)):
            np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(a.reconstruction_error(T), b.reconstruction_error(T))
        # the reduced nested estimators still infer
        np.testing.assert_array_equal(a.quantizer_.predict(T), b.quantizer_.predict(T))
        cells, P = a.features(T)
        for c, (pa, pb) in enumerate(zip(a.pca_nets_, b.pca_nets_)):
            assert (pa is None) == (pb is None)
            if pa is not None:
                np.testing.assert_array_equal(pa.transform(T), pb.transform(T))
        for la, lb in zip(a.llm_nets_, b.llm_nets_):
            np.testing.assert_array_equal(la.predict(P), lb.predict(P))
    np.testing.assert_array_equal(a.reference_vectors_, b.reference_vectors_)
    assert a.reference_vectors_.dtype == b.reference_vectors_.dtype
    np.testing.assert_array_equal(a.cell_sizes_, b.cell_sizes_)
    assert a.n_cells_ == b.n_cells_ and a.n_features_in_ == b.n_features_in_
    assert a.get_params() == b.get_params()


@pytest.mark.parametrize("params", PARAMS, ids=lambda p: ",".join(p.values()) or "default")
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_vpl_round_trip_is_identical(tmp_path, seed, params, dtype):
    X, y = blobs(seed, dtype=dtype)
    clf = VPLClassifier(n_vq=4, n_pca=3, n_llm=4, random_state=seed, **params).fit(X, y)
    path = save_model(clf, tmp_path / "m.npz")
    back = load_model(path)
    assert type(back) is VPLClassifier
    assert_same_inference(clf, back, X, seed)
    for T in test_inputs(X, seed):
        np.testing.assert_array_equal(clf.decision_function(T), back.decision_function(T))
    np.testing.assert_array_equal(back.classes_, clf.classes_)
    assert back.classes_.dtype == clf.classes_.dtype


@pytest.mark.parametrize("labels", [["a", "b"], np.array(["a", "b"], dtype=object),
                                    [True, False], [1.0, 3.0]], ids=str)
def test_class_labels_keep_their_dtype(tmp_path, seed, labels):
    X, y = blobs(seed, n_classes=2)
    yl = np.asarray(labels, dtype=object if isinstance(labels, np.ndarray) else None)[y]
    clf = VPLClassifier(n_vq=2, n_pca=2, n_llm=3, random_state=seed).fit(X, yl)
    back = load_model(save_model(clf, tmp_path / "m.npz"))
    assert back.classes_.dtype == clf.classes_.dtype
    np.testing.assert_array_equal(back.predict(X), clf.predict(X))
    np.testing.assert_array_equal(back.decision_function(X), clf.decision_function(X))


@pytest.mark.parametrize("params", PARAMS[:2], ids=["default", "soft-online"])
def test_hand_camera_round_trip_is_identical(tmp_path, seed, params):
    X, Y = table_data(seed)
    clf = HandCameraClassifier(n_vq=6, n_pca=3, n_llm=3, random_state=seed, **params).fit(X, Y)
    back = load_model(save_model(clf, tmp_path / "hc.npz"))
    assert type(back) is HandCameraClassifier
    assert_same_inference(clf, back, X, seed)
    for T in test_inputs(X, seed):
        r, s = clf.recognise(T), back.recognise(T)
        for field in ("kind", "label", "stability", "margin", "channels", "channel_names"):
            np.testing.assert_array_equal(getattr(r, field), getattr(s, field))
    for attr in ("gesture_classes_", "object_classes_", "stability_classes_", "channel_names_"):
        np.testing.assert_array_equal(getattr(back, attr), getattr(clf, attr))
        assert getattr(back, attr).dtype == object
    assert back.score(X, Y) == clf.score(X, Y)


def test_metadata(tmp_path, seed):
    X, Y = table_data(seed)
    clf = HandCameraClassifier(n_vq=6, n_pca=3, n_llm=3, random_state=seed).fit(X, Y)
    window = Window(size=(5, 4), rect=(0.1, 0.1, 0.8, 0.8), normalize="zscore")
    checksum = data_checksum(X, Y)
    path = save_model(clf, tmp_path / "hc.npz", window=window, data_checksum=checksum)
    info = model_info(path)
    assert info["format"] == "vplnet-model" and info["format_version"] == 2
    assert info["vplnet_version"] == __import__("vplnet").__version__
    assert info["estimator"] == "HandCameraClassifier"
    # JSON keeps tuples (window_shape) as lists
    params = {k: tuple(v) if isinstance(v, list) else v for k, v in info["params"].items()}
    assert params == clf.get_params()
    assert info["n_features_in"] == 20 and info["n_channels"] == 7
    assert info["channels"]["names"] == list(clf.channel_names_)
    assert info["channels"]["groups"]["stability"] == ["stable", "semi-stable", "unstable"]
    assert Window.from_dict(info["window"]) == window
    assert info["data_checksum"] == checksum and len(checksum) == 64
    assert info["created"].endswith("+00:00")
    assert info["n_training_windows"] == len(X) and info["file_size"] == path.stat().st_size
    assert info["arrays"]["pca/components"]["shape"] == [clf.n_cells_, 3, 20]
    # an ordinary npz: numpy without pickle and zipfile read it
    with np.load(path, allow_pickle=False) as z:
        assert json.loads(z["metadata.json"]) == {k: v for k, v in info.items()
                                                  if k not in ("path", "file_size")}
        np.testing.assert_array_equal(z["vq/centres"], clf.reference_vectors_)
    with zipfile.ZipFile(path) as zf:
        assert all(i.compress_type == zipfile.ZIP_STORED for i in zf.infolist())


# -- atomic writing -------------------------------------------------------------------------


@pytest.fixture
def fitted(seed):
    X, y = blobs(seed)
    return VPLClassifier(n_vq=3, n_pca=2, n_llm=3, random_state=seed).fit(X, y), X


def test_a_failed_save_leaves_the_old_file_and_no_temp_file(tmp_path, fitted, monkeypatch):
    clf, X = fitted
    path = tmp_path / "m.npz"
    path.write_bytes(b"the old model")

    def boom(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(model_file.os, "replace", boom)
    with pytest.raises(OSError, match="disk full"):
        save_model(clf, path)
    assert path.read_bytes() == b"the old model"
    assert os.listdir(tmp_path) == ["m.npz"]

    monkeypatch.undo()
    monkeypatch.setattr(model_file.os, "fsync", boom)
    with pytest.raises(OSError, match="disk full"):
        save_model(clf, path)
    assert path.read_bytes() == b"the old model" and os.listdir(tmp_path) == ["m.npz"]

    monkeypatch.undo()
    save_model(clf, path)
    assert os.listdir(tmp_path) == ["m.npz"]
    np.testing.assert_array_equal(load_model(path).predict(X), clf.predict(X))


def test_save_refuses_unfitted_foreign_and_bad_arguments(tmp_path, fitted):
    clf, X = fitted
    path = tmp_path / "m.npz"
    path.write_bytes(b"old")
    with pytest.raises(ModelFileError, match=r"m\.npz: the VPLClassifier is not fitted"):
        save_model(VPLClassifier(), path)
    with pytest.raises(ModelFileError, match="cannot save a SangerPCA; expected a fitted"):
        save_model(SangerPCA(1).fit(X), path)
    with pytest.raises(ModelFileError, match=r"window 81 x 59 makes 4779 features, but the "
                                             r"model was fitted on 12"):
        save_model(clf, path, window=Window())
    with pytest.raises(ModelFileError, match="window=.* is not a vplnet.data.Window"):
        save_model(clf, path, window={"size": [4, 3]})
    with pytest.raises(ModelFileError, match="data_checksum='abc' is not a sha256 hex"):
        save_model(clf, path, data_checksum="abc")
    with pytest.raises(ModelFileError, match="folder .*nowhere.* does not exist"):
        save_model(clf, tmp_path / "nowhere" / "m.npz")
    assert path.read_bytes() == b"old" and os.listdir(tmp_path) == ["m.npz"]


# -- bad files ----------------------------------------------------------------------------


@pytest.fixture
def model_path(tmp_path, fitted):
    return save_model(fitted[0], tmp_path / "model.npz")


def rewrite(path, *, replace=None, drop=(), meta=None):
    """Copy the archive at ``path`` with members replaced / dropped / metadata edited."""
    with zipfile.ZipFile(path) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    if meta is not None:
        m = json.loads(members["metadata.json"])
        meta(m)
        members["metadata.json"] = json.dumps(m).encode()
    members.update(replace or {})
    with zipfile.ZipFile(path, "w") as zf:
        for name, blob in members.items():
            if name not in drop:
                zf.writestr(name, blob)


def npy(a, allow_pickle=False):
    buf = io.BytesIO()
    np.save(buf, a, allow_pickle=allow_pickle)
    return buf.getvalue()


def assert_refused(path, match):
    before = path.read_bytes()
    with pytest.raises(ModelFileError, match=match) as info:
        load_model(path)
    assert str(path) in str(info.value)
    assert path.read_bytes() == before  # the input is not changed
    return info.value


def test_foreign_files(tmp_path):
    text = tmp_path / "notes.txt"
    text.write_text("hello")
    assert_refused(text, r"notes\.txt: is not a vplnet model file: not a zip/npz archive")
    plain = tmp_path / "plain.npz"
    np.savez(plain, a=np.arange(3))
    assert_refused(plain, r"plain\.npz: is not a vplnet model file: the archive has no "
                          r"metadata\.json member")
    with pytest.raises(ModelFileError, match="no such file"):
        load_model(tmp_path / "missing.npz")
    with pytest.raises(ModelFileError, match="is a folder"):
        model_info(tmp_path)


def test_truncated_file(model_path):
    data = model_path.read_bytes()
    model_path.write_bytes(data[: len(data) // 2])
    assert_refused(model_path, "is a damaged or truncated zip archive")
    with pytest.raises(ModelFileError, match="truncated"):
        model_info(model_path)


def test_flipped_bytes_in_an_array(model_path):
    data = bytearray(model_path.read_bytes())
    with zipfile.ZipFile(model_path) as zf:
        info = zf.getinfo("pca/components.npy")
    middle = info.header_offset + 30 + len(info.filename) + info.file_size // 2
    data[middle:middle + 4] = bytes(b ^ 0xFF for b in data[middle:middle + 4])
    model_path.write_bytes(bytes(data))
    assert_refused(model_path, r"array 'pca/components' is damaged \(Bad CRC-32")


def test_changed_array_with_a_valid_crc(model_path):
    with np.load(model_path, allow_pickle=False) as z:
        means = z["pca/means"].copy()
    means[0, 0] += 1e-9
    rewrite(model_path, replace={"pca/means.npy": npy(means)})
    assert_refused(model_path, r"array 'pca/means' is corrupted: its sha256 is")


def _first_pca(meta, edit):
    """``edit(pca_states, c)`` for the first cell ``c`` that has a PCA net."""
    pca = meta["state"]["pca"]
    edit(pca, next(c for c, p in enumerate(pca) if p is not None))


@pytest.mark.parametrize("edit, match", [
    (lambda m: m.pop("format"), r"field 'format' is None; expected 'vplnet-model'"),
    (lambda m: m.update(format="other-tool"), r"field 'format' is 'other-tool'; expected"),
    (lambda m: m.update(format_version="1"), r"field 'format_version' is '1'; expected a "
                                             r"positive integer"),
    (lambda m: m.update(format_version=3, vplnet_version="9.0.0"),
     r"field 'format_version' is 3: written by a newer vplnet 9\.0\.0; .* upgrade vplnet"),
    (lambda m: m.update(estimator="RandomForest"),
     r"field 'estimator' is 'RandomForest'; expected one of \['HandCameraClassifier', "
     r"'VPLClassifier'\]"),
    (lambda m: m.update(estimator=["VPLClassifier"]),
     r"field 'estimator' is \['VPLClassifier'\]; expected one of"),
    (lambda m: m.update(state=[]), r"field 'state' is \[\]; expected a JSON object with the "
                                   r"fitted state"),
    (lambda m: _first_pca(m, lambda pca, c: pca.__setitem__(c, "x")),
     r"inconsistent \(string indices"),
    (lambda m: _first_pca(m, lambda pca, c: pca[c].update(solver="svd")),
     r"inconsistent \(cell \d+: PCA solver 'svd', expected 'gha', 'exact' or 'randomized'\)"),
    (lambda m: m.update(window={"size": [0, 3]}), r"field 'window' is .*positive integers"),
    (lambda m: m.update(n_cells=m["n_cells"] + 1),
     r"array 'cell_sizes' has shape \(\d+,\); expected \(\d+,\) from the metadata"),
    (lambda m: m.update(n_features_in=7, n_descriptor_features=7),
     r"array 'vq/centres' has shape .* expected"),
    (lambda m: m.update(n_features_in=7), r"'n_descriptor_features' is 12 but n_features_in is 7"),
    (lambda m: m.update(n_channels="three"), r"field 'n_channels' is 'three'; expected"),
    (lambda m: m["arrays"].pop("llm/outputs"), r"field 'arrays' has no entry for "
                                               r"'llm/outputs'"),
    (lambda m: m["params"].update(n_vq=-1), r"fitted state in the metadata is inconsistent"),
    (lambda m: m["state"].pop("tie_seed"), r"inconsistent \(missing field 'tie_seed'\)"),
])
def test_bad_metadata(model_path, edit, match):
    rewrite(model_path, meta=edit)
    assert_refused(model_path, match)


def test_metadata_that_is_not_json(model_path):
    rewrite(model_path, replace={"metadata.json": b"\xff{not json"})
    assert_refused(model_path, r"metadata\.json is not valid UTF-8 JSON")


def test_missing_array(model_path):
    rewrite(model_path, drop=["llm/jacobians.npy"])
    assert_refused(model_path, r"array 'llm/jacobians' is missing \(no member "
                               r"'llm/jacobians\.npy'\)")


def test_shape_inconsistent_with_the_metadata(model_path):
    with np.load(model_path, allow_pickle=False) as z:
        sizes = z["cell_sizes"]
    shorter = sizes[:-1]
    rewrite(model_path, replace={"cell_sizes.npy": npy(shorter)},
            meta=lambda m: m["arrays"]["cell_sizes"].update(
                shape=list(shorter.shape),
                sha256=__import__("hashlib").sha256(shorter.tobytes()).hexdigest()))
    assert_refused(model_path, r"array 'cell_sizes' has shape \(\d+,\); expected \(\d+,\)")


CALLS = []


def record(*args):
    CALLS.append(args)
    return "unpickled"


class Trap:
    """Unpickling this object would call :func:`record`."""

    def __reduce__(self):
        return record, ("trap",)


@pytest.mark.parametrize("member", ["classes.npy", "extra.npy"])
def test_a_pickled_member_is_refused_without_unpickling(model_path, member):
    CALLS.clear()
    rewrite(model_path, replace={member: npy(np.array([Trap(), 1], dtype=object),
                                             allow_pickle=True)})
    assert_refused(model_path, rf"member '{member}' holds an object array .* needs pickle "
                               r"to load; refused")
    assert CALLS == []


def test_read_array_refuses_pickles_itself(model_path):
    CALLS.clear()
    rewrite(model_path, replace={"classes.npy": npy(np.array([Trap()], dtype=object),
                                                    allow_pickle=True)})
    with zipfile.ZipFile(model_path) as zf:
        with pytest.raises(ModelFileError, match="array 'classes' has dtype object which "
                                                 "needs pickle"):
            _reader._read_array(zf, model_path, "classes", None)
    assert CALLS == []


# -- vplnet inspect -----------------------------------------------------------------------


def test_cli_inspect(tmp_path, seed, capsys):
    X, Y = table_data(seed, d=20)
    clf = HandCameraClassifier(n_vq=6, n_pca=3, n_llm=3, random_state=seed).fit(X, Y)
    path = save_model(clf, tmp_path / "hc.npz", window=Window(size=(5, 4)),
                      data_checksum=data_checksum(X, Y))
    assert main(["inspect", str(path)]) == 0
    out = capsys.readouterr().out
    assert f"{path}: vplnet model, format vplnet-model version 2" in out
    assert "estimator: HandCameraClassifier(" in out and "n_vq=6" in out
    assert "input: 20 features; window 5 x 4 pixels" in out
    assert "channels: 7; gesture (2): left, right; object (2): bolt, cube; stability (3)" in out
    assert f"data checksum: {data_checksum(X, Y)}" in out


def test_cli_inspect_vpl_without_window(model_path, capsys):
    assert main(["inspect", str(model_path)]) == 0
    out = capsys.readouterr().out
    assert "no window stored" in out and "classes (3): 0, 1, 2" in out
    assert "data checksum: not stored" in out


def test_cli_inspect_a_foreign_file_is_exit_1_with_one_line(tmp_path, capsys):
    bad = tmp_path / "photo.png"
    bad.write_bytes(b"\x89PNG\r\n")
    assert main(["inspect", str(bad)]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("vplnet inspect: error: ")
    assert "photo.png: is not a vplnet model file" in lines[0]
    assert "Traceback" not in captured.err


@pytest.mark.parametrize("n_vq", [1, 24], ids=["plain-pca", "one-window-cells"])
def test_round_trip_of_one_cell_and_of_cells_without_a_pca_net(tmp_path, seed, n_vq):
    X, y = blobs(seed, per_class=8)  # 24 windows: n_vq=24 gives one window per cell
    clf = VPLClassifier(n_vq=n_vq, n_pca=3, n_llm=2, random_state=seed).fit(X, y)
    back = load_model(save_model(clf, tmp_path / "m.npz"))
    assert_same_inference(clf, back, X, seed)
    assert [p is None for p in back.pca_nets_] == [p is None for p in clf.pca_nets_]
    if n_vq > 1:
        assert all(p is None for p in back.pca_nets_)
