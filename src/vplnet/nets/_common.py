"""Small numerical helpers shared by the nets.  Prior validation is assumed."""

import numpy as np
import scipy.linalg


# Training data of up to this many values (8 MB in float64) are fitted in float64 through
# the gold-tested paths, as the paper-scale fits always were; larger data in their own dtype,
# without a float64 copy (AEVQuantizer, VPLClassifier.fit)
SMALL_DATA = 2**20


def squared_distances(X, centres, centres_sq=None):
    """Squared Euclidean distances, shape (n_samples, n_centres), in X's dtype.

    Computed as ``||c||^2 - 2 x.c + ||x||^2`` with one matrix product, clipped
    at 0 against round-off.
    """
    centres = centres.astype(X.dtype, copy=False)
    if centres_sq is None:
        centres_sq = np.einsum("ij,ij->i", centres, centres)
    d = X @ centres.T
    d *= -2.0
    d += centres_sq.astype(X.dtype, copy=False)
    d += np.einsum("ij,ij->i", X, X)[:, None]
    np.maximum(d, 0.0, out=d)
    return d


def best_matches(X, centres, norm_sum):
    """``(labels, distortion)``: the nearest centre of every row of ``X`` and the sum of
    the squared distances to it (float64), from one matrix product in ``X``'s dtype.

    The argmin runs over ``||c||^2 - 2 x.c``: the rows' own squared norms are the same
    for every centre, so only their sum ``norm_sum`` (:func:`squared_norm_sum`) enters,
    in float64.
    """
    centres = centres.astype(X.dtype, copy=False)
    score = X @ centres.T
    score *= -2.0
    score += np.einsum("ij,ij->i", centres, centres).astype(X.dtype, copy=False)
    labels = np.argmin(score, axis=1)
    best = np.take_along_axis(score, labels[:, None], axis=1)
    return labels, float(best.sum(dtype=np.float64)) + norm_sum


def squared_norm_sum(X, block=4096):
    """``sum ||x||^2`` over the rows of ``X``, accumulated in float64, in blocks."""
    return float(sum(np.einsum("ij,ij->", X[i:i + block], X[i:i + block], dtype=np.float64)
                     for i in range(0, len(X), block)))


def argmin_random_ties(d, rng):
    """Row-wise argmin of ``d``, an exact tie broken by chance (the paper's rule).

    Parameters
    ----------
    d : ndarray of shape (n_samples, n_centres)
    rng : numpy.random.Generator
    """
    best = np.argmin(d, axis=1)
    if d.shape[1] < 2 or d.shape[0] == 0:
        return best
    is_min = d == d[np.arange(d.shape[0]), best][:, None]
    tied = np.flatnonzero(is_min.sum(axis=1) > 1)
    for row in tied:  # exact ties are extremely rare: a Python loop is fine
        best[row] = rng.choice(np.flatnonzero(is_min[row]))
    return best


def orient_rows(W, rtol=1e-9):
    """``W`` with every row's sign fixed so that its largest-magnitude entry is positive.

    An eigenvector's or singular vector's sign is arbitrary, and which one LAPACK returns
    depends on the BLAS kernel the CPU gets (OpenBLAS picks its kernels by CPU): with a
    convention, every later step -- a random jump drawn in these coordinates, a bounding
    box, an LLM centre -- is the same on every machine.  The deciding entry is the first
    one within ``rtol`` of the row's largest magnitude, so a last-bit difference between
    two near-equal entries cannot change which one decides.
    """
    W = np.asarray(W)
    if W.size == 0:
        return W
    mag = np.abs(W)
    top = mag.max(axis=1, keepdims=True)
    cols = np.argmax(mag >= top * (1.0 - rtol), axis=1)
    signs = np.sign(W[np.arange(len(W)), cols])
    signs[signs == 0] = 1
    return W * signs[:, None].astype(W.dtype, copy=False)


def span_coordinates(X, rtol=1e-12):
    """An orthonormal basis of the row span of ``X`` and the coordinates in it.

    Returns ``(Z, B)`` with ``X ~= Z @ B``, ``B`` of shape (r, n_features)
    with orthonormal rows and ``Z`` of shape (n_samples, r).  Computed from the
    Gram matrix ``X X^T = U L U^T`` (``Z = U L^(1/2)``, ``B = L^(-1/2) U^T X``,
    directions with ``L < rtol * L_max`` dropped) -- an n x n problem, ~20x
    faster than a QR decomposition of ``X^T`` for 190 windows of 4779 pixels.
    Used when ``n_samples < n_features``: every online rule of VPL moves its
    weights only within the span of the data it sees, so running it on ``Z``
    is the same arithmetic as on ``X``, at ``r / n_features`` of the cost.
    """
    X = np.asarray(X, dtype=np.float64)
    evals, U = scipy.linalg.eigh(X @ X.T, check_finite=False)
    keep = evals > rtol * max(evals[-1], np.finfo(np.float64).tiny)
    evals, U = evals[keep][::-1], U[:, keep][:, ::-1]
    U = orient_rows(U.T).T  # a sign convention: the same coordinates on every CPU
    root = np.sqrt(evals)
    Z = U * root
    B = (U.T @ X) / root[:, None]
    return np.ascontiguousarray(Z), np.ascontiguousarray(B)
