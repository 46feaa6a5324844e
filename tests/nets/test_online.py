"""Streaming training (partial_fit): the warm start is fit, the streamed LLMs are exact."""

import tracemalloc

import numpy as np
import pytest
from sklearn.base import clone

from vplnet import HandCameraClassifier, VPLClassifier
from vplnet.data import make_hand_camera_set
from vplnet.io import load_model, save_model
from vplnet.nets._llm import fit_llm_outputs
from vplnet.nets._vpl import _BaseVPL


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


def test_a_stream_within_the_buffer_is_fit(coil20_like, seed):
    Xtr, ytr, Xte, _ = _coil_split(coil20_like)
    model, order = _stream(VPLClassifier(12, 8, 20, random_state=seed), Xtr, ytr, 40, seed,
                           classes=np.unique(ytr))
    ref = VPLClassifier(12, 8, 20, random_state=seed).fit(Xtr[order], ytr[order])
    np.testing.assert_array_equal(model.channel_outputs(Xte), ref.channel_outputs(Xte))
    assert model.n_samples_seen_ == len(Xtr)


@pytest.mark.parametrize("mode", ["wta", "soft"])
def test_streamed_llms_are_least_squares_on_all_windows(coil20_like, seed, mode):
    """After the warm start, each cell's LLM equals fit_llm_outputs on every window it got."""
    Xtr, ytr, _, _ = _coil_split(coil20_like)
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


def test_partial_fit_after_fit_goes_on_exactly(coil20_like, seed):
    Xtr, ytr, _, _ = _coil_split(coil20_like)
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


def test_partial_fit_errors(coil20_like):
    Xtr, ytr, _, _ = _coil_split(coil20_like)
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


def test_too_few_windows_for_the_cells_is_not_fitted(coil20_like):
    from sklearn.exceptions import NotFittedError

    X, y = coil20_like["X"][:3], coil20_like["object"][:3]
    model = VPLClassifier(5, 2, 2, random_state=0).partial_fit(X, y, classes=[1])
    with pytest.raises(NotFittedError):
        model.predict(X)
    model.partial_fit(coil20_like["X"][3:8], coil20_like["object"][3:8])
    assert model.predict(X).shape == (3,)


def test_streaming_memory_does_not_grow_with_the_stream(coil20_like):
    """Python-heap peak while streaming 4 vs 16 passes of batches: the same (bounded)."""
    Xtr, ytr, _, _ = _coil_split(coil20_like)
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


# -- the warm start is fitted lazily: once when the buffer fills, or at the first use --------

@pytest.fixture
def fits(monkeypatch):
    """The number of warm-start fits (calls of ``_fit_vpl``) so far, as a list's length."""
    calls, fit_vpl = [], _BaseVPL._fit_vpl

    def spy(self, X, Y):
        calls.append(len(X))
        return fit_vpl(self, X, Y)

    monkeypatch.setattr(_BaseVPL, "_fit_vpl", spy)
    return calls


def test_the_buffer_is_fitted_once_not_after_every_batch(coil20_like, seed, fits):
    Xtr, ytr, Xte, _ = _coil_split(coil20_like)
    order = np.random.default_rng(seed).permutation(len(Xtr))[:240]
    model = VPLClassifier(12, 8, 20, partial_fit_buffer=240, random_state=seed)
    for k, s in enumerate(range(0, 240, 24)):  # 10 batches fill the buffer
        model.partial_fit(Xtr[order[s:s + 24]], ytr[order[s:s + 24]], classes=np.unique(ytr))
        if k < 9:  # filling: nothing fitted, no fitted attribute set
            assert fits == [] and "_packed" not in vars(model)
    assert fits == [240] and model._online.streaming
    ref = VPLClassifier(12, 8, 20, random_state=seed).fit(Xtr[order], ytr[order])
    np.testing.assert_array_equal(model.channel_outputs(Xte), ref.channel_outputs(Xte))
    assert fits == [240, 240]  # the reference's fit; the model's was not repeated

    # a stream within the (default) buffer: one fit, at the first use, none at the next
    model = VPLClassifier(12, 8, 20, random_state=seed)
    for s in range(0, 240, 24):
        model.partial_fit(Xtr[order[s:s + 24]], ytr[order[s:s + 24]], classes=np.unique(ytr))
    del fits[:]
    np.testing.assert_array_equal(model.predict(Xte), ref.predict(Xte))
    model.predict(Xte)
    assert fits == [240]


def test_a_use_between_batches_is_the_fit_on_the_windows_so_far(coil20_like, seed, fits):
    """What the eager refit after every batch gave, for every way of using the model."""
    Xtr, ytr, Xte, yte = _coil_split(coil20_like)
    order = np.random.default_rng(seed).permutation(len(Xtr))
    classes = np.unique(ytr)
    model = VPLClassifier(6, 5, 4, partial_fit_buffer=200, random_state=seed)
    uses = [lambda m: m.predict(Xte), lambda m: m.channel_outputs(Xte),
            lambda m: m.reference_vectors_, lambda m: m.n_cells_,
            lambda m: m.features(Xte)[1], lambda m: m.reference_distance(Xte),
            lambda m: m.reconstruction_error(Xte), lambda m: m.describe(Xte),
            lambda m: m.decision_function(Xte), lambda m: m.score(Xte, yte)]
    for k, s in enumerate(range(0, 150, 30)):
        model.partial_fit(Xtr[order[s:s + 30]], ytr[order[s:s + 30]], classes=classes)
        n = s + 30
        del fits[:]
        got = uses[k](model)
        assert fits == [n]  # the use fitted the buffer so far, once
        # the fit on the windows so far, with every class's channel: one call of them
        ref = VPLClassifier(6, 5, 4, partial_fit_buffer=200, random_state=seed)
        ref.partial_fit(Xtr[order[:n]], ytr[order[:n]], classes=classes)
        np.testing.assert_array_equal(got, uses[k](ref))
        np.testing.assert_array_equal(model.channel_outputs(Xte), ref.channel_outputs(Xte))
        np.testing.assert_array_equal(model.cell_sizes_, ref.cell_sizes_)
        for u in uses[5:]:  # another use does not fit again
            np.testing.assert_array_equal(u(model), u(ref))
        assert fits == [n, n]  # the model's and the reference's


def test_a_stream_beyond_the_buffer_is_the_eager_refits_result(coil20_like, seed, fits):
    """The lazy stream equals the stream used after every batch (today's eager refits)."""
    Xtr, ytr, Xte, _ = _coil_split(coil20_like)
    for kw in ({}, {"llm_mode": "soft"}, {"llm_solver": "online"}):
        base = VPLClassifier(6, 5, 4, partial_fit_buffer=130, random_state=seed, **kw)
        lazy, _ = _stream(clone(base), Xtr, ytr, 24, seed, classes=np.unique(ytr))
        assert fits == [130]
        eager, order = clone(base), np.random.default_rng(seed).permutation(len(Xtr))
        for s in range(0, len(Xtr), 24):
            eager.partial_fit(Xtr[order[s:s + 24]], ytr[order[s:s + 24]],
                              classes=np.unique(ytr))
            _ = eager.reference_vectors_  # a use: fits the buffer so far, as every batch did
        assert len(fits) == 1 + 6  # 5 batches fill 120 windows, the 6th fills the buffer
        np.testing.assert_array_equal(lazy.channel_outputs(Xte), eager.channel_outputs(Xte))
        np.testing.assert_array_equal(lazy.cell_sizes_, eager.cell_sizes_)
        assert lazy.n_samples_seen_ == eager.n_samples_seen_ == len(Xtr)
        del fits[:]


def test_a_pending_stream_is_saved_and_pickled(tmp_path, seed, fits):
    import pickle

    data = make_hand_camera_set(n_gestures=60, n_grasps=45, random_state=seed)
    model = HandCameraClassifier(6, 4, 5, random_state=seed)  # the buffer never fills
    classes = {t: sorted(set(data.targets[:, j]) - {""})
               for j, t in enumerate(("gesture", "object", "stability"))}
    _stream(model, data.X, data.targets, 16, seed, classes=classes)
    assert fits == [] and not model._online.streaming
    copy = pickle.loads(pickle.dumps(model))  # still pending
    path = save_model(model, tmp_path / "pending.npz")  # fits it
    assert fits == [len(data)]
    np.testing.assert_array_equal(load_model(path).predict(data.X), model.predict(data.X))
    np.testing.assert_array_equal(copy.predict(data.X), model.predict(data.X))
    assert len(fits) == 2  # the copy's own fit
    order = np.random.default_rng(seed).permutation(len(data))
    ref = HandCameraClassifier(6, 4, 5, random_state=seed).fit(data.X[order],
                                                                data.targets[order])
    np.testing.assert_array_equal(model.channel_outputs(data.X), ref.channel_outputs(data.X))


def test_attributes_of_a_pending_stream(coil20_like, fits):
    Xtr, ytr, _, _ = _coil_split(coil20_like)
    model = VPLClassifier(4, 2, 2, random_state=0).partial_fit(Xtr[:20], ytr[:20],
                                                               classes=np.unique(ytr))
    # attributes of the input and the stream need no fit; a missing one is no fit either
    assert model.n_features_in_ == Xtr.shape[1] and model.n_samples_seen_ == 20
    assert not hasattr(model, "feature_names_in_") and not hasattr(model, "_no_such")
    assert fits == []
    assert hasattr(model, "quantizer_") and fits == [20]  # a fitted attribute fits
    with pytest.raises(AttributeError, match="no attribute 'no_such_'"):
        _ = model.no_such_
    model.partial_fit(Xtr[20:40], ytr[20:40])  # the fit on 20 windows is stale now
    assert "quantizer_" not in vars(model) and "_packed" not in vars(model)
    assert model.n_cells_ == 4 and fits == [20, 40]
    assert model.cell_sizes_.sum() == 40
    model.fit(Xtr[:30], ytr[:30])  # a fit ends the stream: no pending warm start
    assert fits == [20, 40, 30] and model.cell_sizes_.sum() == 30


def test_an_error_of_the_pending_fit_comes_at_the_use(coil20_like):
    from vplnet.features import HOG

    Xtr, ytr, _, _ = _coil_split(coil20_like)
    model = VPLClassifier(4, 2, 2, descriptor=HOG(), random_state=0)  # HOG of 59 x 81
    model.partial_fit(Xtr[:20], ytr[:20], classes=np.unique(ytr))
    for _ in range(2):  # not swallowed as "not fitted", and again at the next use
        with pytest.raises(ValueError, match="window_shape"):
            model.predict(Xtr[:3])
