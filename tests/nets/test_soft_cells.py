"""cell_assignment="soft": every cell's expert, mixed by how well its PCA net reconstructs
the window; gold loop over the public nets, limits, model files."""

import numpy as np
import pytest

from vplnet import VPLClassifier, make_classifier
from vplnet.data import make_hand_camera_set
from vplnet.io import load_model, save_model


def _gold(model, X):
    """The mixture from the nets' public parts, one cell at a time (float64)."""
    F = model.describe(X).astype(np.float64)
    pk = model._packed[np.dtype(np.float64)]
    q_max = pk.comps.shape[1]
    err, ys = [], []
    for c, (pca, llm) in enumerate(zip(model.pca_nets_, model.llm_nets_)):
        P = np.zeros((len(F), q_max))
        if pca is not None:
            P[:, :pca.n_components_] = pca.transform(F)
            err.append(pca.reconstruction_error(F))
        else:
            err.append(((F - pk.means[c]) ** 2).sum(axis=1))
        ys.append(llm.predict(P))
    E = np.stack(err, axis=1)
    W = np.exp(-(E - E.min(axis=1, keepdims=True)) / model._cell_tau)
    W /= W.sum(axis=1, keepdims=True)
    return np.einsum("nc,cnk->nk", W, np.stack(ys))


def test_soft_channels_are_the_mixture_of_the_cells_experts(coil20_like, seed):
    X, obj = coil20_like["X"], coil20_like["object"]
    train = coil20_like["pose"] % 4 == 0
    model = VPLClassifier(6, 5, 3, llm_mode="soft", cell_assignment="soft",
                          random_state=seed).fit(X[train], obj[train])
    Xt = X[~train][::9].astype(np.float64)
    np.testing.assert_allclose(model.channel_outputs(Xt), _gold(model, Xt), rtol=1e-6,
                               atol=1e-8)
    # the scale: cell_softness x the mean squared distance to the best cell's mean
    Ftr = X[train].astype(np.float64)
    cells, _ = model.features(Ftr)
    d2 = ((Ftr - model._packed[np.dtype(np.float64)].means[cells]) ** 2).sum(axis=1)
    assert model._cell_tau == pytest.approx(0.2 * d2.mean(), rel=1e-9)
    # features and reconstruction_error use the best-reconstructing cell
    ref = VPLClassifier(6, 5, 3, llm_mode="soft", cell_assignment="reconstruction",
                        random_state=seed).fit(X[train], obj[train])
    np.testing.assert_array_equal(model.features(Xt)[0], ref.features(Xt)[0])


def test_a_tiny_softness_is_the_reconstruction_assignment(seed):
    d = make_hand_camera_set(30, 15, random_state=seed)
    kw = dict(n_vq=4, n_pca=6, n_llm=3, random_state=seed)
    soft = make_classifier("recommended", cell_assignment="soft", cell_softness=1e-9, **kw)
    hard = make_classifier("recommended", cell_assignment="reconstruction", **kw)
    soft.fit(d.X, d.targets)
    hard.fit(d.X, d.targets)
    np.testing.assert_allclose(soft.channel_outputs(d.X), hard.channel_outputs(d.X),
                               atol=1e-6)


def test_soft_model_files_round_trip(tmp_path, seed):
    d = make_hand_camera_set(30, 15, random_state=seed)
    model = make_classifier("recommended", cell_assignment="soft", n_vq=4, n_pca=6, n_llm=3,
                            random_state=seed).fit(d.X, d.targets)
    back = load_model(save_model(model, tmp_path / "soft.npz"))
    assert back._cell_tau == model._cell_tau
    np.testing.assert_array_equal(back.channel_outputs(d.X), model.channel_outputs(d.X))
    np.testing.assert_array_equal(back.predict(d.X), model.predict(d.X))


def test_cell_softness_is_validated():
    d = make_hand_camera_set(10, 5, random_state=0)
    with pytest.raises(ValueError, match="cell_softness"):
        VPLClassifier(2, 2, 2, cell_assignment="soft", cell_softness=0).fit(
            d.X, d.targets[:, 0])
