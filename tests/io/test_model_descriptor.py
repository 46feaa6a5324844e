"""Model files keep the descriptor stage (JSON parameters, no pickle); format-1 files load."""

import io
import json
import zipfile

import numpy as np
import pytest
from sklearn.preprocessing import FunctionTransformer

from vplnet import HandCameraClassifier
from vplnet.features import Raw
from vplnet.io import ModelFileError, load_model, model_info, save_model


class _Halves(Raw):
    """A test descriptor that changes the length: the mean of each half of the window."""

    def _n_features_out(self, n_features_in):
        return 2

    def _describe(self, X):
        h = X.shape[1] // 2
        return np.stack([X[:, :h].mean(axis=1), X[:, h:].mean(axis=1)], axis=1).astype(X.dtype)


def _data(seed):
    rng = np.random.default_rng(seed)
    X = rng.uniform(0, 1, (60, 20))
    X[30:, :10] += 1.0
    Y = np.full((60, 3), "", dtype=object)
    Y[:30, 0] = "left"
    Y[30:, 1] = "cube"
    Y[30:, 2] = np.where(np.arange(30) % 2, "stable", "unstable")
    return X, Y


def test_descriptor_round_trip(tmp_path, seed, monkeypatch):
    from vplnet.features import _registry

    monkeypatch.setitem(_registry.DESCRIPTORS, "_Halves", _Halves)
    X, Y = _data(seed)
    clf = HandCameraClassifier(3, 2, 3, descriptor=_Halves(), random_state=seed).fit(X, Y)
    path = save_model(clf, tmp_path / "m.npz")
    info = model_info(path)
    assert info["format_version"] == 2
    assert info["descriptor"] == {"name": "_Halves", "params": {}}
    assert info["n_descriptor_features"] == 2 and info["n_features_in"] == 20
    back = load_model(path)
    assert isinstance(back.descriptor, _Halves) and isinstance(back.descriptor_, _Halves)
    assert back.descriptor_.n_features_out_ == 2
    np.testing.assert_array_equal(back.channel_outputs(X), clf.channel_outputs(X))
    np.testing.assert_array_equal(back.reference_vectors_, clf.reference_vectors_)


def test_a_descriptor_outside_vplnet_features_is_refused(tmp_path, seed):
    X, Y = _data(seed)
    clf = HandCameraClassifier(3, 2, 3, descriptor=FunctionTransformer(np.sqrt),
                               random_state=seed).fit(X, Y)
    with pytest.raises(ModelFileError, match="only the descriptors of vplnet.features"):
        save_model(clf, tmp_path / "m.npz")
    assert not (tmp_path / "m.npz").exists()


def _rewrite_metadata(path, change):
    with zipfile.ZipFile(path) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    meta = json.loads(members["metadata.json"])
    change(meta)
    members["metadata.json"] = json.dumps(meta).encode()
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for n, b in members.items():
            zf.writestr(n, b)
    path.write_bytes(buf.getvalue())


def test_format_1_files_still_load(tmp_path, seed):
    X, Y = _data(seed)
    clf = HandCameraClassifier(3, 2, 3, random_state=seed).fit(X, Y)
    path = save_model(clf, tmp_path / "v1.npz")

    def as_v1(meta):  # what vplnet wrote before the descriptor stage
        meta["format_version"] = 1
        del meta["descriptor"], meta["n_descriptor_features"], meta["params"]["descriptor"]

    _rewrite_metadata(path, as_v1)
    back = load_model(path)
    assert back.descriptor is None and back.descriptor_ is None
    np.testing.assert_array_equal(back.channel_outputs(X), clf.channel_outputs(X))


@pytest.mark.parametrize("bad, match", [
    ({"name": "Pickle", "params": {}}, "descriptor name 'Pickle' is not known"),
    ({"name": "Raw", "params": {"x": 1}}, "unknown parameter"),
    ({"name": "Raw"}, "keys 'name' and 'params'"),
    ([1, 2], "keys 'name' and 'params'"),
])
def test_a_bad_descriptor_field_is_refused(tmp_path, seed, bad, match):
    X, Y = _data(seed)
    path = save_model(HandCameraClassifier(3, 2, 3, random_state=seed).fit(X, Y),
                      tmp_path / "m.npz")
    _rewrite_metadata(path, lambda meta: meta.__setitem__("descriptor", bad))
    with pytest.raises(ModelFileError, match=match) as e:
        load_model(path)
    assert str(path) in str(e.value)


def test_a_descriptor_that_does_not_fit_the_arrays_is_refused(tmp_path, seed, monkeypatch):
    from vplnet.features import _registry

    monkeypatch.setitem(_registry.DESCRIPTORS, "_Halves", _Halves)
    X, Y = _data(seed)
    path = save_model(HandCameraClassifier(3, 2, 3, random_state=seed).fit(X, Y),
                      tmp_path / "m.npz")  # nets on 20 raw features
    _rewrite_metadata(path, lambda meta: meta.__setitem__(
        "descriptor", {"name": "_Halves", "params": {}}))
    with pytest.raises(ModelFileError, match="descriptor makes 2 features"):
        load_model(path)
