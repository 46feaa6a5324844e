"""cell_assignment="reconstruction": the cell whose PCA net reconstructs a window best."""

import numpy as np
import pytest

from vplnet import HandCameraClassifier, VPLClassifier
from vplnet.data import make_hand_camera_set


def test_the_chosen_cell_has_the_smallest_reconstruction_error(coil20_like, seed):
    X, obj = coil20_like["X"], coil20_like["object"]
    train = coil20_like["pose"] % 4 == 0
    model = VPLClassifier(8, 5, 6, cell_assignment="reconstruction", random_state=seed)
    model.fit(X[train], obj[train])
    Xt = X[~train][::7].astype(np.float64)
    # gold: every cell's residual from its own mean and components, one window at a time
    err = np.empty((len(Xt), model.n_cells_))
    for c, pca in enumerate(model.pca_nets_):
        if pca is None:
            mean = model._packed[np.dtype(np.float64)].means[c]
            err[:, c] = ((Xt - mean) ** 2).sum(axis=1)
        else:
            err[:, c] = pca.reconstruction_error(Xt)
    cells, P = model.features(Xt)
    np.testing.assert_array_equal(cells, err.argmin(axis=1))
    for i, c in enumerate(cells):
        pca = model.pca_nets_[c]
        np.testing.assert_allclose(P[i, :pca.n_components_], pca.transform(Xt[i:i + 1])[0],
                                   atol=1e-9)
    np.testing.assert_allclose(model.reconstruction_error(Xt), err.min(axis=1), rtol=1e-7,
                               atol=1e-9)
    # float32 windows choose the same cells but for near-ties
    cells32, _ = model.features(Xt.astype(np.float32))
    assert (cells32 == cells).mean() >= 0.99


def test_reconstruction_assignment_is_more_accurate_on_coil20(coil20, seed):
    # COIL-20 every 4th pose for training, the other 1080 for testing (32 x 32).  Seeds 0-11
    # measured: reconstruction min 0.974, always above nearest (by 0.009 at the least, 0.013
    # median; nearest 0.959-0.969).
    X, obj, pose = coil20["X"], coil20["object"], coil20["pose"]
    train = pose % 4 == 0
    kw = dict(n_vq=12, n_pca=8, n_llm=20, random_state=seed)
    nearest = VPLClassifier(**kw).fit(X[train], obj[train]).score(X[~train], obj[~train])
    recon = VPLClassifier(**kw, cell_assignment="reconstruction").fit(X[train], obj[train])
    assert recon.score(X[~train], obj[~train]) >= max(0.965, nearest)


def test_bad_value_and_nan_are_named():
    data = make_hand_camera_set(12, 10, random_state=0)
    with pytest.raises(ValueError, match="cell_assignment"):
        HandCameraClassifier(2, 2, 2, cell_assignment="closest").fit(data.X, data.targets)
    model = HandCameraClassifier(2, 2, 2, cell_assignment="reconstruction", random_state=0)
    model.fit(data.X, data.targets)
    X = data.X[:3].copy()
    X[1, 5] = np.nan
    with pytest.raises(ValueError, match="NaN or infinity .* at row 1"):
        model.predict(X)
