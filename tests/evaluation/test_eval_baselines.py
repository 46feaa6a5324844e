"""Baselines as estimators of the target table, and a real-data check on COIL-20."""

import pickle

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


# --- what scikit-learn's numeric checks cannot compare on string tables (they are
# xfailed for TableClassifier in tests/test_sklearn_compat.py) --------------------------

def _table_classifiers(seed):
    b = baselines(random_state=seed)
    return {
        "raw-pixel 1-NN": b["raw-pixel 1-NN"],
        "PCA-50 + RBF-SVM": b["PCA-50 + RBF-SVM"],
        "1-NN + tree": TableClassifier(KNeighborsClassifier(1),
                                       DecisionTreeClassifier(random_state=seed)),
    }


@pytest.fixture(scope="module")
def small_hand():
    train = make_hand_camera_set(36, 30, window=(40, 30), random_state=0)
    return train.X, train.targets


@pytest.mark.parametrize("name", ["raw-pixel 1-NN", "PCA-50 + RBF-SVM", "1-NN + tree"])
def test_table_classifier_string_table_invariances(small_hand, seed, name):
    X, Y = small_hand
    # new windows of the same scenes, so the predictions hold errors (not a copy of Y)
    Xt = make_hand_camera_set(24, 15, window=(40, 30), random_state=seed + 1).X
    clf = _table_classifiers(seed)[name].fit(X, Y)
    full = clf.predict(Xt)
    parse_targets(full)
    # many distinct rows, so the comparisons below are real; measured over 10 seeds:
    # 15-20 (1-NN), 13-17 (PCA + SVM), 15-19 (1-NN + tree) of the 39 rows
    assert len({tuple(row) for row in full}) >= 8
    # pickle round trip
    assert pickle.loads(pickle.dumps(clf)).predict(Xt).tolist() == full.tolist()
    # sample order invariance
    order = np.random.default_rng(seed).permutation(len(Xt))
    assert clf.predict(Xt[order]).tolist() == full[order].tolist()
    # subset invariance: a batch of 5 windows, and each window alone
    assert clf.predict(Xt[:5]).tolist() == full[:5].tolist()
    assert [clf.predict(Xt[i:i + 1])[0].tolist() for i in range(0, len(Xt), 7)] \
        == full[::7].tolist()
    # idempotent fit: refitting the same object (after a fit on other data) gives the same
    other = make_hand_camera_set(12, 15, window=(40, 30), random_state=seed + 2)
    clf.fit(other.X, other.targets)
    assert clf.fit(X, Y).predict(Xt).tolist() == full.tolist()
    fresh = _table_classifiers(seed)[name].fit(X, Y)
    assert fresh.predict(Xt).tolist() == full.tolist()


def test_table_classifier_bad_input_is_named(small_hand):
    from sklearn.exceptions import NotFittedError
    from sklearn.utils._param_validation import InvalidParameterError

    X, Y = small_hand
    with pytest.raises(InvalidParameterError, match="'scene_estimator' parameter.*'knn'"):
        TableClassifier("knn").fit(X, Y)
    with pytest.raises(InvalidParameterError, match="'stability_estimator' parameter"):
        TableClassifier(KNeighborsClassifier(1), stability_estimator=3).fit(X, Y)
    with pytest.raises(NotFittedError, match="TableClassifier"):
        TableClassifier(KNeighborsClassifier(1)).predict(X)
    with pytest.raises(ValueError, match=r"\[66, 65\]"):
        TableClassifier(KNeighborsClassifier(1)).fit(X, Y[:-1])
    clf = TableClassifier(KNeighborsClassifier(1)).fit(X, Y)
    with pytest.raises(ValueError, match=f"X has 10 features.*expecting {X.shape[1]}"):
        clf.predict(X[:, :10])
    with pytest.raises(ValueError, match="row 0 carries both a gesture"):
        clf.fit(X[:1], [["left", "cube", ""]])
    # 30 object windows: a 40-component PCA cannot be fitted on them, and 31
    # neighbours cannot be asked of them; the messages say which classifier and why
    from sklearn.decomposition import PCA
    from sklearn.pipeline import make_pipeline

    with pytest.raises(ValueError, match=r"stability_estimator could not be fitted on the "
                                         r"30 object windows.*n_components=40"):
        TableClassifier(KNeighborsClassifier(1),
                        make_pipeline(PCA(40), KNeighborsClassifier(1))).fit(X, Y)
    with pytest.raises(ValueError, match=r"scene_estimator \(used for the stability\) could "
                                         r"not be fitted on the 30"):
        TableClassifier(make_pipeline(PCA(40), KNeighborsClassifier(1))).fit(X, Y)
    clf = TableClassifier(KNeighborsClassifier(1), KNeighborsClassifier(31)).fit(X, Y)
    with pytest.raises(ValueError, match=r"stability classifier could not predict the 30 "
                                         r"windows recognised as objects.*n_neighbors = 31"):
        clf.predict(X)
