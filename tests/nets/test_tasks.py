"""HandCameraClassifier: the paper's channel layout, the conditional decision, the two figures."""

import pickle

import numpy as np
import pytest

from vplnet import HandCameraClassifier, parse_targets, scene_accuracy, stability_accuracy

# 2 gestures, 2 objects, 3 stability classes
TABLE = [
    ["left", "", ""],
    ["right", "", ""],
    ["", "cube", "stable"],
    ["", "cube", "unstable"],
    ["", "bolt", "semi-stable"],
    ["", "bolt", "stable"],
]


def scene_data(seed, per_row=8):
    """Windows that cluster by table row, so a small VPL learns the table."""
    rng = np.random.default_rng(seed)
    centres = rng.normal(0, 4, (len(TABLE), 30))
    X = np.vstack([c + rng.normal(0, 0.3, (per_row, 30)) for c in centres])
    Y = np.array([row for row in TABLE for _ in range(per_row)], dtype=object)
    return X, Y


class FixedChannels(HandCameraClassifier):
    """A fitted layout with channel outputs given by hand."""

    def __init__(self, channels=None):
        super().__init__()
        self.channels = channels

    def channel_outputs(self, X):
        return np.asarray(self.channels, dtype=float)


def fitted_layout():
    clf = FixedChannels()
    clf.gesture_classes_ = np.array(["left", "right"], dtype=object)
    clf.object_classes_ = np.array(["bolt", "cube"], dtype=object)
    clf.stability_classes_ = np.array(["stable", "semi-stable", "unstable"], dtype=object)
    clf.channel_names_ = np.array(
        ["gesture:left", "gesture:right", "object:bolt", "object:cube",
         "stability:stable", "stability:semi-stable", "stability:unstable"], dtype=object)
    return clf


def test_channel_layout_and_one_hot_targets(seed):
    X, Y = scene_data(seed)
    captured = {}

    class Capture(HandCameraClassifier):
        def _fit_vpl(self, X, Y):
            captured["Y"] = Y

    Capture().fit(X, Y)
    clf = HandCameraClassifier(n_vq=6, n_pca=2, n_llm=2, random_state=seed).fit(X, Y)
    assert clf.channel_names_.tolist() == [
        "gesture:left", "gesture:right", "object:bolt", "object:cube",
        "stability:stable", "stability:semi-stable", "stability:unstable"]
    # stability channels are shared by all objects: 2 + 2 + 3, not 2 + 2 * 3
    assert clf.channel_outputs(X).shape == (len(X), 7)
    T = captured["Y"]
    rows = np.arange(0, len(X), 8)  # first window of each table row
    np.testing.assert_array_equal(T[rows], [
        [1, 0, 0, 0, 0, 0, 0],
        [0, 1, 0, 0, 0, 0, 0],
        [0, 0, 0, 1, 1, 0, 0],
        [0, 0, 0, 1, 0, 0, 1],
        [0, 0, 1, 0, 0, 1, 0],
        [0, 0, 1, 0, 1, 0, 0],
    ])


def test_conditional_stability_decision_by_hand():
    clf = fitted_layout()
    clf.channels = [
        # left right bolt cube | stable semi unstable
        [0.9, 0.1, 0.2, 0.0, 0.8, 0.1, 0.1],  # gesture left: stability not evaluated
        [0.1, 0.2, 0.7, 0.3, 0.1, 0.2, 0.6],  # object bolt, unstable
        [0.3, 0.1, 0.1, 0.6, 0.2, 0.5, 0.4],  # object cube, semi-stable
        [0.2, 0.5, 0.4, 0.1, 0.1, 0.1, 0.9],  # gesture right (margin 0.1)
    ]
    r = clf.recognise(np.zeros((4, 1)))
    assert r.kind.tolist() == ["gesture", "object", "object", "gesture"]
    assert r.label.tolist() == ["left", "bolt", "cube", "right"]
    assert r.stability.tolist() == ["", "unstable", "semi-stable", ""]
    np.testing.assert_allclose(r.margin, [0.7, 0.4, 0.3, 0.1])
    assert r[1].channels["stability:unstable"] == 0.6
    assert clf.predict(np.zeros((4, 1))).tolist() == [
        ["left", "", ""], ["", "bolt", "unstable"], ["", "cube", "semi-stable"], ["right", "", ""]]


def test_the_two_figures_by_hand():
    y_true = [["left", "", ""], ["right", "", ""], ["up", "", ""],
              ["", "cube", "stable"], ["", "cube", "unstable"], ["", "bolt", "stable"],
              ["", "bolt", "semi-stable"]]
    y_pred = [["left", "", ""], ["left", "", ""],  # right -> left: scene error
              ["", "cube", "stable"],              # gesture seen as object: scene error
              ["", "cube", "stable"],              # right, stability right
              ["", "bolt", "stable"],              # wrong object, object detected: stability wrong
              ["up", "", ""],                      # object seen as gesture: not evaluated
              ["", "bolt", "semi-stable"]]         # right, stability right
    assert scene_accuracy(y_true, y_pred) == pytest.approx(3 / 7)
    # stability over the 3 true-object windows recognised as an object: 2 of 3
    assert stability_accuracy(y_true, y_pred) == pytest.approx(2 / 3)
    assert np.isnan(stability_accuracy([["left", "", ""]], [["left", "", ""]]))


def test_learns_the_table_and_scores(seed):
    X, Y = scene_data(seed)
    clf = HandCameraClassifier(n_vq=6, n_pca=2, n_llm=2, random_state=seed).fit(X, Y)
    Xt, Yt = scene_data(seed)  # same centres, same noise level
    assert clf.score(Xt, Yt) == 1.0
    assert clf.stability_score(Xt, Yt) == 1.0
    assert clf.predict(Xt).tolist() == Yt.tolist()


def test_string_table_invariances(seed):
    # what scikit-learn's numeric checks cannot compare (see test_sklearn_compat.py)
    X, Y = scene_data(seed)
    clf = HandCameraClassifier(n_vq=6, n_pca=2, n_llm=3, random_state=seed).fit(X, Y)
    full = clf.predict(X)
    assert pickle.loads(pickle.dumps(clf)).predict(X).tolist() == full.tolist()
    order = np.random.default_rng(seed).permutation(len(X))
    assert clf.predict(X[order]).tolist() == full[order].tolist()
    assert clf.predict(X[:5]).tolist() == full[:5].tolist()
    again = HandCameraClassifier(n_vq=6, n_pca=2, n_llm=3, random_state=seed).fit(X, Y)
    assert again.predict(X).tolist() == full.tolist()


def test_table_forms():
    cols = {"gesture": ["left", None, ""], "object": ["", "cube", "bolt"],
            "stability": [float("nan"), "stable", "unstable"]}
    g, o, s = parse_targets(cols)
    assert g.tolist() == ["left", "", ""]
    assert o.tolist() == ["", "cube", "bolt"]
    assert s.tolist() == ["", "stable", "unstable"]
    g, o, s = parse_targets(["left", "right"])  # gestures only
    assert g.tolist() == ["left", "right"] and o.tolist() == ["", ""]
    # objects without any stability labels: no stability channels
    X, Y = scene_data(0)
    Y[:, 2] = ""
    clf = HandCameraClassifier(n_vq=6, n_pca=2, n_llm=2, random_state=0).fit(X, Y)
    assert len(clf.stability_classes_) == 0
    assert set(clf.predict(X)[:, 2]) == {""}


@pytest.mark.parametrize("table, match", [
    ([["left", "cube", ""]], r"row 0 carries both a gesture \('left'\) and an object \('cube'\)"),
    ([["", "", ""]], "row 0 has neither a gesture nor an object"),
    ([["left", "", "stable"]], r"row 0 is a gesture \('left'\) but carries a stability"),
    ([["", "cube", "stable"], ["", "bolt", ""]], r"row 1 is an object \('bolt'\) without a stability"),
    ({"gesture": ["left"], "colour": ["red"]}, r"unknown column\(s\) \['colour'\]"),
    ([["left", "", "", "x"]], r"shape \(1, 4\)"),
])
def test_bad_tables_are_named(table, match):
    with pytest.raises(ValueError, match=match):
        HandCameraClassifier(n_vq=1).fit(np.zeros((len(table) if isinstance(table, list) else 1,
                                                    3)), table)


def test_unknown_label_at_scoring(seed):
    X, Y = scene_data(seed)
    clf = HandCameraClassifier(n_vq=6, n_pca=2, n_llm=2, random_state=seed).fit(X, Y)
    bad = Y.copy()
    bad[3] = ["", "nut", "stable"]
    with pytest.raises(ValueError, match=r"y_true row 3: unknown object label\(s\) \['nut'\]"):
        clf.score(X, bad)
    with pytest.raises(ValueError, match=r"unknown stability label\(s\) \['wobbly'\]"):
        scene_accuracy([["", "cube", "wobbly"]], [["", "cube", "stable"]],
                       labels={"stability": ["stable", "unstable"]})
    with pytest.raises(ValueError, match="y_true has 2 rows but y_pred has 1"):
        scene_accuracy([["left"], ["right"]], [["left"]])


def test_grid_search_and_pipeline_with_a_target_table(seed):
    from sklearn.model_selection import GridSearchCV, KFold
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import FunctionTransformer

    X, Y = scene_data(seed)
    pipe = make_pipeline(FunctionTransformer(),
                         HandCameraClassifier(n_pca=2, n_llm=2, random_state=seed))
    search = GridSearchCV(pipe, {"handcameraclassifier__n_vq": [1, 6]},
                          cv=KFold(3, shuffle=True, random_state=seed)).fit(X, Y)
    scores = dict(zip([p["handcameraclassifier__n_vq"] for p in search.cv_results_["params"]],
                      search.cv_results_["mean_test_score"]))
    assert scores[6] == 1.0  # 6 cells for 6 clustered table rows: every fold right
    assert search.best_score_ == 1.0
    assert search.predict(X).shape == Y.shape
