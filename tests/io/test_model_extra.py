"""save_model's ``extra``: a JSON object kept in the metadata (what teaching records)."""

import numpy as np
import pytest

from vplnet import HandCameraClassifier
from vplnet.data import make_hand_camera_set
from vplnet.io import ModelFileError, load_model, model_info, save_model


@pytest.fixture(scope="module")
def model():
    d = make_hand_camera_set(30, 10, random_state=0)
    return HandCameraClassifier(4, 4, 2, random_state=0).fit(d.X, d.targets), d.X


def test_extra_is_kept_and_the_model_loads_the_same(model, tmp_path):
    m, X = model
    extra = {"teach": {"rows": 42, "score": 0.875, "classes": ["a", "b"], "base": None}}
    save_model(m, tmp_path / "m.npz", extra=extra)
    assert model_info(tmp_path / "m.npz")["extra"] == extra
    np.testing.assert_array_equal(load_model(tmp_path / "m.npz").channel_outputs(X),
                                  m.channel_outputs(X))
    save_model(m, tmp_path / "plain.npz")
    assert "extra" not in model_info(tmp_path / "plain.npz")


@pytest.mark.parametrize("extra,match", [
    ([1, 2], r"extra=\[1, 2\] is not a dict"),
    ({"x": object()}, r"extra is not plain JSON"),
    ({"x": float("nan")}, r"extra is not plain JSON"),
    ({"x": "y" * 70000}, r"extra is \d+ characters of JSON; expected at most 65536"),
])
def test_bad_extra_is_refused_and_nothing_is_written(model, tmp_path, extra, match):
    with pytest.raises(ModelFileError, match=match):
        save_model(model[0], tmp_path / "m.npz", extra=extra)
    assert not list(tmp_path.iterdir())
