"""The live rejection (issue 21): by the reconstruction error (the default) or the novelty
score, at an acceptance that means what it says on new windows of the known classes, a
margin calibrated per model, calibration files of version 2 (version 1 keeps its old rule;
others are refused with what to do)."""

import json

import numpy as np
import pytest

from vplnet import HandCameraClassifier, make_classifier
from vplnet.data import make_hand_camera_set
from vplnet.live import Calibration, Decider, calibrate, calibration_from_values


def _unknown(seed):
    rng = np.random.default_rng(seed)
    return np.vstack([rng.random((20, 4779)), np.zeros((1, 4779)), np.ones((1, 4779)),
                      np.full((1, 4779), 0.5)]).astype(np.float32)


@pytest.fixture(scope="module")
def liked(trained):
    """The same model calibrated to reject by the novelty score."""
    return calibrate(trained["model"], trained["data"].X, trained["data"].targets,
                     score="likelihood")


@pytest.mark.parametrize("score", ["error", "likelihood"])
def test_new_windows_of_known_classes_pass_and_unknown_ones_stop(trained, liked, seed, score):
    """Measured (paper-like 12/8/20 model of the synthetic set, seed 0): new sets of seeds
    1000-1002 accepted 98.9-100 % (acceptance=0.99); noise, black, white and mid-grey
    windows 0 of 23 by either score (by the novelty score, without the degrees-of-freedom
    correction of the cells' residual variance the mid-grey one passed)."""
    model = trained["model"]
    cal = trained["calibration"] if score == "error" else liked
    assert cal.method == score and cal.acceptance == 0.99
    dec = Decider(model, calibration=cal)
    new = make_hand_camera_set(130, 60, random_state=1000 + seed % 3)
    ok, _ = dec.judge(new.X)
    assert ok.mean() >= 0.97
    bad, why = dec.judge(_unknown(seed))
    assert not bad.any()
    word = "reconstruction error" if score == "error" else "novelty"
    assert all(r.startswith(f"unlike the training data: {word}") for r in why)


def _out_of_fold(model, data, value):
    """What calibrate measures: each window's value under the clone fitted on the other
    folds (the same folds)."""
    from sklearn.base import clone
    from sklearn.model_selection import KFold

    out = np.empty(len(data.X))
    for train, test in KFold(5, shuffle=True, random_state=0).split(data.X):
        m = clone(model).fit(data.X[train], data.targets[train])
        out[test] = value(m, data.X[test])
    return out


def test_acceptance_is_the_share_of_out_of_fold_windows_accepted(trained, liked):
    model, data = trained["model"], trained["data"]
    loose = calibrate(model, data.X, data.targets, acceptance=0.9)
    assert loose.method == "error"
    assert loose.error_threshold < trained["calibration"].error_threshold
    err = _out_of_fold(model, data, lambda m, X: m.reconstruction_error(X))
    assert np.mean(err <= loose.error_threshold) == pytest.approx(0.9, abs=0.01)
    assert trained["calibration"].error_threshold == pytest.approx(np.quantile(err, 0.99))
    loose = calibrate(model, data.X, data.targets, acceptance=0.9, score="likelihood")
    assert loose.novelty_threshold < liked.novelty_threshold
    nov = _out_of_fold(model, data, lambda m, X: m.novelty_score(X))
    assert np.mean(nov <= loose.novelty_threshold) == pytest.approx(0.9, abs=0.01)
    assert liked.novelty_threshold == pytest.approx(np.quantile(nov, 0.99))
    with pytest.raises(ValueError, match=r"score='magic' should be 'error' or 'likelihood'"):
        calibrate(model, data.X, data.targets, score="magic")


def test_an_unseen_gesture_is_rejected_by_the_recommended_model():
    """Trained without "left", the recommended model rejects every "left" window (22 of
    22 measured); the paper-like raw model accepted them all (synthetic hands differ
    little pixel by pixel: issue 21's unseen hand shapes)."""
    data = make_hand_camera_set(130, 60, random_state=0)
    keep = data.targets[:, 0] != "left"
    model = make_classifier("recommended", random_state=0).fit(data.X[keep],
                                                                 data.targets[keep])
    cal = calibrate(model, data.X[keep], data.targets[keep], cv=3)
    ok, _ = Decider(model, calibration=cal).judge(data.X[~keep])
    assert ok.mean() <= 0.1


def test_the_margin_is_calibrated_per_model():
    """The calibrated margin stops the most wrong out-of-fold answers for the right ones
    it gives up; a model whose out-of-fold answers are all right rejects by margin nothing."""
    m = np.r_[np.full(50, 0.9), [0.01, 0.02, 0.03, 0.05, 0.3, 0.4]]
    ok = np.r_[np.ones(50, bool), [False, False, True, False, True, True]]
    d = np.ones(len(m))
    model = type("M", (), {"reference_vectors_": np.zeros((1, 1))})()
    cal = calibration_from_values(model, d, d, margins=m, correct=ok, margin_rejection=0.05,
                                  score="error")
    # below 0.02 or 0.3: 2 more wrong than right (0.3, 0.4 are right); of the two the
    # larger, halfway between 0.05 and 0.3 (1 right given up: <= 5 % of the 53)
    assert cal.margin_threshold == pytest.approx(0.175)
    none = calibration_from_values(model, d, d, novelty=d, margins=m,
                                   correct=np.ones(len(m), bool))
    assert none.margin_threshold == 0.0
    tight = calibration_from_values(model, d, d, novelty=d, margins=m, correct=ok,
                                    margin_rejection=0.0)
    assert tight.margin_threshold == 0.0


def test_the_decider_takes_the_calibrated_margin_unless_given(trained):
    model, cal = trained["model"], trained["calibration"]
    assert cal.margin_threshold is not None
    assert Decider(model, calibration=cal).margin_threshold == cal.margin_threshold
    assert Decider(model, calibration=cal, margin_threshold=0.3).margin_threshold == 0.3
    assert Decider(model, calibration=None).margin_threshold == 0.2
    with pytest.raises(ValueError, match="margin_threshold=-1"):
        Decider(model, margin_threshold=-1)


@pytest.mark.parametrize("score", ["error", "likelihood"])
def test_judge_is_what_decide_decides_and_leaves_the_history(trained, liked, score):
    model, data = trained["model"], trained["data"]
    cal = trained["calibration"] if score == "error" else liked
    X = np.vstack([data.X[:8], _unknown(1)[:4]]).astype(np.float32)
    dec = Decider(model, calibration=cal)
    ok, reasons = dec.judge(X)
    assert dec.active is None and len(dec._votes) == 0
    assert ok[:8].all() and not ok[8:].any()
    for i, x in enumerate(X):
        d = dec.decide(x, i)
        assert d.recognised == ok[i] and d.reason == reasons[i]
        if score == "likelihood":  # measured only where it decides
            assert d.novelty == pytest.approx(model.novelty_score(x[None])[0], rel=1e-5)
        else:
            assert np.isnan(d.novelty)


def test_a_version_1_file_keeps_its_old_rule(tmp_path, trained):
    model, cal = trained["model"], trained["calibration"]
    v1 = {"format": "vplnet-live-calibration", "version": 1,
          "distance_threshold": cal.distance_threshold, "error_threshold": cal.error_threshold,
          "quantile": 0.99, "slack": 1.25, "n_windows": cal.n_windows,
          "model_key": cal.model_key}
    path = tmp_path / "hands.live.json"
    path.write_text(json.dumps(v1))
    old = Calibration.load(path, model)
    assert old.method == "distance-error" and old.novelty_threshold is None
    dec = Decider(model, calibration=old)
    assert dec.margin_threshold == 0.2  # the constant of version 1
    d = dec.decide(_unknown(0)[0], 0)
    assert not d.recognised and d.reason.startswith("far from the training data: distance")
    assert np.isnan(d.novelty)
    # written again, it is a version-2 file of the same rule
    old.save(tmp_path / "again.json")
    again = json.loads((tmp_path / "again.json").read_text())
    assert again["version"] == 2 and again["method"] == "distance-error"
    assert Calibration.load(tmp_path / "again.json", model) == old


def test_other_versions_and_bad_fields_are_refused_with_what_to_do(tmp_path, trained,
                                                                   liked):
    for cal, method in ((trained["calibration"], "error"), (liked, "likelihood")):
        path = tmp_path / f"{method}.live.json"
        cal.save(path)
        good = json.loads(path.read_text())
        assert good["version"] == 2 and good["method"] == method
        assert Calibration.load(path, trained["model"]) == cal
    path = tmp_path / "c.live.json"
    good = json.loads((tmp_path / "likelihood.live.json").read_text())
    for change, match in [
        ({"version": 3}, (r"c\.live\.json: version 3 is not supported \(expected 1 or 2\); "
                          r"recalibrate: vplnet live MODEL --calibrate SET")),
        ({"version": True}, r"version True is not supported"),
        ({"novelty_threshold": None}, r"novelty_threshold=None should be a finite number"),
        ({"novelty_threshold": float("inf")}, r"novelty_threshold=inf should be"),
        ({"acceptance": 1.5}, r"acceptance=1.5 should be a number in \[0, 1\]"),
        ({"method": "error", "acceptance": None}, r"acceptance=None should be a number"),
        ({"margin_threshold": -0.1}, r"margin_threshold=-0.1 should be a number >= 0"),
        ({"method": "magic"}, (r"method='magic' should be 'error', 'likelihood' or "
                               r"'distance-error'")),
    ]:
        path.write_text(json.dumps({**good, **change}))
        with pytest.raises(ValueError, match=match):
            Calibration.load(path)


def test_a_model_without_the_cells_variances_says_what_to_do(trained):
    data = trained["data"]
    model = HandCameraClassifier(6, 4, 5, random_state=0).fit(data.X, data.targets)
    cal = calibrate(model, data.X, data.targets, cv=3, score="likelihood")
    del model.cell_variances_  # as read from a model file of a vplnet before them
    model.__dict__.pop("_ppca", None)
    with pytest.raises(ValueError, match=r"no cell_variances_.*vplnet train SET"):
        Decider(model, calibration=cal)
    with pytest.raises(ValueError, match=r"no cell_variances_"):
        calibrate(model, data.X, data.targets, score="likelihood")
    # the default rule, by the reconstruction error, needs no variances
    by_error = calibrate(model, data.X[:60], data.targets[:60], cv=3)
    assert Decider(model, calibration=by_error).decide(data.X[0], 0).reason == ""
    # the old rule still works for it
    old = calibration_from_values(model, np.ones(10), np.ones(10))
    assert Decider(model, calibration=old).decide(data.X[0], 0).reason != ""


def test_bad_acceptance_is_named(trained):
    model, data = trained["model"], trained["data"]
    with pytest.raises(ValueError, match=r"acceptance=0 should be in \(0, 1\]"):
        calibrate(model, data.X, data.targets, acceptance=0)
    with pytest.raises(ValueError, match=r"margin_rejection=1 should be in \[0, 1\)"):
        calibrate(model, data.X, data.targets, margin_rejection=1)
