"""Leave-one-out and the paper's table, against hand-made cases."""

import math

import numpy as np
import pytest
from sklearn.base import BaseEstimator
from sklearn.neighbors import KNeighborsClassifier

from vplnet.evaluation import (
    PAPER_RESULTS,
    ResultRow,
    format_table,
    leave_one_out_predict,
    paper_table,
)


class _NearestWindow(BaseEstimator):
    """1-NN on whole target rows: a tiny multi-output stand-in for HandCameraClassifier."""

    def fit(self, X, Y):
        self.X_, self.Y_ = np.asarray(X, float), np.asarray(Y, dtype=object)
        return self

    def predict(self, X):
        d = ((np.asarray(X, float)[:, None, :] - self.X_[None]) ** 2).sum(-1)
        return self.Y_[d.argmin(axis=1)]


def test_leave_one_out_matches_a_plain_loop(seed):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(20, 3))
    y = np.where(X[:, 0] + 0.5 * rng.normal(size=20) > 0, "a", "b")
    got = leave_one_out_predict(KNeighborsClassifier(3), X, y)
    expected = []
    for i in range(20):  # the gold loop: fit on all but window i, predict window i
        model = KNeighborsClassifier(3).fit(np.delete(X, i, axis=0), np.delete(y, i))
        expected.append(model.predict(X[i:i + 1])[0])
    assert got.tolist() == expected


def test_leave_one_out_keeps_the_three_column_layout():
    X = np.array([[0.0], [0.1], [5.0], [5.1], [9.0], [9.2]])
    Y = np.array([["left", "", ""], ["left", "", ""], ["", "cube", "stable"],
                  ["", "cube", "unstable"], ["", "nut", "stable"], ["", "nut", "stable"]],
                 dtype=object)
    P = leave_one_out_predict(_NearestWindow(), X, Y, n_jobs=1)
    assert P.shape == (6, 3)
    # each window is predicted by its neighbour, never by itself
    assert P[2].tolist() == ["", "cube", "unstable"] and P[3].tolist() == ["", "cube", "stable"]


def test_leave_one_out_runs_each_fold_with_one_blas_thread():
    class _Probe(BaseEstimator):
        def fit(self, X, y):
            from threadpoolctl import threadpool_info

            self.threads_ = [i["num_threads"] for i in threadpool_info()
                             if i["user_api"] == "blas"]
            return self

        def predict(self, X):
            return np.array([max(self.threads_, default=1)] * len(X))

    from threadpoolctl import threadpool_limits

    X, y = np.arange(4.0)[:, None], np.arange(4)
    with threadpool_limits(limits=2, user_api="blas"):  # the tests' own limit is 1 (conftest)
        assert leave_one_out_predict(_Probe(), X, y).tolist() == [1, 1, 1, 1]
    with pytest.raises(ValueError, match="blas_threads=0 should be a positive int or None"):
        leave_one_out_predict(_Probe(), X, y, blas_threads=0)


def test_leave_one_out_rejects_mismatched_rows():
    with pytest.raises(ValueError, match="X has 3 rows but Y has 2"):
        leave_one_out_predict(KNeighborsClassifier(1), [[0], [1], [2]], ["a", "b"])
    with pytest.raises(ValueError, match="n_samples=1"):
        leave_one_out_predict(KNeighborsClassifier(1), [[0]], ["a"])


def _targets(rows):
    return np.array([r.split(",") for r in rows], dtype=object)


def test_result_row_scores_like_the_paper():
    Y = _targets(["left,,", "up,,", "down,,", ",cube,stable", ",nut,unstable", ",bar,semi-stable"])
    P = _targets([
        "left,,",                  # right
        "down,,",                  # a gesture error
        "down,,",                  # right
        ",cube,unstable",          # object right, stability wrong
        ",bolt,unstable",          # object wrong, stability right (still evaluated)
        "come,,",                  # an object window seen as a gesture: no stability
    ])
    row = ResultRow.from_predictions("x", Y, P, n_vq=3)
    assert row.scene == pytest.approx(3 / 6)
    assert row.gesture == pytest.approx(2 / 3) and row.object == pytest.approx(1 / 3)
    assert (row.gesture_errors, row.object_errors) == (1, 2)
    assert row.n_stability == 2 and row.stability == pytest.approx(1 / 2)
    assert (row.n_gestures, row.n_objects) == (3, 3)


def test_result_row_without_object_windows_has_no_stability():
    Y = _targets(["left,,", "up,,"])
    row = ResultRow.from_predictions("gestures only", Y, Y)
    assert row.scene == 1.0 and math.isnan(row.stability) and math.isnan(row.object)


def test_result_row_checks_the_layout():
    with pytest.raises(ValueError, match=r"y_true has shape \(2,\); expected \(n_samples, 3\)"):
        ResultRow.from_predictions("x", np.array(["a", "b"], dtype=object),
                                   np.array(["a", "b"], dtype=object))


def test_paper_table_and_format_table():
    X = np.array([[0.0], [0.1], [0.2], [5.0], [5.1], [5.2]])
    Y = _targets(["left,,", "left,,", "left,,", ",cube,stable", ",cube,stable", ",cube,stable"])
    calls = []
    estimators = [(PAPER_RESULTS[0], _NearestWindow()), ("1-NN", _NearestWindow())]
    rows = paper_table(X, Y, estimators=estimators,
                       callback=lambda label, n: calls.append((label, n)))
    assert calls == [("VPL", 6), ("1-NN", 6)]
    assert all(isinstance(r, ResultRow) for r in rows)
    assert rows[0].scene == 1.0 and rows[0].stability == 1.0 and rows[0].seconds >= 0
    assert rows[0].paper is PAPER_RESULTS[0] and rows[1].paper is None
    text = format_table(rows)
    lines = text.splitlines()
    assert lines[0].split()[:2] == ["classifier", "gesture+object"]
    assert "100.0 %" in lines[2] and "91 %" in lines[2] and "84 %" in lines[2]
    assert lines[3].startswith("1-NN") and "91 %" not in lines[3]


def test_paper_results_are_the_papers():
    vpl, pca = PAPER_RESULTS
    assert vpl.params == {"n_vq": 12, "n_pca": 8, "n_llm": 20}
    assert (vpl.scene, vpl.stability) == (0.91, 0.84)
    assert (pca.params["n_vq"], pca.scene, pca.stability) == (1, 0.86, 0.78)
