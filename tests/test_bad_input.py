"""A user's mistake gives a clear ValueError that names the problem."""

import numpy as np
import pytest

from vplnet import AEVQuantizer, HandCameraClassifier, LocalLinearMap, SangerPCA, VPLClassifier


def data(n=30, d=5, seed=0):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, d)), rng.integers(0, 3, n)


@pytest.mark.parametrize("value, word", [(np.nan, "NaN"), (np.inf, "infinity")])
@pytest.mark.parametrize("make", [
    lambda: AEVQuantizer(3), lambda: SangerPCA(2), lambda: LocalLinearMap(3),
    lambda: VPLClassifier(2, 2, 2),
])
def test_nan_and_inf_in_fit(make, value, word):
    X, y = data()
    X[4, 2] = value
    with pytest.raises(ValueError, match=f"Input X contains {word}"):
        make().fit(X, y)


def test_nan_at_predict():
    X, y = data()
    clf = VPLClassifier(2, 2, 2, random_state=0).fit(X, y)
    X[0, 0] = np.nan
    with pytest.raises(ValueError, match="Input X contains NaN"):
        clf.predict(X)


def test_wrong_feature_count_at_predict():
    X, y = data()
    clf = VPLClassifier(2, 2, 2, random_state=0).fit(X, y)
    with pytest.raises(ValueError, match="X has 4 features, but VPLClassifier is expecting 5"):
        clf.predict(X[:, :4])
    hc = HandCameraClassifier(2, 2, 2, random_state=0).fit(X, y.astype(str))
    with pytest.raises(ValueError, match="X has 6 features, but HandCameraClassifier is expecting 5"):
        hc.predict(np.c_[X, X[:, :1]])


def test_n_vq_larger_than_the_number_of_samples():
    X, y = data(n=7)
    with pytest.raises(ValueError, match=r"n_vq=12 should be <= n_samples=7"):
        VPLClassifier().fit(X, y)


def test_bad_parameter_values_are_named():
    X, y = data()
    with pytest.raises(ValueError, match="'n_pca' parameter of VPLClassifier must be"):
        VPLClassifier(n_pca=0).fit(X, y)
    with pytest.raises(ValueError, match="'pca_solver' parameter of VPLClassifier must be"):
        VPLClassifier(pca_solver="svd").fit(X, y)
    with pytest.raises(ValueError, match="'algorithm' parameter of AEVQuantizer must be"):
        AEVQuantizer(algorithm="kmeans").fit(X)


def test_continuous_target_is_refused():
    X, _ = data()
    with pytest.raises(ValueError, match="Unknown label type"):
        VPLClassifier(2, 2, 2).fit(X, np.linspace(0, 1, len(X)))


def test_gesture_row_that_carries_an_object():
    X, _ = data(n=3)
    with pytest.raises(ValueError, match=r"row 1 carries both a gesture \('left'\) and an object"):
        HandCameraClassifier(1, 1, 1).fit(X, [["right", "", ""], ["left", "cube", ""],
                                              ["", "cube", ""]])


def test_target_length_mismatch():
    X, _ = data(n=4)
    with pytest.raises(ValueError, match="inconsistent numbers of samples"):
        HandCameraClassifier(1, 1, 1).fit(X, ["left", "right"])


def test_inputs_are_not_changed():
    X, y = data()
    X0, y0 = X.copy(), y.copy()
    clf = VPLClassifier(3, 2, 3, random_state=0).fit(X, y)
    clf.predict(X)
    np.testing.assert_array_equal(X, X0)
    np.testing.assert_array_equal(y, y0)
