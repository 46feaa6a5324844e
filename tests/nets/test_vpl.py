"""VPLClassifier: local PCA beats global PCA on an inhomogeneous domain; COIL-20; plumbing."""

import tracemalloc

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.model_selection import GridSearchCV
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import FunctionTransformer

from vplnet import SangerPCA, VPLClassifier


def inhomogeneous(seed, n_domains=8, n_classes=3, per_class=20, n_test=20, dim=200):
    """Clustered classes in an inhomogeneous domain, like hands and objects in one camera.

    Each domain (a far-apart cluster) has its classes in its own 6-D subspace,
    under isotropic pixel noise; a global PCA spends its components on the
    between-domain directions, a local PCA finds each domain's class subspace.
    """
    rng = np.random.default_rng(seed)
    X, y, Xt, yt = [], [], [], []
    for d in range(n_domains):
        centre = rng.normal(0, 5, dim)
        basis = np.linalg.qr(rng.normal(size=(dim, 6)))[0].T
        for c in range(n_classes):
            class_centre = centre + rng.normal(0, 1.5, 6) @ basis
            for xs, ys, n in ((X, y, per_class), (Xt, yt, n_test)):
                xs.append(class_centre + rng.normal(0, 0.6, (n, 6)) @ basis
                          + rng.normal(0, 0.3, (n, dim)))
                ys += [d * n_classes + c] * n
    return np.vstack(X), np.array(y), np.vstack(Xt), np.array(yt)


def test_local_pca_beats_plain_pca_on_an_inhomogeneous_domain(seed):
    gains, local = [], []
    for s in range(seed, seed + 3):
        X, y, Xt, yt = inhomogeneous(s)
        plain = VPLClassifier(n_vq=1, random_state=s).fit(X, y).score(Xt, yt)
        vpl = VPLClassifier(n_vq=12, random_state=s).fit(X, y).score(Xt, yt)
        gains.append(vpl - plain)
        local.append(vpl)
    # measured on 42 seeds: gain min 0.092, 5 % quantile 0.125, median 0.167;
    # VPL(12) min 0.923, median 0.975
    assert np.mean(gains) >= 0.10, gains
    assert min(local) >= 0.90, local


@pytest.mark.parametrize("solvers", [{}, {"pca_solver": "gha", "llm_solver": "online"}],
                         ids=["exact", "paper"])
def test_coil20_sparse_view_split(coil20, solvers, seed):
    # train on every 4th pose (20 degrees apart), test on the 3 poses between
    X, y, pose = coil20["X"], coil20["object"], coil20["pose"]
    train = pose % 4 == 0
    clf = VPLClassifier(12, 8, 20, random_state=seed, **solvers).fit(X[train], y[train])
    # measured 0.97 (exact) and 0.97 (gha + online) with random_state=0
    assert clf.score(X[~train], y[~train]) >= 0.94


def test_n_vq_1_is_plain_pca(coil20_like):
    sel = coil20_like["pose"] % 6 == 0
    X, y = coil20_like["X"][sel], coil20_like["object"][sel]
    clf = VPLClassifier(n_vq=1, n_pca=8, random_state=0).fit(X, y)
    assert clf.n_cells_ == 1
    cells, P = clf.features(X)
    np.testing.assert_array_equal(cells, 0)
    pca = SangerPCA(8, solver="exact").fit(X)
    np.testing.assert_allclose(P, pca.transform(X), atol=1e-4)
    np.testing.assert_allclose(clf.reference_vectors_[0], X.mean(axis=0), atol=1e-6)


def test_stages_are_trained_in_order_vq_and_pca_without_labels(seed):
    X, y, _, _ = inhomogeneous(seed, n_domains=4)
    a = VPLClassifier(n_vq=6, random_state=seed).fit(X, y)
    b = VPLClassifier(n_vq=6, random_state=seed).fit(X, np.random.default_rng(seed).permutation(y))
    np.testing.assert_array_equal(a.reference_vectors_, b.reference_vectors_)
    for pa, pb in zip(a.pca_nets_, b.pca_nets_):
        np.testing.assert_array_equal(pa.components_, pb.components_)
    # one LLM expert per cell, one output channel per class
    assert len(a.llm_nets_) == a.n_cells_
    assert a.channel_outputs(X).shape == (len(X), len(a.classes_))


def test_decision_is_the_argmax_channel_and_one_hot_training(seed):
    X, y, _, _ = inhomogeneous(seed, n_domains=4)
    clf = VPLClassifier(n_vq=4, random_state=seed).fit(X, y)
    ch = clf.channel_outputs(X)
    np.testing.assert_array_equal(clf.predict(X), clf.classes_[ch.argmax(axis=1)])
    np.testing.assert_array_equal(clf.decision_function(X), ch)
    # LLM experts trained on one-hot targets: channel sums near 1 on training data
    np.testing.assert_allclose(ch.sum(axis=1), 1.0, atol=0.05)


def test_cost_is_n_vq_plus_n_pca_filters():
    X, y, _, _ = inhomogeneous(0, n_domains=4)
    clf = VPLClassifier(n_vq=4, n_pca=8).fit(X, y)
    pk = clf._packed[np.dtype(np.float64)]
    assert pk.refs.shape == (clf.n_cells_, X.shape[1])
    assert pk.comps.shape == (clf.n_cells_, 8, X.shape[1])  # n_vq * n_pca detectors stored


def test_float32_windows_are_not_copied_to_float64(coil20_like):
    X = np.ascontiguousarray(np.tile(coil20_like["X"], (2, 1)))  # 2880 x 1024 float32
    y = np.tile(coil20_like["object"], 2)
    clf = VPLClassifier(n_vq=6, random_state=0).fit(X[::8], y[::8])
    clf.predict(X[:10])
    tracemalloc.start()
    pred = clf.channel_outputs(X)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert pred.dtype == np.float32
    assert peak < 1.5 * X.nbytes, (peak, X.nbytes)  # a float64 copy alone is 2 * X.nbytes
    np.testing.assert_array_equal(
        clf.predict(X[:500]), clf.predict(X[:500].astype(np.float64))
    )


def test_pipeline_clone_and_grid_search(seed):
    X, y, Xt, yt = inhomogeneous(seed)
    pipe = make_pipeline(FunctionTransformer(), VPLClassifier(random_state=seed))
    search = GridSearchCV(pipe, {"vplclassifier__n_vq": [1, 8]}, cv=3).fit(X, y)
    assert search.best_params_ == {"vplclassifier__n_vq": 8}
    assert search.score(Xt, yt) >= 0.9
    c = clone(VPLClassifier(n_vq=5, llm_mode="soft"))
    assert c.get_params()["n_vq"] == 5 and not hasattr(c, "classes_")


def test_exact_ties_between_reference_vectors_are_broken_by_chance():
    X, y, _, _ = inhomogeneous(0, n_domains=2)
    clf = VPLClassifier(n_vq=2, random_state=0).fit(X, y)
    # put both reference vectors at the same point: every window is an exact tie
    for pk in clf._packed.values():
        pk.refs[1] = pk.refs[0]
        pk.refs_sq[1] = pk.refs_sq[0]
    cells, P = clf.features(X)
    counts = np.bincount(cells, minlength=2)
    assert counts.min() > 0.3 * len(X)  # both cells chosen
    pk = clf._packed[np.dtype(np.float64)]
    np.testing.assert_allclose(P, np.einsum("nd,nqd->nq", X, pk.comps[cells]) - pk.bias[cells],
                               atol=1e-8)


@pytest.mark.parametrize("llm_mode", ["wta", "soft"])
def test_channels_are_the_experts_of_the_cells_and_do_not_depend_on_the_batch(llm_mode):
    X, y, Xt, _ = inhomogeneous(0, n_domains=3)
    clf = VPLClassifier(n_vq=3, llm_mode=llm_mode, random_state=0).fit(X, y)
    Xt = np.ascontiguousarray(Xt[:150], dtype=np.float32)
    Y = clf.channel_outputs(Xt)
    # the fused kernel's channels are each cell's LocalLinearMap at the window's features
    cells, P = clf.features(Xt)
    for c in np.unique(cells):
        m = clf.llm_nets_[c]
        np.testing.assert_allclose(Y[cells == c], m.predict(P[cells == c]), atol=1e-5)
    for i in (0, 1, 77, 149):
        np.testing.assert_array_equal(clf.channel_outputs(Xt[i:i + 1])[0], Y[i])
    # exact ties (both reference vectors at one point) go by chance, then the same experts
    for pk in clf._packed.values():
        pk.refs[1] = pk.refs[0]
        pk.refs_sq[1] = pk.refs_sq[0]
    cells, P = clf.features(Xt)
    Y = clf.channel_outputs(Xt)
    assert len(set(cells[np.isin(cells, [0, 1])])) == 2
    for c in np.unique(cells):
        np.testing.assert_allclose(Y[cells == c], clf.llm_nets_[c].predict(P[cells == c]),
                                   atol=1e-5)


# -- training at scale (issue 13) -------------------------------------------------------


def _jittered(coil20, n, seed):
    """``n`` jittered float32 COIL-20 windows (1024 pixels) and their objects."""
    rng = np.random.default_rng(seed)
    pick = rng.integers(len(coil20["X"]), size=n)
    X = coil20["X"][pick] * rng.uniform(0.9, 1.1, (n, 1)) + rng.normal(0, 0.02, (n, 1024))
    return X.astype(np.float32), coil20["object"][pick]


def test_large_float32_fit_holds_no_copy_of_the_windows_and_recognises(coil20, seed):
    import tracemalloc

    X, y = _jittered(coil20, 8000, seed)  # 8.2 M values: the large-data path
    Xt, yt = _jittered(coil20, 600, seed + 1)
    # the large path's kernels compiled (or loaded from numba's cache) before tracing
    VPLClassifier(random_state=seed).fit(X[:1100], y[:1100])  # 1.1 M values: large
    tracemalloc.start()
    clf = VPLClassifier(random_state=seed).fit(X, y)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    # a cell's copies at a time and fixed-size blocks (measured: 0.54 x); a float64 copy
    # of the windows alone would be 2 x
    assert peak < 0.75 * X.nbytes, (peak, X.nbytes)
    assert clf.reference_vectors_.dtype == np.float32
    # measured 0.99-1.00 over seeds; the paper-scale float64 path gets the same
    assert clf.score(Xt, yt) >= 0.97


def test_verbose_prints_each_stage_and_the_windows_per_second(coil20_like, capsys):
    X, y = _jittered(coil20_like, 400, 0)
    VPLClassifier(random_state=0, verbose=1).fit(X, y)
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("[VPL] VQ (aev): 12 cells, ")
    assert out[1].startswith("[VPL] cells: PCA nets (exact) ")
    assert out[-1].startswith("[VPL] fit: 400 windows in ") and out[-1].endswith("windows/s)")
    VPLClassifier(random_state=0).fit(X, y)
    assert capsys.readouterr().out == ""


@pytest.mark.parametrize("n_copies", [5, 7])
def test_a_cell_of_copies_of_one_window_answers_finite_values(n_copies):
    """Issue 21's teach flow: the empty table rendered again and again made a cell of
    identical windows; its 32 PCA directions were rounding noise (projections ~1e-16), the
    soft expert's width 1e-16, and every other window the cell took got NaN outputs
    (calibrate then refused the NaN margins).  Such a cell has rank 0, like a cell of one
    window."""
    rng = np.random.default_rng(0)
    empty = (rng.random(64) * 0.3 + 0.1).astype(np.float32)
    X = np.vstack([np.repeat(empty[None], n_copies, axis=0),
                   rng.random((24, 64)) + np.repeat([0.0, 2.0], 12)[:, None]])
    X = X.astype(np.float32)
    y = np.r_[["none"] * n_copies, ["a"] * 12, ["b"] * 12]
    clf = VPLClassifier(n_vq=3, n_pca=32, n_llm=3, llm_mode="soft", cell_assignment="soft",
                        random_state=0).fit(X, y)
    assert sorted(clf.cell_sizes_) == sorted([n_copies, 12, 12])
    probe = np.vstack([X, rng.random((20, 64)) * 3]).astype(np.float32)
    assert np.isfinite(clf.decision_function(probe)).all()
    assert (clf.predict(X[:n_copies]) == "none").all()
