"""Rejection and the centring cue on a model with a descriptor: distances and
reconstruction errors are measured where the nets live, in the descriptor's space."""

import numpy as np
import pytest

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
    decision = decider.decide(d.X[0], 0)  # measured where the nets live
    assert decision.distance == pytest.approx(float(want[0]), rel=1e-5)
    assert decision.error == pytest.approx(
        float(model.reconstruction_error(d.X[:1].astype(np.float32))[0]), rel=1e-5)
    # an empty view (a blank window: no gradients at all) is far from every reference
    # vector in HOG space and badly reconstructed: rejected on both counts.  (Uniform noise
    # is not: its block-normalised histograms are flat, near the average of the set.)
    blank = np.full((1, d.X.shape[1]), 0.5, dtype=np.float32)
    assert nearest_reference_distance(model, blank)[0] > cal.distance_threshold
    assert model.reconstruction_error(blank)[0] > cal.error_threshold
    assert not decider.decide(blank[0], 1).recognised


def test_centring_cue_on_a_hog_model_points_back(seed):
    """The cue searches shifts for the lowest reconstruction error, in HOG space here.

    Measured on 60 held-out synthetic hands (seed 1), recommended preset: unshifted 0.77
    "centred"; 4 px shifts told the right way back 0.53 / 0.50 (right / left) and 0.27 /
    0.28 (down / up) -- weaker than on raw windows (0.83; 0.65; 0.78), since HOG's 8 x 8
    cells pool away small shifts, but far above chance (1/9 for both signs right).
    """
    import numba

    from vplnet.data import Window
    from vplnet.live import CentringSearch

    pad = 24
    data = make_hand_camera_set(130, 60, random_state=0)
    model = make_classifier("recommended", random_state=0).fit(data.X, data.targets)
    s = CentringSearch(model, Window(rect=(pad, pad, 81, 59)), max_shift=4)
    frames = [np.round(img * 255).astype(np.uint8)
              for img in make_hand_camera_set(60, 0, random_state=1).images]

    def frame(img, dx, dy):
        return np.roll(np.roll(np.pad(img, pad, mode="edge"), dy, axis=0), dx, axis=1)

    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        rates = {}
        for dx, dy in [(0, 0), (4, 0), (0, 4)]:
            got = np.array([(c.dx, c.dy) for c in (s.search(frame(f, dx, dy)) for f in frames)])
            rates[dx, dy] = float(((np.sign(got[:, 0]) == np.sign(dx))
                                   & (np.sign(got[:, 1]) == np.sign(dy))).mean())
    finally:
        numba.set_num_threads(threads)
    assert rates[0, 0] >= 0.6 and rates[4, 0] >= 0.35 and rates[0, 4] >= 0.15, rates


def test_assess_is_recognise_distance_and_error_at_once(seed):
    d = make_hand_camera_set(24, 12, random_state=seed)
    model = make_classifier("recommended", n_vq=3, n_pca=4, n_llm=2,
                            random_state=seed).fit(d.X, d.targets)
    X = d.X.astype(np.float32)
    r, dist, err = model.assess(X)
    ref = model.recognise(X)
    for field in ("kind", "label", "stability", "margin", "channels"):
        np.testing.assert_array_equal(getattr(r, field), getattr(ref, field))
    np.testing.assert_array_equal(dist, model.reference_distance(X))
    np.testing.assert_array_equal(dist, nearest_reference_distance(model, X))
    np.testing.assert_array_equal(err, model.reconstruction_error(X))
