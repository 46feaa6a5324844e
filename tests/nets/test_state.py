"""Each net's saved state (``_get_state`` / ``_from_state``, see ``vplnet.nets._state``):
JSON values and plain arrays, and a restored net infers as the fitted one, bit for bit."""

import json

import numpy as np
import pytest

from vplnet import (
    AEVQuantizer,
    HandCameraClassifier,
    LocalLinearMap,
    SangerPCA,
    VPLClassifier,
)
from vplnet.nets._state import StateError


def _restored(net):
    arrays, values = net._get_state()
    assert json.loads(json.dumps(values)) == values  # JSON as it is
    assert all(isinstance(a, np.ndarray) and not a.dtype.hasobject for a in arrays.values())
    return type(net)._from_state(arrays, json.loads(json.dumps(values)))


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_the_nested_nets_restore_themselves(seed, dtype):
    rng = np.random.default_rng(seed)
    X = rng.normal(0, 1, (80, 6)).astype(dtype)
    T = rng.normal(0, 1.5, (30, 6)).astype(dtype)
    vq = AEVQuantizer(5, max_interval=64, tol=1e-3, random_state=seed).fit(X)
    back = _restored(vq)
    assert back.get_params() == vq.get_params()
    np.testing.assert_array_equal(back.predict(T), vq.predict(T))
    np.testing.assert_array_equal(back.transform(T), vq.transform(T))
    assert not hasattr(back, "labels_")
    for solver in ("gha", "exact", "randomized", "auto"):
        pca = SangerPCA(3, solver=solver, random_state=seed).fit(X)
        back = _restored(pca)
        assert back.solver_ == pca.solver_ and back.n_samples_seen_ == pca.n_samples_seen_
        assert back.components_.flags.f_contiguous == pca.components_.flags.f_contiguous
        np.testing.assert_array_equal(back.transform(T), pca.transform(T))
        np.testing.assert_array_equal(back.reconstruction_error(T), pca.reconstruction_error(T))
    for y in (X[:, 0] ** 2, X[:, :2] ** 2):
        llm = LocalLinearMap(4, mode="soft", random_state=seed).fit(X, y)
        back = _restored(llm)
        assert back.quantizer_ is None
        np.testing.assert_array_equal(back.predict(T), llm.predict(T))


def test_a_classifier_restores_itself_and_refuses_what_json_cannot_hold(seed):
    rng = np.random.default_rng(seed)
    X = np.r_[rng.normal(0, 1, (20, 5)), rng.normal(3, 1, (20, 5))]
    y = np.repeat(["a", "b"], 20)
    for clf in (VPLClassifier(3, 2, 3, random_state=seed).fit(X, y),
                HandCameraClassifier(3, 2, 3, random_state=seed).fit(
                    X, np.c_[np.where(y == "a", "left", ""), np.where(y == "a", "", "cube")])):
        arrays, values = clf._get_state()
        back = type(clf)._from_state(arrays, json.loads(json.dumps(values)))
        np.testing.assert_array_equal(back.channel_outputs(X), clf.channel_outputs(X))
    odd = VPLClassifier(3, 2, 3, random_state=seed).fit(X, y)
    odd.classes_ = np.array([1, "b"], dtype=object)  # labels that str cannot stand for
    with pytest.raises(StateError, match="classes_ of VPLClassifier hold non-str objects"):
        odd._get_state()
    arrays, values = clf._get_state()
    with pytest.raises(StateError, match="field 'state' is None; expected a JSON object"):
        type(clf)._from_state(arrays, {**values, "state": None})
