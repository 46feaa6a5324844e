"""Nested cross-validation: the configuration chosen on each outer fold's training part
alone, the outer folds scoring the whole procedure."""

import numpy as np
import pytest
from sklearn.model_selection import GridSearchCV

from vplnet import HandCameraClassifier, make_classifier
from vplnet.cli import main
from vplnet.data import make_hand_camera_set
from vplnet.evaluation import (
    TUNE_GRID,
    SceneStratifiedKFold,
    make_splitter,
    nested_cross_validate,
    task_report,
    tune_grid,
)
from vplnet.evaluation._tune import _scene_score
from vplnet.features import HOG


@pytest.fixture(scope="module")
def data():
    d = make_hand_camera_set(30, 15, random_state=2)
    return d.X, d.targets


SPACE = {"descriptor": ["raw", "hog"], "n_vq": [1, 3], "n_pca": [4],
         "llm": [("wta", 3)], "cell_assignment": ["nearest", "soft"]}


def test_the_grid_of_a_space():
    grid = tune_grid(SPACE)
    # 2 descriptors x (N_VQ 1 with nearest only + N_VQ 3 with both cell assignments)
    assert len(grid) == 2 * (1 + 2)
    assert all(g["llm_mode"] == ["wta"] and g["n_llm"] == [3] for g in grid)
    assert {type(g["descriptor"][0]).__name__ for g in grid} == {"NoneType", "HOG"}
    assert not any(g["n_vq"] == [1] and g["cell_assignment"] == ["soft"] for g in grid)
    assert len(tune_grid()) == len(tune_grid(TUNE_GRID)) == 56
    with pytest.raises(ValueError, match="descriptor 'sift' is not known"):
        tune_grid({"descriptor": ["sift"]})


def test_outer_predictions_are_the_inner_searches_refits(data):
    X, Y = data
    est = HandCameraClassifier(random_state=0)
    res = nested_cross_validate(est, X, Y, grid=SPACE, protocol="stratified", n_splits=3,
                                inner_splits=2, random_state=0)
    assert res.n_configurations == 6 and len(res.chosen) == 3
    folds = list(make_splitter("stratified", n_splits=3, random_state=0).split(X, Y))
    for (train, test), chosen, score in zip(folds, res.chosen, res.inner_scores):
        # the same search by hand on the training part alone
        search = GridSearchCV(est, tune_grid(SPACE), scoring=_scene_score,
                              cv=SceneStratifiedKFold(2, shuffle=True, random_state=0))
        search.fit(X[train], Y[train])
        assert repr(search.best_params_) == repr(chosen)
        assert search.best_score_ == pytest.approx(score)
        np.testing.assert_array_equal(res.Y_pred[test], search.predict(X[test]))
    assert sorted(res.test_index.tolist()) == list(range(len(X)))
    assert sum(n for _, n in res.choices()) == 3
    assert 0 <= task_report(Y, res.Y_pred).scene <= 1


def test_leave_one_out_is_refused(data):
    X, Y = data
    with pytest.raises(ValueError, match="protocol='loo' runs one inner search per window"):
        nested_cross_validate(make_classifier(), X, Y, protocol="loo")


def test_evaluate_tune_prints_the_outer_rates_and_the_choices(tmp_path, capsys, monkeypatch):
    from PIL import Image

    import vplnet.evaluation._tune as tune

    # the command searches the default space, TUNE_GRID (its 56 configurations: tested
    # above); here that default is the 6 of SPACE, so the command's plumbing is checked
    # without 4 x 56 fits
    monkeypatch.setattr(tune, "TUNE_GRID", SPACE)

    d = make_hand_camera_set(36, 30, random_state=4)
    rows = ["file,gesture,object,stability"]
    for i, (img, (g, o, s)) in enumerate(zip(d.images, d.targets)):
        Image.fromarray(np.round(img * 255).astype(np.uint8)).save(tmp_path / f"{i}.png")
        rows.append(f"{i}.png,{g},{o},{s}")
    (tmp_path / "labels.csv").write_text("\n".join(rows) + "\n")
    assert main(["evaluate", str(tmp_path), "--tune", "--protocol", "stratified",
                 "--n-splits", "2", "--inner-splits", "2", "--n-jobs", "1"]) == 0
    out = capsys.readouterr().out
    assert "configuration: chosen in every outer fold by an inner 2-fold search" in out
    assert "configurations chosen by the inner search (6 searched per fold" in out
    assert "gesture+object:" in out
    assert main(["evaluate", str(tmp_path), "--tune"]) == 2  # leave-one-out: refused
    assert "--tune with --protocol loo" in capsys.readouterr().err
