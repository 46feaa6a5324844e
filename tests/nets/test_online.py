"""Streaming training (partial_fit): the warm start is fit, the streamed LLMs are exact."""

import tracemalloc

import numpy as np
import pytest
from sklearn.base import clone

from vplnet import HandCameraClassifier, VPLClassifier
from vplnet.data import make_hand_camera_set
from vplnet.io import load_model, save_model
from vplnet.nets._llm import fit_llm_outputs


def _coil_split(coil20):
    X, obj, pose = coil20["X"], coil20["object"], coil20["pose"]
    train = pose % 4 == 0
    return X[train], obj[train], X[~train], obj[~train]


def _stream(model, X, y, batch, seed, **kw):
    order = np.random.default_rng(seed).permutation(len(X))
    for s in range(0, len(X), batch):
        i = order[s:s + batch]
        model.partial_fit(X[i], y[i], **kw)
    return model, order


def test_a_stream_within_the_buffer_is_fit(coil20, seed):
    Xtr, ytr, Xte, _ = _coil_split(coil20)
    model, order = _stream(VPLClassifier(12, 8, 20, random_state=seed), Xtr, ytr, 40, seed,
                           classes=np.unique(ytr))
    ref = VPLClassifier(12, 8, 20, random_state=seed).fit(Xtr[order], ytr[order])
    np.testing.assert_array_equal(model.channel_outputs(Xte), ref.channel_outputs(Xte))
    assert model.n_samples_seen_ == len(Xtr)


@pytest.mark.parametrize("mode", ["wta", "soft"])
def test_streamed_llms_are_least_squares_on_all_windows(coil20, seed, mode):
    """After the warm start, each cell's LLM equals fit_llm_outputs on every window it got."""
    Xtr, ytr, _, _ = _coil_split(coil20)
    classes = np.unique(ytr)
    model, order = _stream(
        VPLClassifier(6, 5, 4, llm_mode=mode, partial_fit_buffer=120, random_state=seed),
        Xtr, ytr, 32, seed, classes=classes)
    assert model._online.streaming
    Y = (ytr[:, None] == classes[None, :]).astype(float)
    cells, P = model.features(Xtr.astype(np.float64))
    for c, llm in enumerate(model.llm_nets_):
        idx = cells == c
        centres = np.asarray(llm.centers_)
        labels = ((P[idx][:, None, :] - centres[None]) ** 2).sum(-1).argmin(1)
        outputs, jacobians = fit_llm_outputs(
            P[idx], Y[idx], centres, labels, mode=mode, solver="lstsq", alpha=model.llm_alpha,
            sigma=llm.sigma_, max_iter=1, learning_rate=(0.5, 0.01),
            rng=np.random.default_rng(0))
        np.testing.assert_allclose(llm.outputs_, outputs, rtol=1e-6, atol=1e-8)
        np.testing.assert_allclose(llm.jacobians_, jacobians, rtol=1e-6, atol=1e-8)
    assert model.cell_sizes_.sum() == len(Xtr)
    np.testing.assert_array_equal(model.cell_sizes_, np.bincount(cells, minlength=len(
        model.llm_nets_)))


def test_streaming_beyond_the_buffer_gains_accuracy(coil20, seed):
    # COIL-20 every 4th pose (360 windows), buffer 240, batches of 32; test on the other
    # 1080.  Seeds 0-11 measured: streamed min 0.931, median 0.951; the buffer alone median
    # 0.929; streamed minus buffer alone min +0.010, median +0.018 (a moving VQ and
    # incremental PCA gave 0.89 / 0.86 / 0.83 on seeds 0-2: see _online.py).
    Xtr, ytr, Xte, yte = _coil_split(coil20)
    model, order = _stream(VPLClassifier(12, 8, 20, partial_fit_buffer=240, random_state=seed),
                           Xtr, ytr, 32, seed, classes=np.unique(ytr))
    buffer_only = VPLClassifier(12, 8, 20, random_state=seed).fit(Xtr[order[:240]],
                                                                   ytr[order[:240]])
    streamed, frozen = model.score(Xte, yte), buffer_only.score(Xte, yte)
    assert streamed >= 0.91
    assert streamed >= frozen


def test_partial_fit_after_fit_goes_on_exactly(coil20, seed):
    Xtr, ytr, _, _ = _coil_split(coil20)
    order = np.random.default_rng(seed).permutation(len(Xtr))
    Xtr, ytr = Xtr[order], ytr[order]
    half = len(Xtr) // 2
    model = VPLClassifier(8, 6, 10, random_state=seed).fit(Xtr[:half], ytr[:half])
    model.partial_fit(Xtr[half:], ytr[half:])
    ref = VPLClassifier(8, 6, 10, partial_fit_buffer=half, random_state=seed)
    ref.partial_fit(Xtr[:half], ytr[:half], classes=np.unique(ytr))
    ref.partial_fit(Xtr[half:], ytr[half:])
    np.testing.assert_allclose(model.channel_outputs(Xtr), ref.channel_outputs(Xtr),
                               rtol=1e-9, atol=1e-9)


def test_hand_camera_stream_and_model_file(tmp_path, seed):
    data = make_hand_camera_set(n_gestures=60, n_grasps=45, random_state=seed)
    model = HandCameraClassifier(6, 4, 5, partial_fit_buffer=50, random_state=seed)
    classes = {"gesture": sorted(set(data.targets[:, 0]) - {""}),
               "object": sorted(set(data.targets[:, 1]) - {""}),
               "stability": sorted(set(data.targets[:, 2]) - {""})}
    _stream(model, data.X, data.targets, 16, seed, classes=classes)
    assert model._online.streaming and model.n_samples_seen_ == len(data)
    path = save_model(model, tmp_path / "streamed.npz")
    loaded = load_model(path)
    np.testing.assert_array_equal(loaded.predict(data.X), model.predict(data.X))
    with pytest.raises(ValueError, match="loaded from a model file"):
        loaded.partial_fit(data.X[:5], data.targets[:5])


def test_partial_fit_errors(coil20):
    Xtr, ytr, _, _ = _coil_split(coil20)
    with pytest.raises(ValueError, match="classes is required"):
        VPLClassifier(4, 2, 2).partial_fit(Xtr[:20], ytr[:20])
    model = VPLClassifier(4, 2, 2, random_state=0).partial_fit(Xtr[:20], [1] * 20,
                                                               classes=[1, 2, 3])
    with pytest.raises(ValueError, match=r"label\(s\) \[5\] not in classes \[1, 2, 3\]"):
        model.partial_fit(Xtr[20:40], [5] * 20)
    with pytest.raises(ValueError, match="partial_fit_buffer=3 should be >= n_vq=4"):
        VPLClassifier(4, 2, 2, partial_fit_buffer=3).partial_fit(Xtr[:20], ytr[:20],
                                                                 classes=np.unique(ytr))
    hc = HandCameraClassifier(2, 1, 1)
    with pytest.raises(ValueError, match="unknown task"):
        hc.partial_fit(Xtr[:4], [["left", "", ""]] * 4, classes={"gestures": ["left"]})
    hc = HandCameraClassifier(2, 1, 1, random_state=0)
    hc.partial_fit(Xtr[:4], [["left", "", ""], ["right", "", ""]] * 2)
    with pytest.raises(ValueError, match="unknown gesture label"):
        hc.partial_fit(Xtr[4:8], [["up", "", ""]] * 4)


def test_too_few_windows_for_the_cells_is_not_fitted(coil20):
    from sklearn.exceptions import NotFittedError

    X, y = coil20["X"][:3], coil20["object"][:3]
    model = VPLClassifier(5, 2, 2, random_state=0).partial_fit(X, y, classes=[1])
    with pytest.raises(NotFittedError):
        model.predict(X)
    model.partial_fit(coil20["X"][3:8], coil20["object"][3:8])
    assert model.predict(X).shape == (3,)


def test_streaming_memory_does_not_grow_with_the_stream(coil20):
    """Python-heap peak while streaming 4 vs 16 passes of batches: the same (bounded)."""
    Xtr, ytr, _, _ = _coil_split(coil20)
    base = VPLClassifier(6, 4, 5, partial_fit_buffer=100, random_state=0)
    model = clone(base).partial_fit(Xtr[:100], ytr[:100], classes=np.unique(ytr))
    peaks = []
    for passes in (4, 16):
        tracemalloc.start()
        for _ in range(passes):
            for s in range(0, len(Xtr), 40):
                model.partial_fit(Xtr[s:s + 40], ytr[s:s + 40])
        peaks.append(tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
    assert peaks[1] < 1.2 * peaks[0] + 200_000
