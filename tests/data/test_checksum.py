"""vplnet.data.data_checksum: the training data's fingerprint that model files keep."""

import numpy as np
import pytest

from vplnet.data import data_checksum


def test_data_checksum():
    X = np.arange(12.0).reshape(3, 4)
    assert data_checksum(X) == data_checksum(np.asfortranarray(X))
    assert data_checksum(X) != data_checksum(X.astype(np.float32))
    assert data_checksum(X) != data_checksum(X.reshape(4, 3))
    assert data_checksum(X, [1, 2, 3]) != data_checksum(X, [1, 2, 4]) != data_checksum(X)
    table = np.array([["a", "", None]], dtype=object)
    assert data_checksum(X[:1], table) == data_checksum(X[:1], [["a", "", ""]])


def test_data_checksum_of_row_blocks_is_that_of_the_stack():
    rng = np.random.default_rng(0)
    X = rng.random((23, 7)).astype(np.float32)
    y = np.array([["left", "", ""]] * 23, dtype=object)
    blocks = iter([X[:5], X[5:6], X[6:]])
    assert data_checksum(blocks, y, n_rows=23) == data_checksum(X, y)
    assert data_checksum(iter([X]), y, n_rows=23) != data_checksum(X[:22], y[:22])
    with pytest.raises(ValueError, match="needs n_rows"):
        data_checksum(iter([X]), y)
    with pytest.raises(ValueError, match="the blocks hold 23 rows; n_rows=24"):
        data_checksum(iter([X]), y, n_rows=24)
    with pytest.raises(ValueError, match="all blocks must match"):
        data_checksum(iter([X, X.astype(np.float64)]), n_rows=46)
