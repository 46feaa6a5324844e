"""train_shifts: training on shifted copies of the windows (beyond the paper)."""

import numpy as np
import pytest

from vplnet import HandCameraClassifier, VPLClassifier


def _shift(X, dy, dx, shape=(32, 32), pad=3):
    h, w = shape
    im = np.pad(X.reshape(-1, h, w), ((0, 0), (pad, pad), (pad, pad)), mode="edge")
    return im[:, pad + dy:pad + dy + h, pad + dx:pad + dx + w].reshape(len(X), -1)


def test_shifted_copies_are_the_windows_moved_by_whole_pixels():
    X = np.arange(24, dtype=float).reshape(2, 12)
    m = VPLClassifier(2, 1, 1, train_shifts=2, window_shape=(3, 4))
    Xa, Ya = m._with_shifts(X, np.eye(2))
    assert Xa.shape == (2 * 9, 12) and Ya.shape == (18, 2)
    np.testing.assert_array_equal(Xa[:2], X)
    expected = [_shift(X, dy, dx, (3, 4)) for d in (1, 2)
                for dy, dx in ((d, 0), (-d, 0), (0, d), (0, -d))]
    np.testing.assert_array_equal(Xa[2:], np.concatenate(expected))
    np.testing.assert_array_equal(Ya, np.tile(np.eye(2), (9, 1)))


def test_train_shifts_recognise_shifted_views(coil20, seed):
    # COIL-20 every 4th pose for training; the other poses shifted by 2 pixels for testing.
    # Seeds 0-2 measured: without shifts 0.836 / 0.839 / 0.848, train_shifts=2 0.940 / 0.937
    # / 0.936 (centred test views: 0.967 -> 0.952).
    X, obj, pose = coil20["X"], coil20["object"], coil20["pose"]
    train = pose % 4 == 0
    Xte, yte = X[~train], obj[~train]
    moves = [(2, 0), (-2, 0), (0, 2), (0, -2)]
    Xs = np.concatenate([_shift(Xte[i::4], dy, dx) for i, (dy, dx) in enumerate(moves)])
    ys = np.concatenate([yte[i::4] for i in range(4)])
    plain = VPLClassifier(12, 8, 20, random_state=seed).fit(X[train], obj[train])
    shifted = VPLClassifier(12, 8, 20, train_shifts=2, window_shape=(32, 32),
                            random_state=seed).fit(X[train], obj[train])
    assert shifted.score(Xs, ys) >= plain.score(Xs, ys) + 0.05
    assert shifted.score(Xte, yte) >= 0.93
    assert shifted.cell_sizes_.sum() == 9 * train.sum()


def test_bad_window_shape_is_named():
    X = np.random.default_rng(0).random((6, 10))
    Y = [["left", "", ""], ["right", "", ""]] * 3
    with pytest.raises(ValueError, match=r"window_shape=\(59, 81\) should be \(height, width\) "
                                         "with height \\* width = 10"):
        HandCameraClassifier(2, 1, 1, train_shifts=1).fit(X, Y)
