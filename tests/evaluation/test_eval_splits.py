"""Protocols on scikit-learn's splitters."""

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.model_selection import LeaveOneOut, PredefinedSplit
from sklearn.neighbors import KNeighborsClassifier

from vplnet.evaluation import (
    SceneStratifiedKFold,
    TableClassifier,
    cross_validate_predict,
    leave_one_out_predict,
    make_splitter,
    scene_labels,
)


def _data(seed, n_per=6):
    rng = np.random.default_rng(seed)
    rows = [["left", "", ""], ["right", "", ""], ["", "cube", "stable"], ["", "bolt", "unstable"]]
    Y = np.array(rows * n_per, dtype=object)
    X = rng.normal(size=(len(Y), 3)) + np.tile(np.eye(4, 3) * 4, (n_per, 1))
    return X, Y


def test_loo_equals_leave_one_out_predict(seed):
    X, Y = _data(seed)
    assert isinstance(make_splitter("loo"), LeaveOneOut)
    est = TableClassifier(KNeighborsClassifier(1))
    got = cross_validate_predict(est, X, Y, protocol="loo")
    np.testing.assert_array_equal(got, leave_one_out_predict(est, X, Y))
    assert got.shape == (len(Y), 3)


def test_stratified_folds_are_balanced_on_the_scene(seed):
    X, Y = _data(seed, n_per=6)
    cv = make_splitter("stratified", n_splits=3, random_state=seed)
    assert isinstance(cv, SceneStratifiedKFold)
    scene = scene_labels(Y)
    tested = np.concatenate([te for _, te in cv.split(X, Y)])
    assert sorted(tested.tolist()) == list(range(len(Y)))
    for _, te in cv.split(X, Y):
        _, counts = np.unique(scene[te], return_counts=True)
        assert counts.tolist() == [2, 2, 2, 2]
    P = cross_validate_predict(TableClassifier(KNeighborsClassifier(1)), X, Y,
                               protocol="stratified", n_splits=3, random_state=seed)
    assert P.shape == (len(Y), 3)


def test_stratified_too_few_per_class():
    X, Y = _data(0, n_per=2)
    with pytest.raises(ValueError, match="n_splits=3 needs at least 3 windows per scene class"):
        cross_validate_predict(TableClassifier(KNeighborsClassifier(1)), X, Y,
                               protocol="stratified", n_splits=3)


def test_group_holds_out_whole_groups(seed):
    X, Y = _data(seed)
    groups = np.repeat(np.arange(6), 4)
    cv = make_splitter("group", n_splits=3, groups=groups)
    for tr, te in cv:
        assert not set(groups[tr]) & set(groups[te])
    P = cross_validate_predict(TableClassifier(KNeighborsClassifier(1)), X, Y,
                               protocol="group", n_splits=3, groups=groups)
    assert P.shape == (len(Y), 3)
    with pytest.raises(ValueError, match="needs groups="):
        make_splitter("group")
    with pytest.raises(ValueError, match="at least 4 distinct groups, got 2"):
        make_splitter("group", n_splits=4, groups=[0, 0, 1, 1])


def test_view_split_trains_on_every_kth_pose(seed):
    X, Y = _data(seed)
    poses = np.arange(len(Y)) % 8
    cv = make_splitter("view", poses=poses, every=4)
    assert isinstance(cv, PredefinedSplit)
    (tr, te), = cv.split()
    assert set(poses[tr]) == {0, 4} and set(poses[te]) == {1, 2, 3, 5, 6, 7}
    est = TableClassifier(KNeighborsClassifier(1))
    P, idx = cross_validate_predict(est, X, Y, protocol="view", poses=poses, every=4)
    np.testing.assert_array_equal(idx, te)
    np.testing.assert_array_equal(P, clone(est).fit(X[tr], Y[tr]).predict(X[te]))
    with pytest.raises(ValueError, match="needs poses="):
        make_splitter("view")
    with pytest.raises(ValueError, match="test part would be empty"):
        make_splitter("view", poses=[0, 4, 8], every=4)
    with pytest.raises(ValueError, match="every=1 should be an int >= 2"):
        make_splitter("view", poses=poses, every=1)


def test_bad_protocol_and_lengths():
    X, Y = _data(0)
    with pytest.raises(ValueError, match="protocol='kfold' is unknown"):
        make_splitter("kfold")
    with pytest.raises(ValueError, match="X has 23 rows but Y has 24"):
        cross_validate_predict(TableClassifier(KNeighborsClassifier(1)), X[:-1], Y)
    with pytest.raises(ValueError, match="poses has 3 entries"):
        cross_validate_predict(TableClassifier(KNeighborsClassifier(1)), X, Y,
                               protocol="view", poses=[0, 1, 2])
