"""The fold runner: leave-one-out of some rows only, the protocols' errors by parameter, and
the one result row and its reader of plain CSV files."""

import math

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.neighbors import KNeighborsClassifier

from vplnet.evaluation import (
    ProtocolError,
    ResultRow,
    SweepResult,
    TableClassifier,
    cross_validate_predict,
    make_splitter,
)


def _data(seed, n_per=5):
    rng = np.random.default_rng(seed)
    rows = [["left", "", ""], ["right", "", ""], ["", "cube", "stable"], ["", "bolt", "unstable"]]
    Y = np.array(rows * n_per, dtype=object)
    X = rng.normal(size=(len(Y), 3)) + np.tile(np.eye(4, 3) * 2, (n_per, 1))
    return X, Y


def test_loo_of_some_rows_equals_the_full_loo_there_and_a_plain_loop(seed):
    X, Y = _data(seed)
    est = TableClassifier(KNeighborsClassifier(3))
    rows = np.flatnonzero(Y[:, 1] != "")[::-1]  # the object windows, in any order
    got = cross_validate_predict(est, X, Y, protocol="loo", test_rows=rows, n_jobs=2)
    full = cross_validate_predict(est, X, Y, protocol="loo")
    np.testing.assert_array_equal(got, full[rows])
    for k, i in enumerate(rows):  # the gold loop: fit on all but window i
        keep = np.arange(len(X)) != i
        model = clone(est).fit(X[keep], Y[keep])
        assert got[k].tolist() == model.predict(X[i:i + 1])[0].tolist()
    assert cross_validate_predict(est, X, Y, protocol="loo", test_rows=[]).shape == (0, 3)


def test_test_rows_are_checked():
    X, Y = _data(0)
    est = TableClassifier(KNeighborsClassifier(1))
    with pytest.raises(ValueError, match="test_rows applies to protocol='loo' only"):
        cross_validate_predict(est, X, Y, protocol="stratified", n_splits=2, test_rows=[0])
    with pytest.raises(ValueError, match=r"test_rows holds rows outside 0\.\.19"):
        cross_validate_predict(est, X, Y, test_rows=[3, 20])
    with pytest.raises(ValueError, match="test_rows should be a 1-D array of row indices"):
        cross_validate_predict(est, X, Y, test_rows=[[1]])


@pytest.mark.parametrize("kw, parameter, minimum", [
    ({"protocol": "kfold"}, "protocol", None),
    ({"protocol": "stratified", "n_splits": 1}, "n_splits", 2),
    ({"protocol": "group", "n_splits": 2}, "groups", None),
    ({"protocol": "view", "every": 1}, "every", 2),
    ({"protocol": "view"}, "poses", None),
])
def test_protocol_errors_name_the_parameter(kw, parameter, minimum):
    with pytest.raises(ProtocolError) as info:
        make_splitter(**kw)
    assert isinstance(info.value, ValueError)
    assert (info.value.parameter, info.value.minimum) == (parameter, minimum)


def test_result_row_config_and_errors():
    Y = np.array([["left", "", ""], ["up", "", ""], ["", "cube", "stable"]], dtype=object)
    P = np.array([["left", "", ""], ["left", "", ""], ["", "nut", "stable"]], dtype=object)
    row = ResultRow.from_predictions("VPL", Y, P, n_vq=12, n_pca=8, n_llm=20)
    assert row.config == "N_VQ=12 N_PCA=8 N_LLM=20" and row.model == "VPL"
    assert (row.gesture_errors, row.object_errors) == (1, 1) == \
        (row.scores.gesture_errors, row.scores.object_errors)
    assert row.n_windows == 3 and row.scores.scene == row.scene
    assert ResultRow.from_predictions("1-NN", Y, P, model="baseline").config == ""
    back = ResultRow(**{k: getattr(row, k) for k in (
        "label", "model", "n_vq", "n_pca", "n_llm", "params", "scene", "stability", "gesture",
        "object", "n_windows", "n_gestures", "n_objects", "n_stability")})
    assert back == row  # scores, seconds and paper are not compared


def test_plain_csv_of_rates_is_read_only_when_asked(tmp_path):
    p = tmp_path / "plain.csv"
    p.write_text("model,n_vq,n_pca,n_llm,scene,stability,note\n"
                 "VPL,2,8,20,0.75,0.5,x\nraw-pixel 1-NN,,,,0.8,\n")
    with pytest.raises(ValueError, match=r"plain\.csv is not a vplnet sweep results file"):
        SweepResult.from_file(p)
    r = SweepResult.from_file(p, plain=True)
    assert r.meta == {"plain": True}
    assert [(row.label, row.model, row.n_vq, row.scene) for row in r.rows] == [
        ("VPL", "VPL", 2, 0.75), ("raw-pixel 1-NN", "raw-pixel 1-NN", None, 0.8)]
    assert math.isnan(r.rows[1].stability) and r.vpl_rows == r.rows[:1]
    p.write_text("model,n_vq,n_pca,n_llm,scene,stability\nVPL,x,8,20,0.75,0.5\n")
    with pytest.raises(ValueError, match="line 2, column n_vq: 'x' is not an integer"):
        SweepResult.from_file(p, plain=True)
