"""``vplnet.evaluation.sweep``: every row equals ``cross_validate_predict`` + ``task_report``
run directly for its configuration; joblib's worker count and a real Dask LocalCluster give the
same rows; an interrupted sweep resumes from its file without recomputing what is done; a file
of other data is refused."""

import json
import math

import numpy as np
import pytest

from vplnet import HandCameraClassifier
from vplnet.data import make_hand_camera_set
from vplnet.evaluation import (
    FIG8_GRID,
    SweepResult,
    _runner,
    baselines,
    cross_validate_predict,
    sweep,
    task_report,
)

GRID = {"n_vq": [1, 3], "n_pca": [4, 6], "n_llm": [10]}
KW = {"grid": GRID, "protocol": "stratified", "n_splits": 3}
N_CONFIGS = 4 + 5  # the grid's 2 x 2 (N_VQ = 1 included) + eigenspace, raw 1-NN, 3 SVMs


@pytest.fixture(scope="module")
def data():
    d = make_hand_camera_set(24, 15, random_state=3)
    return d.X, d.targets


@pytest.fixture(scope="module")
def reference(data):
    """The sweep on one joblib worker, and the wall-clock order it finished in."""
    X, Y = data
    return sweep(X, Y, n_jobs=1, random_state=0, **KW)


def _direct(row, X, Y, protocol, **kw):
    if row.model == "VPL":
        est = HandCameraClassifier(row.n_vq, row.n_pca, row.n_llm, random_state=0)
    else:
        est = baselines(random_state=0)[row.label]
    return task_report(Y, cross_validate_predict(est, X, Y, protocol=protocol, **kw))


def _same(a, b):
    return a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b))


def test_every_row_equals_cross_validate_predict(reference, data):
    X, Y = data
    r = reference
    assert r.computed == N_CONFIGS == len(r.rows)
    assert [(row.label, row.n_vq, row.n_pca) for row in r.rows] == [
        ("plain PCA (VPL N_VQ=1)", 1, 4), ("VPL", 3, 4),
        ("plain PCA (VPL N_VQ=1)", 1, 6), ("VPL", 3, 6),
        ("PCA-20 + 1-NN (eigenspace)", None, None), ("raw-pixel 1-NN", None, None),
        ("PCA-50 + RBF-SVM", None, None), ("raw-pixel linear SVM", None, None),
        ("raw-pixel RBF-SVM", None, None)]
    for row in r.rows:
        ref = _direct(row, X, Y, "stratified", n_splits=3, random_state=0)
        for name in ("scene", "stability", "gesture", "object", "n_gestures", "n_objects",
                     "n_stability"):
            assert _same(getattr(row, name), getattr(ref, name)), (row.label, name)
        assert row.n_windows == len(X) and row.protocol == "stratified"
        assert row.n_splits == 3 and row.random_state == 0
    assert r.meta["data_checksum"] == _sweep_checksum(X, Y)


def _sweep_checksum(X, Y):
    from vplnet.data import data_checksum

    return data_checksum(X, np.asarray(Y, dtype=object))


def test_leave_one_out_row_equals_direct_run():
    d = make_hand_camera_set(12, 10, random_state=5)
    X, Y = d.X, d.targets
    r = sweep(X, Y, grid={"n_vq": [4], "n_pca": [5], "n_llm": [8]}, protocol="loo",
              baselines=False, n_jobs=1)
    (row,) = r.rows
    ref = _direct(row, X, Y, "loo")
    assert (row.scene, row.stability, row.gesture, row.object) == \
        (ref.scene, ref.stability, ref.gesture, ref.object)
    assert row.n_splits is None and row.label == "VPL"


def test_joblib_workers_do_not_change_the_rows(reference, data):
    X, Y = data
    r2 = sweep(X, Y, n_jobs=2, random_state=0, **KW)
    assert r2.rows == reference.rows
    assert r2.meta == reference.meta


def test_interrupted_sweep_resumes_without_recomputing(reference, data, tmp_path,
                                                       monkeypatch):
    X, Y = data
    path = tmp_path / "r.csv"
    seen = []

    def stop_after_three(progress):
        seen.append(progress)
        if progress.done == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sweep(X, Y, n_jobs=1, results=path, callback=stop_after_three, **KW)
    part = SweepResult.from_file(path)
    assert part.rows == reference.rows[:3]
    assert [p.done for p in seen] == [1, 2, 3] and seen[-1].total == N_CONFIGS

    calls = []
    real = _runner._fit_predict

    def counting(estimator, *args):
        calls.append(estimator)
        return real(estimator, *args)

    monkeypatch.setattr(_runner, "_fit_predict", counting)
    seen.clear()
    r = sweep(X, Y, n_jobs=1, results=path, callback=seen.append, **KW)
    assert len(calls) == (N_CONFIGS - 3) * 3  # 3 folds of each configuration not done
    assert r.computed == N_CONFIGS - 3
    assert [p.done for p in seen] == list(range(4, N_CONFIGS + 1)) and seen[0].resumed == 3
    assert r.rows == reference.rows
    assert SweepResult.from_file(path).rows == reference.rows

    calls.clear()
    again = sweep(X, Y, n_jobs=1, results=path, **KW)  # all done: nothing is fitted
    assert calls == [] and again.computed == 0 and again.rows == reference.rows


def test_results_file_of_other_data_or_protocol_is_refused(reference, data, tmp_path):
    X, Y = data
    path = tmp_path / "r.json"
    reference.to_json(path)
    X2 = X.copy()
    X2[0, 0] += 0.5
    with pytest.raises(ValueError, match=r"r\.json was made on other data.*overwrite=True"):
        sweep(X2, Y, results=path, **KW)
    with pytest.raises(ValueError, match=r"another protocol \(protocol 'stratified' there, "
                                         r"'loo' here\)"):
        sweep(X, Y, grid=GRID, protocol="loo", results=path)
    with pytest.raises(ValueError, match="another seed"):
        sweep(X, Y, results=path, random_state=1, **KW)
    with pytest.raises(FileExistsError, match="exists"):
        sweep(X, Y, results=path, resume=False, **KW)
    fresh = sweep(X2, Y, results=path, overwrite=True, baselines=False, n_jobs=2, **KW)
    assert SweepResult.from_file(path).rows == fresh.rows and fresh.computed == 4


def test_a_wider_grid_reuses_the_rows_it_has(reference, data, tmp_path):
    X, Y = data
    path = tmp_path / "r.csv"
    reference.to_csv(path)
    wider = {**GRID, "n_vq": [1, 2, 3]}
    r = sweep(X, Y, results=path, n_jobs=2, grid=wider, protocol="stratified", n_splits=3)
    assert r.computed == 2  # n_vq = 2 for both N_PCA
    assert [row.n_vq for row in r.vpl_rows] == [1, 2, 3, 1, 2, 3]
    assert [row for row in r.rows if row.n_vq != 2] == reference.rows


def test_files_round_trip_exactly(reference, tmp_path):
    for name in ("r.csv", "r.json"):
        reference.save(tmp_path / name)
        back = SweepResult.from_file(tmp_path / name)
        assert back.rows == reference.rows
        assert [r.seconds for r in back.rows] == [r.seconds for r in reference.rows]
        for key in ("protocol", "n_splits", "random_state", "data_checksum"):
            assert back.meta[key] == reference.meta[key]
    doc = json.loads((tmp_path / "r.json").read_text())
    assert doc["format"] == "vplnet-sweep" and len(doc["rows"]) == N_CONFIGS


def test_nan_rates_round_trip(data, tmp_path):
    X, Y = data
    Y = np.asarray(Y, dtype=object).copy()
    Y[:, 2] = ""  # no stability labels: the stability rate is NaN
    r = sweep(X, Y, grid={"n_vq": [2], "n_pca": [4]}, protocol="stratified", n_splits=3,
              baselines=False)
    assert math.isnan(r.rows[0].stability)
    for name in ("n.csv", "n.json"):
        r.save(tmp_path / name)
        assert SweepResult.from_file(tmp_path / name).rows == r.rows


def test_table_marks_the_best_vpl_row(reference):
    best = reference.best("scene")
    assert best.model == "VPL"
    assert best.scene == max(r.scene for r in reference.vpl_rows)
    marked = [line for line in reference.format_table().splitlines() if line.startswith("*")]
    assert len(marked) == 1 and f"{100 * best.scene:.1f} %" in marked[0]


def test_fig8_grid_is_the_papers():
    assert FIG8_GRID == {"n_vq": tuple(range(1, 15)), "n_pca": (4, 6, 8, 12), "n_llm": (20,)}


@pytest.mark.parametrize("grid, message", [
    ({"n_vq": [1], "n_cells": [2]}, "'n_cells' is not a parameter of HandCameraClassifier"),
    ({"n_vq": [0]}, r"grid point \{'n_vq': 0\}"),
    ({"n_vq": 3}, "'n_vq': 3 should be a list"),
    ({"n_vq": []}, "'n_vq' has no values"),
    ([], "non-empty list"),
])
def test_bad_grid_is_named(data, grid, message):
    X, Y = data
    with pytest.raises(ValueError, match=message):
        sweep(X, Y, grid=grid, protocol="stratified", n_splits=3)


def test_not_a_results_file_is_refused(tmp_path):
    p = tmp_path / "x.csv"
    p.write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match=r"x\.csv is not a vplnet sweep results file"):
        SweepResult.from_file(p)
    q = tmp_path / "x.json"
    q.write_text('{"format": "other"}')
    with pytest.raises(ValueError, match=r"x\.json is not a vplnet sweep results file"):
        SweepResult.from_file(q)


def test_dask_local_cluster_gives_the_local_rows(reference, data):
    distributed = pytest.importorskip("distributed")
    X, Y = data
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1",
                                  processes=True, dashboard_address=None) as cluster:
        r = sweep(X, Y, scheduler=cluster.scheduler_address, random_state=0, **KW)
    assert r.rows == reference.rows and r.computed == N_CONFIGS


def test_unreachable_scheduler_is_a_clear_error(data):
    pytest.importorskip("distributed")
    X, Y = data
    with pytest.raises(ConnectionError, match=r"tcp://127\.0\.0\.1:9 within 0\.5 s"):
        sweep(X, Y, scheduler="tcp://127.0.0.1:9", connect_timeout=0.5, **KW)
