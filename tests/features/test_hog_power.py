"""HOG(power=p): scikit-image's HOG raised to p (beyond scikit-image), stored with the model."""

import numpy as np
import pytest
from skimage.feature import hog

from vplnet import make_classifier
from vplnet.data import Window, load_image_set
from vplnet.features import HOG, descriptor_from_dict
from vplnet.io import load_model, save_model

import _windows


@pytest.fixture(scope="module", params=["real", "synthetic"])
def windows(request):
    """20 LSA16 handshapes as 59 x 81 windows and their targets, or (``synthetic``, run
    without the data) windows of that shape built in code, of four made-up gestures."""
    if request.param == "synthetic":
        return _windows.windows(20, (59, 81), seed=5), np.array(
            [[f"gesture{i % 4}", "", ""] for i in range(20)])
    lsa16_dir = request.getfixturevalue("lsa16_dir")
    s = load_image_set(lsa16_dir, columns={"gesture": "class_name", "group": "subject"})
    s = s.select(np.arange(len(s)) % 40 == 0)
    return s.windows(Window()), s.targets


@pytest.mark.parametrize("power", [0.5, 0.3, 1.0])
def test_power_of_skimage_hog(windows, power):
    X, _ = windows
    F = HOG(power=power).fit_transform(X)
    ref = np.stack([hog(x.reshape(59, 81), orientations=9, pixels_per_cell=(8, 8),
                        cells_per_block=(2, 2), block_norm="L2-Hys") for x in X]) ** power
    np.testing.assert_allclose(F, ref, rtol=1e-5, atol=2e-6)


def test_power_round_trips_and_is_validated(windows, tmp_path, seed):
    X, Y = windows
    d = HOG(power=0.5)
    assert descriptor_from_dict(d.to_dict()).power == 0.5
    with pytest.raises(ValueError, match="power"):
        HOG(power=1.5).fit(X)
    model = make_classifier("paper", descriptor=d, n_vq=2, n_pca=3, n_llm=2,
                            random_state=seed).fit(X, Y)
    back = load_model(save_model(model, tmp_path / "m.npz"))
    assert back.descriptor_.power == 0.5
    np.testing.assert_array_equal(back.channel_outputs(X), model.channel_outputs(X))
