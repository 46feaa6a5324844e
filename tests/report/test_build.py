"""vplnet.report.build_report: the report's figures are those of each fold's own model."""

import numpy as np
from sklearn.base import clone

from vplnet.data import make_hand_camera_set
from vplnet.evaluation import make_splitter, task_report
from vplnet.nets import HandCameraClassifier
from vplnet.report import build_report


def test_build_report_margins_are_those_of_each_fold_model():
    data = make_hand_camera_set(24, 15, random_state=2)
    X, Y = data.X, data.targets
    est = HandCameraClassifier(3, 2, 2, random_state=0)
    report = build_report(X, Y, estimator=est, protocol="stratified", n_splits=3,
                          random_state=0, baselines=False)
    margins, table = np.full(len(X), np.nan), np.empty((len(X), 3), dtype=object)
    for train, test in make_splitter("stratified", n_splits=3, random_state=0).split(X, Y):
        r = clone(est).fit(X[train], Y[train]).recognise(X[test])
        margins[test], table[test] = r.margin, r.table()
    np.testing.assert_array_equal(report.margins, margins)
    np.testing.assert_array_equal(report.y_pred, table)
    ref = task_report(Y, table)
    assert (report.vpl.scene, report.vpl.stability) == (ref.scene, ref.stability)
    np.testing.assert_array_equal(report.vpl.scene_confusion, ref.scene_confusion)
    assert [r.label for r in report.rows] == ["VPL", "plain PCA (VPL N_VQ=1)"]
    assert [f.name for f in report.figures] == [
        "confusion.png", "codebook.png", "codebook_use.png", "local_components.png",
        "errors.png"]
