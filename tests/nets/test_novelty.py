"""The VPL's novelty score: its cells read as a mixture of probabilistic PCA (Tipping &
Bishop), checked against a direct computation of every cell's Gaussian density."""

import numpy as np
import pytest
from scipy.special import logsumexp
from scipy.stats import multivariate_normal

from vplnet import HandCameraClassifier, VPLClassifier
from vplnet.io import load_model, save_model


def _blobs(seed=0, n=40, d=6):
    rng = np.random.default_rng(seed)
    centres = np.eye(3, d) * 8
    X = np.concatenate([c + rng.normal(size=(n, d)) * rng.uniform(0.3, 2.0, d) for c in centres])
    y = np.repeat(np.arange(3), n)
    return X, y


def _gold(model, X, Xtrain):
    """Every cell's log-density by scipy, from the cell's own training windows: mean, the
    PCA net's components and variances, and the residual variance per discarded
    dimension (total variance less the retained ones, over d - q, times the degrees of
    freedom correction (n - 1) / (n - 1 - q))."""
    cells = model.quantizer_.predict(Xtrain)
    d = X.shape[1]
    out = np.empty((len(X), model.n_cells_))
    for c in range(model.n_cells_):
        Xc = Xtrain[cells == c]
        pca = model.pca_nets_[c]
        m = Xc.mean(axis=0)
        U = pca.components_
        lam = (((Xc - m) @ U.T) ** 2).sum(axis=0) / (len(Xc) - 1)
        total = ((Xc - m) ** 2).sum() / (len(Xc) - 1)
        q = len(lam)
        s2 = (total - lam.sum()) / (d - q) * (len(Xc) - 1) / (len(Xc) - 1 - q)
        cov = U.T @ np.diag(lam) @ U + s2 * (np.eye(d) - U.T @ U)
        out[:, c] = multivariate_normal(m, cov).logpdf(X)
    return out


@pytest.mark.parametrize("n_pca", [1, 3])
def test_cell_log_likelihoods_match_the_gaussian_of_each_cell(n_pca):
    X, y = _blobs()
    model = VPLClassifier(n_vq=3, n_pca=n_pca, n_llm=2, random_state=0).fit(X, y)
    assert model.n_cells_ == 3
    Xt = np.random.default_rng(5).normal(size=(25, 6)) * 3 + 2
    L = model.cell_log_likelihoods(Xt)
    np.testing.assert_allclose(L, _gold(model, Xt, X), rtol=1e-9, atol=1e-9)
    # the score: minus the log of the mixture with the cells' shares as priors, per feature
    prior = model.cell_sizes_ / model.cell_sizes_.sum()
    gold = -logsumexp(_gold(model, Xt, X) + np.log(prior), axis=1) / 6
    np.testing.assert_allclose(model.novelty_score(Xt), gold, rtol=1e-9)


def test_novelty_score_is_higher_far_from_the_training_windows():
    X, y = _blobs()
    model = VPLClassifier(n_vq=3, n_pca=2, n_llm=2, random_state=0).fit(X, y)
    near = _blobs(seed=1)[0]
    far = near + 6.0
    assert np.median(model.novelty_score(far)) > np.median(model.novelty_score(near)) + 1
    # a window inside a cell's plane is less novel than one as far off the plane
    c = 0
    pca, m = model.pca_nets_[c], model.pca_nets_[c].mean_
    normal = np.linalg.svd(np.c_[pca.components_.T, np.eye(6)[:, :1]], full_matrices=True)[0][:, -1]
    along = m + 2.0 * pca.components_[0] * np.sqrt(pca.explained_variance_[0])
    off = m + 2.0 * normal * np.linalg.norm(along - m)
    s = model.novelty_score(np.array([along, off]))
    assert s[0] < s[1]


def test_novelty_score_of_a_hand_camera_model_survives_its_model_file(tmp_path):
    X, y = _blobs()
    Y = np.full((len(X), 3), "", dtype=object)
    Y[:, 0] = np.array(["left", "right", "up"], dtype=object)[y]
    model = HandCameraClassifier(n_vq=4, n_pca=2, n_llm=2, random_state=0).fit(X, Y)
    save_model(model, tmp_path / "m.npz")
    back = load_model(tmp_path / "m.npz")
    np.testing.assert_array_equal(back.cell_variances_, model.cell_variances_)
    np.testing.assert_array_equal(back.novelty_score(X), model.novelty_score(X))


def test_an_old_model_file_without_variances_refuses_with_what_to_do(tmp_path):
    X, y = _blobs()
    model = VPLClassifier(n_vq=3, n_pca=2, n_llm=2, random_state=0).fit(X, y)
    del model.cell_variances_  # as a model read from a file written before they were kept
    with pytest.raises(ValueError, match=r"no cell_variances_.*vplnet train.*--calibrate"):
        model.novelty_score(X)


def test_cells_with_no_more_windows_than_components_take_the_pooled_residual_variance():
    X, y = _blobs()
    X = np.r_[X, np.full((3, 6), 30.0) + np.eye(3, 6)]  # a far cell of three windows
    y = np.r_[y, [0, 0, 0]]
    model = VPLClassifier(n_vq=2, n_pca=2, n_llm=2, vq_algorithm="wta",
                          random_state=0).fit(X, y)
    np.testing.assert_array_equal(np.sort(model.cell_sizes_), [3, 120])
    small, big = np.argsort(model.cell_sizes_)
    _lam, s2, q = model._ppca_parameters()
    assert q[small] == 2  # its three windows span its plane: no residual of its own
    d = X.shape[1]
    n = model.cell_sizes_[big]
    own = ((model.cell_variances_[big] - model.pca_nets_[big].explained_variance_.sum())
           / (d - 2) * (n - 1) / (n - 3))
    np.testing.assert_allclose(s2, [own, own])
    assert np.isfinite(model.novelty_score(X)).all()
