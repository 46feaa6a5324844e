"""SangerPCA: Sanger's rule against the exact solver on image windows (real and built in code)."""

import numpy as np
import pytest
import scipy.linalg

from vplnet import SangerPCA


def abs_cos(A, B):
    return np.abs((A * B).sum(axis=1)) / (np.linalg.norm(A, axis=1) * np.linalg.norm(B, axis=1))


@pytest.mark.parametrize("obj", [1, 4, 7])
def test_gha_matches_svd_on_coil20_windows(coil20_like, obj, seed):
    # the 72 poses of one COIL-20 object, 1024 pixels: 8 components by GHA and by SVD
    X = coil20_like["X"][coil20_like["object"] == obj]
    gha = SangerPCA(8, random_state=seed).fit(X)
    svd = SangerPCA(8, solver="exact").fit(X)
    cos = abs_cos(gha.components_, svd.components_)
    assert cos.min() >= 0.99, cos
    np.testing.assert_allclose(gha.explained_variance_, svd.explained_variance_, rtol=0.05)
    # eigenvalue order is kept
    assert np.all(np.diff(svd.explained_variance_) <= 0)
    np.testing.assert_allclose(np.linalg.norm(gha.components_, axis=1), 1.0, atol=0.02)


def test_exact_solver_equals_numpy_svd(coil20_like):
    X = coil20_like["X"][coil20_like["object"] == 2].astype(np.float64)
    Xc = X - X.mean(axis=0)
    _, S, Vt = np.linalg.svd(Xc, full_matrices=False)
    pca = SangerPCA(6, solver="exact").fit(X)  # n < D: the Gram-matrix path
    np.testing.assert_allclose(abs_cos(pca.components_, Vt[:6]), 1.0, atol=1e-8)
    np.testing.assert_allclose(pca.explained_variance_, S[:6] ** 2 / (len(X) - 1), rtol=1e-8)
    np.testing.assert_allclose(pca.mean_, X.mean(axis=0))
    # n > D: the SVD path gives the same on the transposed problem size
    Y = np.random.default_rng(0).normal(size=(300, 5)) * [5, 4, 3, 2, 1]
    Yc = Y - Y.mean(axis=0)
    _, S2, V2 = np.linalg.svd(Yc, full_matrices=False)
    p2 = SangerPCA(3, solver="exact").fit(Y)
    np.testing.assert_allclose(abs_cos(p2.components_, V2[:3]), 1.0, atol=1e-10)


def test_rank_deficient_cell_gets_orthonormal_components():
    # 3 windows have rank 2 after centring: the third component is a null direction
    X = np.random.default_rng(0).normal(size=(3, 50))
    pca = SangerPCA(3, solver="exact").fit(X)
    np.testing.assert_allclose(pca.components_ @ pca.components_.T, np.eye(3), atol=1e-8)
    assert pca.explained_variance_[2] < 1e-20


def test_transform_inverse_and_reconstruction_error(coil20_like, seed):
    X = coil20_like["X"][coil20_like["object"] == 5]
    pca = SangerPCA(8, solver="exact").fit(X)
    P = pca.transform(X)
    assert P.shape == (len(X), 8) and P.dtype == np.float32
    np.testing.assert_allclose(P.mean(axis=0), 0.0, atol=1e-3)
    R = pca.inverse_transform(P)
    np.testing.assert_allclose(pca.reconstruction_error(X), ((R - X) ** 2).sum(axis=1), rtol=1e-4)
    # the residual energy is the variance outside the 8 components
    full = SangerPCA(71, solver="exact").fit(X)
    expected = full.explained_variance_[8:].sum() * (len(X) - 1) / len(X)
    np.testing.assert_allclose(pca.reconstruction_error(X).mean(), expected, rtol=1e-3)


def test_partial_fit_streams_towards_the_leading_components(coil20_like, seed):
    X = coil20_like["X"]
    svd = SangerPCA(4, solver="exact").fit(X)
    gha = SangerPCA(4, random_state=seed)
    rng = np.random.default_rng(seed)
    for _ in range(30):
        order = rng.permutation(len(X))
        for start in range(0, len(X), 240):
            gha.partial_fit(X[order[start:start + 240]])
    assert gha.n_samples_seen_ == 30 * len(X)
    np.testing.assert_allclose(gha.mean_, X.mean(axis=0), atol=1e-4)
    # the learned 4-D subspace is the leading one: measured over 21 seeds after 30
    # epochs, cos of the largest principal angle >= 0.923 (each component |cos| >= 0.885;
    # neighbouring components still trade places slowly at the streaming rate)
    angles = scipy.linalg.subspace_angles(gha.components_.T.astype(float),
                                          svd.components_.T.astype(float))
    assert np.cos(angles).min() >= 0.90
    np.testing.assert_allclose(gha.explained_variance_, svd.explained_variance_, rtol=0.1)


def test_exact_solver_has_no_partial_fit():
    assert not hasattr(SangerPCA(2, solver="exact"), "partial_fit")
    assert hasattr(SangerPCA(2), "partial_fit")


def test_too_many_components_is_a_clear_error():
    with pytest.raises(ValueError, match=r"n_components=5 should be <= .*=4"):
        SangerPCA(5).fit(np.random.default_rng(0).normal(size=(4, 10)))


# -- the randomized solver (large cells) and the automatic choice ---------------------


def _cell_of_many_windows(coil20, seed, n=1500):
    """``n`` jittered 32x32 windows of one COIL-20 object: a large, real cell (float32)."""
    rng = np.random.default_rng(seed)
    X = coil20["X"][coil20["object"] == 5]
    pick = rng.integers(len(X), size=n)
    out = X[pick] * rng.uniform(0.9, 1.1, (n, 1)) + rng.normal(0, 0.02, (n, X.shape[1]))
    return out.astype(np.float32)


def test_randomized_solver_matches_the_exact_one_on_a_large_real_cell(coil20_like, seed):
    X = _cell_of_many_windows(coil20_like, seed)
    exact = SangerPCA(8, solver="exact").fit(X)
    rand = SangerPCA(8, solver="randomized", random_state=seed).fit(X)
    assert rand.solver_ == "randomized" and rand.components_.dtype == np.float32
    cos = abs_cos(rand.components_.astype(np.float64), exact.components_.astype(np.float64))
    # every component to |cos| >= 1 - 1e-4 (measured over 5 seeds: 1 - 1.8e-5 at worst),
    # the variances to 1e-4 (measured: 2.1e-5 at worst)
    assert cos.min() >= 1 - 1e-4, 1 - cos
    np.testing.assert_allclose(rand.explained_variance_, exact.explained_variance_, rtol=1e-4)
    # the projections span the same subspace: equal reconstruction errors
    np.testing.assert_allclose(rand.reconstruction_error(X).mean(),
                               exact.reconstruction_error(X).mean(), rtol=1e-3)


def test_auto_solver_is_exact_for_small_cells_and_randomized_for_large_ones():
    from vplnet.nets._sanger import _auto_solver

    assert _auto_solver(16, 4779, 8) == "exact"  # a paper-scale cell
    assert _auto_solver(120, 1944, 32) == "exact"
    assert _auto_solver(1333, 4779, 8) == "randomized"  # 16,000 windows in 12 cells
    assert _auto_solver(8000, 1944, 32) == "randomized"
    X = np.random.default_rng(0).normal(size=(40, 50))
    small = SangerPCA(3, solver="auto").fit(X)
    assert small.solver_ == "exact"
    np.testing.assert_array_equal(small.components_,
                                  SangerPCA(3, solver="exact").fit(X).components_)
