"""Rejection and the centring cue on a model with a descriptor: distances and
reconstruction errors are measured where the nets live, in the descriptor's space."""

import numpy as np

from vplnet import make_classifier
from vplnet.data import make_hand_camera_set
from vplnet.live import Decider, calibrate, nearest_reference_distance


def test_reference_distance_is_measured_on_the_features(seed):
    d = make_hand_camera_set(24, 12, random_state=seed)
    model = make_classifier("recommended", n_vq=3, n_pca=4, n_llm=2,
                            random_state=seed).fit(d.X, d.targets)
    F = model.describe(d.X).astype(np.float64)
    R = model.reference_vectors_.astype(np.float64)
    want = np.sqrt(((F[:, None, :] - R[None]) ** 2).sum(axis=2).min(axis=1))
    np.testing.assert_allclose(nearest_reference_distance(model, d.X), want, rtol=1e-6,
                               atol=1e-6)
    cal = calibrate(model, d.X, d.targets, cv=3)
    assert cal.distance_threshold > 0 and cal.error_threshold > 0
    decider = Decider(model, calibration=cal)
    decision = decider.decide(d.X[0], 0)
    assert decision.reason is None or isinstance(decision.reason, str)
    # an empty view (a blank window: no gradients at all) is far from every reference
    # vector in HOG space and badly reconstructed: rejected on both counts.  (Uniform noise
    # is not: its block-normalised histograms are flat, near the average of the set.)
    blank = np.full((1, d.X.shape[1]), 0.5, dtype=np.float32)
    assert nearest_reference_distance(model, blank)[0] > cal.distance_threshold
    assert model.reconstruction_error(blank)[0] > cal.error_threshold
    assert not decider.decide(blank[0], 1).recognised
