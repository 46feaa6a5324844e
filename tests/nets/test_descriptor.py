"""The descriptor stage inside the VPL: the nets on ``descriptor(X)`` are the nets on the
features themselves, in every inference method, for fit and partial_fit."""

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.preprocessing import FunctionTransformer

from vplnet import HandCameraClassifier, VPLClassifier
from vplnet.features import Raw


def _sqrt():
    return FunctionTransformer(np.sqrt)


@pytest.fixture
def windows(seed):
    rng = np.random.default_rng(seed)
    centres = rng.uniform(0, 1, (4, 30))
    X = np.clip(np.repeat(centres, 25, axis=0) + rng.normal(0, 0.08, (100, 30)), 0, 1)
    y = np.repeat(np.arange(4), 25)
    return X, y, rng


def test_descriptor_equals_the_nets_on_its_features(windows, seed):
    X, y, rng = windows
    Xt = np.clip(X[::3] + rng.normal(0, 0.05, X[::3].shape), 0, 1)
    with_d = VPLClassifier(4, 3, 5, descriptor=_sqrt(), random_state=seed).fit(X, y)
    on_f = VPLClassifier(4, 3, 5, random_state=seed).fit(np.sqrt(X), y)
    np.testing.assert_array_equal(with_d.reference_vectors_, on_f.reference_vectors_)
    np.testing.assert_array_equal(with_d.channel_outputs(Xt), on_f.channel_outputs(np.sqrt(Xt)))
    np.testing.assert_array_equal(with_d.reconstruction_error(Xt),
                                  on_f.reconstruction_error(np.sqrt(Xt)))
    c1, p1 = with_d.features(Xt)
    c2, p2 = on_f.features(np.sqrt(Xt))
    np.testing.assert_array_equal(c1, c2)
    np.testing.assert_array_equal(p1, p2)
    np.testing.assert_array_equal(with_d.describe(Xt), np.sqrt(Xt))
    assert with_d.n_features_in_ == X.shape[1]
    assert with_d.descriptor is not with_d.descriptor_  # cloned, the parameter untouched


def test_raw_is_no_descriptor(windows, seed):
    X, y, _ = windows
    a = VPLClassifier(4, 3, 5, descriptor=Raw(), random_state=seed).fit(X, y)
    b = VPLClassifier(4, 3, 5, random_state=seed).fit(X, y)
    np.testing.assert_array_equal(a.channel_outputs(X), b.channel_outputs(X))
    np.testing.assert_array_equal(a.channel_outputs(X.astype(np.float32)),
                                  b.channel_outputs(X.astype(np.float32)))


def test_partial_fit_streams_through_the_descriptor(windows, seed):
    X, y, _ = windows
    Y = np.full((len(y), 3), "", dtype=object)
    Y[:, 0] = np.array(["a", "b", "c", "d"])[y]
    order = np.random.default_rng(seed).permutation(len(X))
    X, Y = X[order], Y[order]
    kw = dict(n_vq=3, n_pca=3, n_llm=4, partial_fit_buffer=40, random_state=seed)
    with_d = HandCameraClassifier(descriptor=_sqrt(), **kw)
    on_f = HandCameraClassifier(**kw)
    for i in range(0, len(X), 20):
        with_d.partial_fit(X[i:i + 20], Y[i:i + 20])
        on_f.partial_fit(np.sqrt(X[i:i + 20]), Y[i:i + 20])
    np.testing.assert_allclose(with_d.channel_outputs(X), on_f.channel_outputs(np.sqrt(X)),
                               rtol=0, atol=1e-12)


def test_clone_and_params_reach_the_descriptor():
    clf = HandCameraClassifier(descriptor=FunctionTransformer(np.sqrt, validate=False))
    assert "descriptor__func" in clf.get_params(deep=True)
    c = clone(clf)
    assert c.descriptor is not clf.descriptor
    assert c.descriptor.func is np.sqrt


def test_a_descriptor_without_transform_is_refused(windows):
    X, y, _ = windows
    with pytest.raises(ValueError, match="descriptor"):
        VPLClassifier(2, 2, 2, descriptor="hog").fit(X, y)
