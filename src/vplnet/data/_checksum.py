"""The fingerprint of training data: a sha256 of the windows and their targets.

A model file (:func:`vplnet.io.save_model`) and a sweep's results keep it, so that a later
reader can tell whether two were made from the same data.
"""

import hashlib
from collections.abc import Iterator

import numpy as np

__all__ = ["data_checksum"]


def data_checksum(X, y=None, *, n_rows=None):
    """sha256 of training data: the bytes, shape and dtype of ``X`` (and ``y``).

    Parameters
    ----------
    X : array-like, or an iterator of 2-D arrays
        The windows; or their row blocks in order (e.g. the ``X`` parts of
        :meth:`vplnet.data.ImageSet.iter_batches`), for data that do not fit in memory:
        the checksum is then that of the blocks stacked.
    y : array-like, optional
        The labels or target table; object arrays (e.g. tables of str) are hashed as
        their ``str`` values.
    n_rows : int, required when ``X`` is an iterator
        The total number of rows of the blocks (the hash starts with the shape).

    Returns
    -------
    checksum : str
        64 hexadecimal digits.  The same data in the same dtype and shape gives the same
        checksum, in any memory layout.

    Raises
    ------
    ValueError
        Blocks without ``n_rows``, blocks of different widths or dtypes, or blocks whose
        rows do not add up to ``n_rows``.
    """
    h = hashlib.sha256(b"vplnet-data-checksum-1\n")
    if isinstance(X, Iterator):
        _update_blocks(h, "X", X, n_rows)
    else:
        _update(h, "X", X)
    _update(h, "y", y)
    return h.hexdigest()


def _as_bytes_array(a):
    a = np.asarray(a)
    if a.dtype.hasobject:
        a = np.vectorize(lambda v: "" if v is None else str(v), otypes=[str])(a) \
            if a.size else a.astype(str)
    return np.ascontiguousarray(a)


def _update(h, name, a):
    if a is None:
        h.update(f"{name}:none\n".encode())
        return
    a = _as_bytes_array(a)
    h.update(f"{name}:{a.dtype.str}:{list(a.shape)}\n".encode())
    h.update(a.tobytes())


def _update_blocks(h, name, blocks, n_rows):
    if n_rows is None:
        raise ValueError("data_checksum of row blocks needs n_rows (the total number of rows).")
    first = None
    seen = 0
    for block in blocks:
        block = _as_bytes_array(block)
        if block.ndim != 2:
            raise ValueError(f"data_checksum: a block has shape {block.shape}; expected 2-D.")
        if first is None:
            first = block
            h.update(f"{name}:{block.dtype.str}:{[int(n_rows), block.shape[1]]}\n".encode())
        elif block.shape[1] != first.shape[1] or block.dtype != first.dtype:
            raise ValueError(
                f"data_checksum: a block of {block.shape[1]} columns ({block.dtype}) after "
                f"blocks of {first.shape[1]} ({first.dtype}); all blocks must match.")
        h.update(block.tobytes())
        seen += len(block)
    if first is None or seen != n_rows:
        raise ValueError(f"data_checksum: the blocks hold {seen} rows; n_rows={n_rows}.")
