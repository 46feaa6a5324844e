"""AEVQuantizer: no dead nodes from a bounding-box start, equalised activity, WTA/FSCL."""

import numpy as np
import pytest

from vplnet import AEVQuantizer
from vplnet.nets._common import argmin_random_ties


def squares(seed, per_cluster=40):
    """15 square clusters on a 5 x 3 grid in 2-D (the check in algorithms.md)."""
    rng = np.random.default_rng(seed)
    centres = np.array([(i, j) for i in range(5) for j in range(3)], dtype=float) * 3
    return np.concatenate([c + rng.uniform(-0.5, 0.5, (per_cluster, 2)) for c in centres])


def test_aev_has_no_dead_nodes_and_equalised_activity_where_wta_has_dead_nodes(seed):
    n = 30
    dead_wta, dist_aev, dist_wta = [], [], []
    for s in range(seed, seed + 5):
        X = squares(s)
        aev = AEVQuantizer(n, random_state=s).fit(X)
        wta = AEVQuantizer(n, algorithm="wta", random_state=s).fit(X)
        assert aev.n_nodes_ == n, "AEV left dead nodes"
        # band: every node wins between 0.35/N and 1.75/N of the data (ideal 1/N;
        # measured over 104 seeds: min 0.40/N, max 1.60/N, medians 0.65/N and
        # 1.35/N; plain WTA has a node at 2/N on every seed)
        assert aev.win_frequencies_.min() >= 0.35 / n
        assert aev.win_frequencies_.max() <= 1.75 / n
        np.testing.assert_allclose(aev.win_frequencies_.sum(), 1.0)
        dead_wta.append(n - wta.n_nodes_)
        dist_aev.append(aev.inertia_ / len(X))
        dist_wta.append(wta.inertia_ / len(X))
    # plain WTA from the same start leaves nodes dead (6.9 of 30 on average, seeds 0-19)
    assert np.mean(dead_wta) >= 3
    # and AEV's distortion is not worse
    assert np.mean(dist_aev) <= np.mean(dist_wta)


def test_fscl_uses_all_nodes(seed):
    X = squares(seed)
    fscl = AEVQuantizer(30, algorithm="fscl", random_state=seed).fit(X)
    assert fscl.n_nodes_ == 30


def test_aev_on_real_windows_keeps_every_reference_vector(coil20_like, seed):
    # 6 objects x 18 poses of 1024 pixels: high dimension, fewer samples than pixels
    d = coil20_like
    X = d["X"][np.isin(d["object"], [1, 4, 7, 10, 13, 16]) & (d["pose"] % 4 == 0)]
    aev = AEVQuantizer(12, random_state=seed).fit(X)
    wta = AEVQuantizer(12, algorithm="wta", refine=False, random_state=seed).fit(X)
    assert aev.n_nodes_ == 12
    assert aev.win_frequencies_.min() > 0
    # from a bounding-box start in 1024-D, plain WTA lets one node take almost everything
    assert wta.n_nodes_ < 12
    assert aev.quantization_error(X) <= wta.quantization_error(X)


def test_deterministic_per_seed(seed):
    X = squares(seed)
    a = AEVQuantizer(10, random_state=seed).fit(X)
    b = AEVQuantizer(10, random_state=seed).fit(X)
    c = AEVQuantizer(10, random_state=seed + 1).fit(X)
    np.testing.assert_array_equal(a.cluster_centers_, b.cluster_centers_)
    np.testing.assert_array_equal(a.labels_, b.labels_)
    assert not np.array_equal(a.cluster_centers_, c.cluster_centers_)


def test_predict_transform_and_labels_agree(seed):
    X = squares(seed)
    vq = AEVQuantizer(15, random_state=seed).fit(X)
    np.testing.assert_array_equal(vq.predict(X), vq.labels_)
    D = vq.transform(X)
    assert D.shape == (len(X), vq.n_nodes_)
    np.testing.assert_allclose(D[np.arange(len(X)), vq.labels_] ** 2,
                               ((X - vq.cluster_centers_[vq.labels_]) ** 2).sum(axis=1), atol=1e-9)
    np.testing.assert_allclose(vq.inertia_, (D.min(axis=1) ** 2).sum(), rtol=1e-9)


def test_nodes_beyond_the_distinct_samples_are_removed():
    X = np.repeat(np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]), 5, axis=0)
    vq = AEVQuantizer(10, random_state=0).fit(X)
    assert vq.n_nodes_ == 3
    np.testing.assert_allclose(np.sort(vq.win_frequencies_), [1 / 3] * 3)


def test_exact_ties_are_broken_by_chance():
    d = np.zeros((2000, 3))
    d[:, 2] = 1.0  # nodes 0 and 1 tie for every sample, node 2 never wins
    picks = argmin_random_ties(d, np.random.default_rng(0))
    counts = np.bincount(picks, minlength=3)
    assert counts[2] == 0
    assert 800 < counts[0] < 1200 and 800 < counts[1] < 1200
    d2 = np.array([[0.0, 1.0], [2.0, 1.0]])
    np.testing.assert_array_equal(argmin_random_ties(d2, np.random.default_rng(0)), [0, 1])


def test_partial_fit_streams_to_a_good_codebook(seed):
    ratios = []
    for s in range(seed, seed + 5):
        X = squares(s)
        rng = np.random.default_rng(s)
        vq = AEVQuantizer(15, random_state=s, n_intervals=30)
        for _ in range(30):
            vq.partial_fit(X[rng.permutation(len(X))[:200]])
        assert vq.n_iter_ == 15  # an interval is 2 batches of 200 (interval_epochs * 200)
        assert vq.cluster_centers_.shape == (15, 2)
        # streaming keeps every node in use
        assert np.all(np.bincount(vq.predict(X), minlength=15) > 0)
        batch = AEVQuantizer(15, random_state=s).fit(X)
        ratios.append(vq.quantization_error(X) / batch.quantization_error(X))
    # measured over 74 seeds: median 1.03 x the batch fit's error, 95 % <= 1.04 x;
    # 2.7 % of runs keep two clusters under one node (2.5-4.1 x)
    assert np.median(ratios) <= 1.2, ratios
    assert sum(r > 1.5 for r in ratios) <= 2, ratios


def test_float32_in_float32_out(seed):
    X = squares(seed).astype(np.float32)
    vq = AEVQuantizer(5, random_state=seed).fit(X)
    assert vq.cluster_centers_.dtype == np.float32
    assert vq.transform(X).dtype == np.float32


@pytest.mark.parametrize("bad", [(0.5,), (0.0, 0.1), (0.5, 2.0)])
def test_bad_learning_rate_is_named(bad):
    with pytest.raises(ValueError, match="learning_rate"):
        AEVQuantizer(3, learning_rate=bad).fit(squares(0))


# -- large data: the path of issue 13 (no float64 copy, bounded intervals, early stop) ------


def blobs(seed, n, dim, k=6, dtype=np.float32, spread=4.0):
    """``k`` Gaussian clusters (well separated at the default ``spread``), ``n`` samples of
    ``dim`` features."""
    rng = np.random.default_rng(seed)
    centres = rng.normal(0, spread, (k, dim))
    truth = rng.integers(k, size=n)
    X = centres[truth] + rng.normal(0, 0.5, (n, dim))
    return X.astype(dtype), truth


def test_sample_stream_of_whole_passes_draws_one_permutation_per_pass(seed):
    from vplnet.nets._aev import _SampleStream

    a, b = np.random.default_rng(seed), np.random.default_rng(seed)
    stream = _SampleStream(7, a)
    for _ in range(3):  # intervals of 2 passes: exactly the permutations of a loop
        np.testing.assert_array_equal(stream.take(14),
                                      np.concatenate([b.permutation(7) for _ in range(2)]))
    # a part of a pass goes on with the rest of the same permutation
    stream, gold = _SampleStream(10, a), np.concatenate([b.permutation(10) for _ in range(2)])
    np.testing.assert_array_equal(np.concatenate([stream.take(4), stream.take(12)]), gold[:16])


def test_the_span_trick_is_chosen_by_its_cost():
    from vplnet.nets._aev import _span_pays

    # the paper's 190 windows of 4779 pixels: in span coordinates; 4000 of them: not
    # (the eigendecomposition of the 4000 x 4000 Gram matrix alone took 10 s)
    assert _span_pays(190, 4779, 380 * 25)
    assert not _span_pays(4000, 4779, 4096 * 25)


def test_large_float32_data_are_quantised_without_a_float64_copy(seed):
    import tracemalloc

    X, truth = blobs(seed, 1200, 1000)  # 1.2 M values, above the small-data bound
    # the large path's kernels compiled (or loaded from numba's cache) before tracing: a
    # cold cache's compilation alone allocates more than the data
    AEVQuantizer(6, random_state=seed).fit(X)
    tracemalloc.start()
    vq = AEVQuantizer(6, random_state=seed).fit(X)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    # a float64 copy alone would be 2 X.nbytes
    assert peak < 0.6 * X.nbytes, (peak, X.nbytes)
    assert vq.cluster_centers_.dtype == np.float32
    # and the clusters are found: every node holds exactly one true cluster
    from sklearn.metrics import adjusted_rand_score

    assert vq.n_nodes_ == 6
    assert adjusted_rand_score(truth, vq.labels_) == 1.0
    np.testing.assert_array_equal(vq.predict(X), vq.labels_)


def test_intervals_are_at_most_max_interval_samples(monkeypatch, seed):
    from vplnet.nets import _aev

    steps = []
    real = _aev._kernels.wta_pass_direct

    def spy(Z, C, order, *args):
        steps.append(len(order))
        return real(Z, C, order, *args)

    monkeypatch.setattr(_aev._kernels, "wta_pass_direct", spy)
    X, _ = blobs(seed, 3000, 400)
    vq = AEVQuantizer(6, max_interval=1000, random_state=seed).fit(X)
    assert steps and set(steps) == {1000}  # not 2 x 3000 per interval
    assert len(steps) == vq.n_iter_


def test_refinement_of_large_data_stops_when_the_distortion_gain_is_below_tol(monkeypatch,
                                                                              seed):
    from vplnet.nets import _aev
    from vplnet.nets._common import squared_distances

    distortions = []
    real = _aev.best_matches

    def spy(Z, C, norm_sum):
        labels, distortion = real(Z, C, norm_sum)
        gold = squared_distances(Z.astype(np.float64), C.astype(np.float64)).min(axis=1).sum()
        np.testing.assert_allclose(distortion, gold, rtol=1e-6)  # the float64 reference
        distortions.append(distortion)
        return labels, distortion

    monkeypatch.setattr(_aev, "best_matches", spy)
    X, _ = blobs(seed, 2000, 600, k=40, spread=0.05)  # overlapping: many refinement steps
    AEVQuantizer(12, tol=1e-4, random_state=seed).fit(X)
    gains = -np.diff(distortions) / np.array(distortions[1:])
    assert len(gains) >= 2, gains  # more than one step, and the last gained <= tol
    assert gains[-1] <= 1e-4 or len(gains) == 20
    assert (gains[:-1] > 1e-4).all()


def test_small_data_refine_to_a_fixed_point(seed):
    # below 2^20 values tol plays no part: Lloyd iterations until nothing changes
    X, _ = blobs(seed, 300, 20, k=40, dtype=np.float64)
    vq = AEVQuantizer(12, tol=0.5, random_state=seed).fit(X)
    centres = np.array([X[vq.labels_ == i].mean(axis=0) for i in range(vq.n_nodes_)])
    np.testing.assert_allclose(vq.cluster_centers_, centres, atol=1e-12)
