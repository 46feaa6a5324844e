"""Decisions: calibrated rejection, k-of-n smoothing, the dead-man timer, calibration files."""

import json

import numpy as np
import pytest

from vplnet.live import (Calibration, Decider, calibrate, calibration_path,
                         nearest_reference_distance)


def _x(frame):
    return (frame.astype(np.float32) / 255).ravel()


def test_distance_is_the_vq_best_match_distance(trained):
    model, X = trained["model"], trained["data"].X[:20]
    d = nearest_reference_distance(model, X)
    ref = np.sqrt(((X[:, None, :].astype(np.float64)
                    - model.reference_vectors_[None].astype(np.float64)) ** 2).sum(-1).min(1))
    np.testing.assert_allclose(d, ref, rtol=1e-4)


def test_calibration_accepts_new_windows_and_rejects_unknown_ones(trained, seed):
    from vplnet.data import make_hand_camera_set

    model, cal = trained["model"], trained["calibration"]
    new = make_hand_camera_set(130, 60, random_state=1000 + seed % 1000)
    d = nearest_reference_distance(model, new.X)
    e = model.reconstruction_error(new.X)
    accepted = (d <= cal.distance_threshold) & (e <= cal.error_threshold)
    # out-of-fold thresholds: new windows of the known classes pass.  Measured over new sets
    # of seeds 1000-1019: 99.5-100 % accepted (seeds 100-103: 99.0-99.5 %; thresholds from
    # the training windows themselves accepted only 37-44 % there).
    assert accepted.mean() >= 0.95
    rng = np.random.default_rng(seed)
    unknown = np.vstack([rng.random((20, 4779)), np.zeros((1, 4779)), np.ones((1, 4779))])
    unknown = unknown.astype(np.float32)
    du = nearest_reference_distance(model, unknown)
    eu = model.reconstruction_error(unknown)
    # noise windows are at distance ~21.5 against a threshold of ~10.8; black and white ~30
    assert ((du > cal.distance_threshold) | (eu > cal.error_threshold)).all()
    # and the margin alone would have accepted them: the LLM experts extrapolate
    assert (model.recognise(unknown).margin > 0.5).mean() > 0.5


def test_training_windows_alone_give_too_tight_thresholds(trained):
    model, data = trained["model"], trained["data"]
    inside = calibrate(model, data.X)  # no targets: the windows are taken as held out
    assert inside.error_threshold < 0.5 * trained["calibration"].error_threshold


def test_decider_rejects_with_a_reason(trained, blank_frame):
    dec = Decider(trained["model"], calibration=trained["calibration"])
    rng = np.random.default_rng(0)
    d = dec.decide(rng.random(4779).astype(np.float32), 0)
    assert not d.recognised and "unlike the training data: reconstruction error" in d.reason
    assert d.active is None and d.error > trained["calibration"].error_threshold
    high = Decider(trained["model"], calibration=None, margin_threshold=2.0)
    d = high.decide(_x(blank_frame), 0)
    assert not d.recognised and d.reason.startswith("low margin")


def test_k_of_n_smoothing_on_a_recorded_sequence(trained, held_out):
    left, right = held_out["gesture:left"], held_out["gesture:right"]
    noise = np.random.default_rng(1).integers(0, 256, (59, 81), dtype=np.uint8)
    seq = [left[0], left[1], noise, left[2],    # this frame and 2 of the 4 before: left
           right[0], right[1],                  # not confirmed: stop at once; 2 rights only
           right[2],                            # 3 rights of the last 5 -> right
           left[3], noise,                      # a lone left, nothing: None
           right[3]]                            # rights at frames 5, 6, 9 of 5-9: right
    expect = [None, None, None, "left", None, None, "right", None, None, "right"]
    dec = Decider(trained["model"], calibration=trained["calibration"], k=3, n=5,
                  deadman_s=10.0)
    got = [dec.decide(_x(f), i * 33_000_000).gesture for i, f in enumerate(seq)]
    assert got == expect


def test_deadman_drops_the_gesture_when_frames_stop_confirming(trained, held_out):
    left = held_out["gesture:left"]
    dec = Decider(trained["model"], calibration=trained["calibration"], k=2, n=3,
                  deadman_s=0.5, stop_after=3)
    assert dec.decide(_x(left[0]), 0).gesture is None
    assert dec.decide(_x(left[1]), 100_000_000).gesture == "left"
    # the next frame comes 0.7 s later and is not a left: one miss would not drop it
    # (stop_after=3), but nothing confirmed "left" for more than 0.5 s
    rng = np.random.default_rng(2)
    d = dec.decide(rng.random(4779).astype(np.float32), 800_000_000)
    assert d.gesture is None
    assert dec.time_since_confirmed(800_000_000) == float("inf")


def test_object_and_its_stability_are_smoothed(trained, held_out):
    frames = [(f, o, s) for f, o, s in held_out["stability"] if o == "cube"]
    f, o, s = frames[0]
    dec = Decider(trained["model"], calibration=trained["calibration"])
    for i in range(3):
        d = dec.decide(_x(f), i)
    assert d.object == "cube" and d.gesture is None and d.active_stability == s


def test_bad_parameters_are_named(trained):
    with pytest.raises(ValueError, match="2k > n"):
        Decider(trained["model"], k=2, n=4)
    with pytest.raises(ValueError, match="deadman_s"):
        Decider(trained["model"], deadman_s=0)
    with pytest.raises(ValueError, match="stop_after=0"):
        Decider(trained["model"], stop_after=0)


def test_calibration_file_round_trip_and_refusals(tmp_path, trained):
    from vplnet import HandCameraClassifier

    cal = trained["calibration"]
    path = calibration_path(tmp_path / "hands.npz")
    assert path.name == "hands.live.json"
    cal.save(path)
    assert Calibration.load(path, trained["model"]) == cal
    assert not list(tmp_path.glob(".*tmp"))  # written through a renamed temporary file
    data = trained["data"]
    other = HandCameraClassifier(6, 4, 5, random_state=1).fit(data.X, data.targets)
    with pytest.raises(ValueError, match="another model"):
        Calibration.load(path, other)
    bad = json.loads(path.read_text())
    bad["error_threshold"] = -1
    path.write_text(json.dumps(bad))
    with pytest.raises(ValueError, match=r"hands.live.json: error_threshold=-1"):
        Calibration.load(path)
    path.write_text("{not json")
    with pytest.raises(ValueError, match="cannot be read as JSON"):
        Calibration.load(path)


def test_calibrations_are_found_and_saved_beside_the_model_file(tmp_path, trained):
    from vplnet.live import calibrate_and_save, calibration_file, load_calibration

    model, data = trained["model"], trained["data"]
    model_path = tmp_path / "hands.npz"
    assert calibration_file(model_path) == tmp_path / "hands.live.json"
    assert calibration_file(model_path, tmp_path / "c.json") == tmp_path / "c.json"
    assert calibration_file(path=str(tmp_path / "c.json")) == tmp_path / "c.json"
    with pytest.raises(ValueError, match=r"model_path=None and path=None"):
        calibration_file()

    with pytest.raises(FileNotFoundError, match=r"no calibration beside model_path=.*"
                                                r"hands\.npz.*hands\.live\.json does not "
                                                r"exist; make one with calibrate_and_save"):
        load_calibration(model, model_path=model_path)
    with pytest.raises(FileNotFoundError, match=r"path='.*c\.json': the calibration file "
                                                r"does not exist"):
        load_calibration(model, model_path=model_path, path=tmp_path / "c.json")

    cal, where = calibrate_and_save(model, data.X, data.targets, model_path=model_path)
    assert where == tmp_path / "hands.live.json" and cal == trained["calibration"]
    assert load_calibration(model, model_path=model_path) == cal
    assert Calibration.load(where, model) == cal
    # path= wins over the model's file, for saving and for reading
    held, there = calibrate_and_save(model, data.X[::2], model_path=model_path,
                                     path=tmp_path / "c.json", quantile=0.9)
    assert there == tmp_path / "c.json" and held.quantile == 0.9 and held.n_windows == 95
    assert load_calibration(model, model_path=model_path, path=there) == held
    assert load_calibration(model, model_path=model_path) == cal
    with pytest.raises(ValueError, match="quantile=2"):
        calibrate_and_save(model, data.X, path=tmp_path / "d.json", quantile=2)
    assert not (tmp_path / "d.json").exists()
    with pytest.raises(ValueError, match="model_path=None and path=None"):
        calibrate_and_save(model, data.X)


def test_one_miss_keeps_the_gesture_with_stop_after_2(trained, held_out):
    left = held_out["gesture:left"]
    noise = np.random.default_rng(4).integers(0, 256, (59, 81), dtype=np.uint8)
    dec = Decider(trained["model"], calibration=trained["calibration"], k=3, n=5,
                  stop_after=2, deadman_s=10.0)
    got = [dec.decide(_x(f), i).gesture
           for i, f in enumerate([left[0], left[1], left[2], noise, left[3], noise, noise])]
    assert got == [None, None, "left", "left", "left", "left", None]
