"""``SweepDisplay``: one curve per N_PCA with the sweep's N_VQ and rates, the baselines as
labelled horizontal lines, the best point marked; written as PNG and SVG."""

import math

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

from vplnet.evaluation import ResultRow, SweepResult
from vplnet.plots import SweepDisplay

PARAMS = {"pca_solver": "exact", "random_state": 0}


def _row(label, model, n_vq, n_pca, scene, stability=0.5, params=PARAMS, n_llm=20):
    return ResultRow(label=label, model=model, n_vq=n_vq, n_pca=n_pca,
                    n_llm=None if model != "VPL" else n_llm, params=params,
                    protocol="stratified", n_splits=10, random_state=0, scene=scene,
                    stability=stability, gesture=scene, object=1.0, n_windows=190,
                    n_gestures=130, n_objects=60, n_stability=60, seconds=1.0)


@pytest.fixture
def result():
    rates = {4: [0.70, 0.75, 0.80], 8: [0.72, 0.85, 0.83]}
    rows = []
    for n_pca in (8, 4):  # out of order on purpose: the curves are sorted by N_PCA
        for n_vq, r in zip((3, 1, 2), np.array(rates[n_pca])[[2, 0, 1]]):
            rows.append(_row("VPL", "VPL", n_vq, n_pca, float(r)))
    rows += [_row("raw-pixel 1-NN", "baseline", None, None, 0.78),
             _row("PCA-50 + RBF-SVM", "baseline", None, None, 0.81, stability=float("nan"))]
    return SweepResult(rows, {"protocol": "stratified", "n_splits": 10, "data": "test set"})


def test_curves_per_n_pca_with_the_rates_in_percent(result):
    disp = SweepDisplay.from_results(result)
    assert list(disp.lines_) == ["N_PCA=4", "N_PCA=8"]
    x, y = disp.lines_["N_PCA=4"].get_data()
    np.testing.assert_array_equal(x, [1, 2, 3])
    np.testing.assert_allclose(y, [70.0, 75.0, 80.0])
    np.testing.assert_allclose(disp.lines_["N_PCA=8"].get_ydata(), [72.0, 85.0, 83.0])
    assert set(disp.baseline_lines_) == {"raw-pixel 1-NN", "PCA-50 + RBF-SVM"}
    for label, rate in (("raw-pixel 1-NN", 78.0), ("PCA-50 + RBF-SVM", 81.0)):
        np.testing.assert_allclose(disp.baseline_lines_[label].get_ydata(), [rate, rate])
    legend = [t.get_text() for t in disp.ax_.get_legend().get_texts()]
    assert "raw-pixel 1-NN: 78.0 %" in legend
    assert "best VPL: N_VQ=2, N_PCA=8: 85.0 %" in legend
    assert disp.ax_.get_xlabel().startswith("N_VQ")
    assert disp.ax_.get_ylabel() == "gesture + object recognition rate (%)"
    assert disp.ax_.get_title() == "Fig. 8: 10-fold stratified\ntest set (190 windows)"
    assert disp.figure_ is disp.ax_.figure


def test_stability_metric_leaves_out_nan_baselines(result):
    disp = SweepDisplay.from_results(result, metric="stability")
    assert list(disp.baseline_lines_) == ["raw-pixel 1-NN"]
    assert disp.ax_.get_ylabel() == "stability rate (%)"


def test_curves_name_a_second_varying_parameter(result):
    rows = [_row("VPL", "VPL", 1, 4, 0.7, n_llm=10), _row("VPL", "VPL", 1, 4, 0.8, n_llm=20)]
    disp = SweepDisplay.from_results(SweepResult(rows, {"protocol": "loo"}))
    assert list(disp.lines_) == ["N_PCA=4, N_LLM=10", "N_PCA=4, N_LLM=20"]


def test_png_and_svg_written_from_a_results_file(result, tmp_path):
    import matplotlib.pyplot as plt

    result.to_csv(tmp_path / "r.csv")
    disp = SweepDisplay.from_results(tmp_path / "r.csv")
    disp.figure_.savefig(tmp_path / "f.png")
    disp.figure_.savefig(tmp_path / "f.svg")
    plt.close(disp.figure_)
    assert (tmp_path / "f.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    svg = (tmp_path / "f.svg").read_text()
    assert "<svg" in svg and "N_PCA=8" in svg


def test_draws_on_given_axes(result):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    disp = SweepDisplay.from_results(result, ax=ax)
    assert disp.ax_ is ax and disp.figure_ is fig
    plt.close(fig)


def test_nothing_to_plot_and_bad_metric_are_errors(result):
    rows = [_row("VPL", "VPL", 1, 4, 0.7, stability=float("nan"))]
    with pytest.raises(ValueError, match="no VPL row with a stability rate"):
        SweepDisplay.from_results(SweepResult(rows, {}), metric="stability")
    with pytest.raises(ValueError, match="metric='accuracy' is unknown"):
        SweepDisplay.from_results(result, metric="accuracy")
    assert math.isnan(rows[0].stability)
