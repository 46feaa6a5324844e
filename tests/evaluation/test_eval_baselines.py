"""Baselines as estimators of the target table, and a real-data check on COIL-20."""

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.neighbors import KNeighborsClassifier
from sklearn.tree import DecisionTreeClassifier

from vplnet.data import make_hand_camera_set
from vplnet.evaluation import (
    TableClassifier,
    baselines,
    cross_validate_predict,
    scene_labels,
    task_report,
)
from vplnet.nets._tasks import parse_targets


@pytest.fixture(scope="module")
def hand():
    s = make_hand_camera_set(36, 30, random_state=0)
    return s.X, s.targets


@pytest.mark.parametrize("name", list(baselines()))
def test_each_baseline_predicts_a_valid_table(hand, name):
    X, Y = hand
    est = baselines(random_state=0)[name]
    P = clone(est).fit(X, Y).predict(X)
    assert P.shape == (len(Y), 3)
    g, o, s = parse_targets(P)  # a valid table: one of gesture / object per row
    assert set(g[g != ""]) <= set(Y[:, 0]) and set(o[o != ""]) <= set(Y[:, 1])
    assert (s[o != ""] != "").all() and (s[o == ""] == "").all()
    Pcv = cross_validate_predict(est, X, Y, protocol="stratified", n_splits=2, random_state=0)
    assert Pcv.shape == (len(Y), 3)
    parse_targets(Pcv)


def test_raw_1nn_is_perfect_on_its_training_data(hand):
    X, Y = hand
    P = baselines()["raw-pixel 1-NN"].fit(X, Y).predict(X)
    r = task_report(Y, P)
    assert r.scene == 1.0 and r.stability == 1.0
    np.testing.assert_array_equal(P, Y)


def test_table_classifier_clone_and_params(hand):
    X, Y = hand
    est = TableClassifier(KNeighborsClassifier(3), stability_estimator=DecisionTreeClassifier())
    params = est.get_params()
    assert params["scene_estimator__n_neighbors"] == 3
    assert isinstance(params["stability_estimator"], DecisionTreeClassifier)
    c = clone(est.set_params(scene_estimator__n_neighbors=1))
    assert c.get_params()["scene_estimator__n_neighbors"] == 1 and c is not est
    c.fit(X, Y)
    assert not hasattr(est, "scene_estimator_")
    assert isinstance(c.stability_estimator_, DecisionTreeClassifier)
    assert c.score(X, Y) == 1.0
    assert sorted(c.classes_) == sorted(set(scene_labels(Y)))


def test_table_classifier_without_stability_and_with_one():
    X = np.array([[0.0], [0.1], [1.0], [1.1]])
    knn = KNeighborsClassifier(1)
    Y = [["left", "", ""], ["left", "", ""], ["", "cube", ""], ["", "bolt", ""]]
    assert TableClassifier(knn).fit(X, Y).predict(X).tolist() == Y
    Y1 = [["left", "", ""], ["left", "", ""], ["", "cube", "stable"], ["", "bolt", "stable"]]
    est = TableClassifier(knn).fit(X, Y1)
    assert est.stability_estimator_ is None and est.predict(X).tolist() == Y1


@pytest.mark.slow
def test_coil20_view_split_raw_1nn(coil20):
    """Train on every 4th pose (0, 4, ..., 68: 360 views), test the other 1080."""
    n = len(coil20["X"])
    Y = np.column_stack([np.full(n, ""), coil20["object"].astype(str), np.full(n, "")])
    P, idx = cross_validate_predict(baselines()["raw-pixel 1-NN"], coil20["X"], Y,
                                    protocol="view", poses=coil20["pose"], every=4)
    assert len(idx) == 1080
    r = task_report(Y[idx], P)
    # measured: 1068 / 1080 = 0.98889 (COIL-20 32x32, raw-pixel 1-NN, every 4th pose)
    assert r.scene >= 0.98
    assert r.n_objects == 1080 and r.gesture_as_object == r.object_as_gesture == 0


# 11 classes in 21 training windows: sklearn warns that y might be a regression target.
@pytest.mark.filterwarnings("ignore:The number of unique classes:UserWarning")
def test_baselines_run_in_the_paper_table():
    from vplnet.evaluation import format_table, paper_table

    s = make_hand_camera_set(12, 10, random_state=0)
    rows = paper_table(s.X, s.targets, estimators=baselines(random_state=0).items())
    assert [r.label for r in rows] == list(baselines())
    assert all(0.0 <= r.scene <= 1.0 and r.n_gestures == 12 for r in rows)
    text = format_table(rows)
    assert "raw-pixel 1-NN" in text and "N_VQ=1" in text
