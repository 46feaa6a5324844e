"""task_report against a hand-computed example."""

import math

import numpy as np
import pytest

from vplnet.evaluation import ResultRow, scene_labels, task_report

#: Six windows: a within-gesture error (row 1), a gesture taken for an object (row 2), a
#: within-object error with a wrong stability (row 4), an object taken for a gesture (row 5).
TRUE = [["left", "", ""], ["left", "", ""], ["right", "", ""],
        ["", "cube", "stable"], ["", "cube", "unstable"], ["", "bolt", "stable"]]
PRED = [["left", "", ""], ["right", "", ""], ["", "cube", "stable"],
        ["", "cube", "stable"], ["", "bolt", "stable"], ["left", "", ""]]


def test_task_report_hand_computed():
    r = task_report(TRUE, PRED)
    assert r.scene == pytest.approx(2 / 6)  # rows 0 and 3
    assert r.stability == pytest.approx(1 / 2)  # detected: rows 3 (right) and 4 (wrong)
    assert r.gesture == pytest.approx(1 / 3) and r.object == pytest.approx(1 / 3)
    assert (r.n_gestures, r.n_objects, r.n_stability) == (3, 3, 2)
    assert r.scene_labels == ("gesture:left", "gesture:right", "object:bolt", "object:cube")
    np.testing.assert_array_equal(r.scene_confusion, [[1, 1, 0, 0],
                                                      [0, 0, 0, 1],
                                                      [1, 0, 0, 0],
                                                      [0, 0, 1, 1]])
    assert r.stability_labels == ("stable", "unstable")
    np.testing.assert_array_equal(r.stability_confusion, [[1, 0], [1, 0]])
    assert r.recall == {"gesture:left": 0.5, "gesture:right": 0.0, "object:bolt": 0.0,
                        "object:cube": 0.5, "stability:stable": 1.0, "stability:unstable": 0.0}
    assert (r.gesture_errors, r.object_errors, r.scene_errors) == (2, 2, 4)
    assert (r.gesture_as_object, r.object_as_gesture, r.cross_domain_errors) == (1, 1, 2)


def test_task_report_agrees_with_the_result_row():
    r, row = task_report(TRUE, PRED), ResultRow.from_predictions("x", TRUE, PRED)
    assert (r.scene, r.stability, r.gesture, r.object) == (row.scene, row.stability,
                                                           row.gesture, row.object)
    assert (r.gesture_errors, r.object_errors) == (row.gesture_errors, row.object_errors)


def test_class_only_predicted_has_nan_recall_and_no_objects_no_stability():
    r = task_report([["left", "", ""]], [["up", "", ""]])
    assert r.scene_labels == ("gesture:left", "gesture:up")
    assert r.recall["gesture:left"] == 0.0 and math.isnan(r.recall["gesture:up"])
    assert math.isnan(r.stability) and math.isnan(r.object)
    assert r.stability_confusion.shape == (0, 0) and r.n_stability == 0


def test_task_report_errors():
    with pytest.raises(ValueError, match="y_true has 2 rows but y_pred has 1"):
        task_report(TRUE[:2], PRED[:1])
    with pytest.raises(ValueError, match="empty"):
        task_report(np.empty((0, 3), dtype=object), np.empty((0, 3), dtype=object))
    with pytest.raises(ValueError, match="both a gesture"):
        task_report([["left", "cube", ""]], [["left", "", ""]])


def test_scene_labels():
    assert scene_labels(TRUE[1:4]).tolist() == ["gesture:left", "gesture:right", "object:cube"]
