"""Compiled inner loops of the sequential learning rules.

The three online rules of VPL -- winner-takes-all vector quantisation, Sanger's
rule and the Local Linear Map output rule -- update the model after every
single sample, so they cannot be vectorised over samples.  Per step, a numpy
loop costs 57 us (WTA) and 70 us (GHA) on 4779-pixel windows and 9-15 us in
the 190-dimensional span coordinates the nets actually use; these kernels take
35-39 us and 1.1 us (``benchmarks/bench_training.py``, section kernels): 8-13x
where the nets spend their time.
Each kernel is tested against a plain numpy "gold" loop in
``tests/nets/test_kernels.py``.

(Over 600 lines: every compiled kernel of the nets in one module, so that numba's cache and
the gold tests have one place; split, each part would be a list of unrelated loops.)

Prior validation of all arguments is assumed: C-contiguous float64 arrays
(the inference kernels and the large-data training kernels ``wta_pass_direct`` and
``cell_sums``: float32 or float64, the data and the nodes in one dtype), indices in range.
The kernels update their array arguments in place.
"""

import numba
import numpy as np

_jit = numba.njit(cache=True, nogil=True)


@_jit
def wta_pass(Z, C, res_scale, res_norm2, order, lr, wins, dist_sum, conscience):
    """One pass of winner-takes-all learning over ``Z[order]``.

    Nodes live in full space as ``w_i = B^T C_i + res_scale_i * r_i`` where the
    rows of ``B`` span the data and ``r_i`` is orthogonal to them (see
    ``_aev.py``); only ``C`` and the scalar residual scale change here:
    ``||x - w_i||^2 = ||z - C_i||^2 + res_scale_i^2 ||r_i||^2``.

    Parameters
    ----------
    Z : ndarray of shape (n_samples, n_coords)
        Data in span coordinates.
    C : ndarray of shape (n_nodes, n_coords)
        Node coordinates, updated in place: ``C_k += lr (z - C_k)``.
    res_scale : ndarray of shape (n_nodes,)
        Scale of each node's out-of-span residual, multiplied by ``1 - lr``
        whenever the node wins (the residual shrinks with the move towards z).
    res_norm2 : ndarray of shape (n_nodes,)
        Squared norm of each unscaled residual.
    order : ndarray of shape (n_steps,) of int64
        Sample indices in presentation order.
    lr : float
        Learning rate of this pass.
    wins : ndarray of shape (n_nodes,) of int64
        Win counts, incremented in place.
    dist_sum : ndarray of shape (n_nodes,)
        Sum of squared winner distances (before the update), in place.
    conscience : ndarray of shape (n_nodes,)
        FSCL conscience factors ``u_i``; empty for plain WTA.  With FSCL the
        winner minimises ``u_i ||x - w_i||^2`` and ``u_k += 1``.
    """
    n_nodes, n_coords = C.shape
    use_conscience = conscience.shape[0] == n_nodes
    for s in range(order.shape[0]):
        z = Z[order[s]]
        best = 0
        best_score = np.inf
        best_dist = 0.0
        for i in range(n_nodes):
            d = res_scale[i] * res_scale[i] * res_norm2[i]
            for j in range(n_coords):
                t = z[j] - C[i, j]
                d += t * t
            score = d * conscience[i] if use_conscience else d
            if score < best_score:
                best_score = score
                best_dist = d
                best = i
        wins[best] += 1
        dist_sum[best] += best_dist
        if use_conscience:
            conscience[best] += 1.0
        for j in range(n_coords):
            C[best, j] += lr * (z[j] - C[best, j])
        res_scale[best] *= 1.0 - lr


@numba.njit(cache=True, nogil=True, fastmath=True)
def wta_pass_direct(X, C, order, lr, wins, dist_sum, conscience):
    """:func:`wta_pass` for nodes in feature space (no span, no residual), in ``X``'s dtype.

    The same rule, step for step, but the sums over a sample's features may be
    reassociated (fast-math: vectorised), so the distances can differ from
    :func:`wta_pass`'s in the last bits, and ``X`` and ``C`` may be float32 (both
    in one dtype) -- the large-data path of :class:`~vplnet.nets.AEVQuantizer`, which
    thus never copies the windows.  ``dist_sum`` is accumulated in float64.
    """
    n_nodes, n_feat = C.shape
    use_conscience = conscience.shape[0] == n_nodes
    zero = C[0, 0] - C[0, 0]
    rate = zero + lr
    for s in range(order.shape[0]):
        x = X[order[s]]
        best = 0
        best_score = np.inf
        best_dist = 0.0
        for i in range(n_nodes):
            acc = zero
            c = C[i]
            for j in range(n_feat):
                t = x[j] - c[j]
                acc += t * t
            d = float(acc)
            score = d * conscience[i] if use_conscience else d
            if score < best_score:
                best_score = score
                best_dist = d
                best = i
        wins[best] += 1
        dist_sum[best] += best_dist
        if use_conscience:
            conscience[best] += 1.0
        c = C[best]
        for j in range(n_feat):
            c[j] += rate * (x[j] - c[j])


_SUM_CHUNKS = 16  # row chunks of cell_sums: a fixed number, so the result is the same on
                  # any number of threads


@numba.njit(cache=True, nogil=True, parallel=True)
def cell_sums(X, labels, n_cells):
    """Per-cell sums of the rows of ``X`` (float32 or float64), accumulated in float64.

    ``X``'s rows go in ``_SUM_CHUNKS`` chunks, in parallel, each into its own
    accumulator, then the chunks' sums are added in chunk order: one pass over ``X``
    at memory speed, without a copy, and a result that does not depend on the
    thread count.
    """
    n, d = X.shape
    partial = np.zeros((_SUM_CHUNKS, n_cells, d))
    for b in numba.prange(_SUM_CHUNKS):
        acc = partial[b]
        for i in range(b * n // _SUM_CHUNKS, (b + 1) * n // _SUM_CHUNKS):
            row = X[i]
            out = acc[labels[i]]
            for j in range(d):
                out[j] += row[j]
    sums = np.zeros((n_cells, d))
    for b in range(_SUM_CHUNKS):
        sums += partial[b]
    return sums


@_jit
def gha_pass(Z, W, order, eta0, t0, tau):
    """One pass of Sanger's rule (GHA) over centred samples ``Z[order]``.

    ``dW = eta_t (y x^T - LT[y y^T] W)`` with ``y = W x``, written row by row
    as ``dW_j = eta_t y_j (x - sum_{k<=j} y_k W_k)`` with the old rows, and
    ``eta_t = eta0 / (1 + t / tau)`` for the global sample counter ``t``
    starting at ``t0``.  Returns the counter after the pass.
    """
    q, d = W.shape
    y = np.empty(q)
    r = np.empty(d)
    t = t0
    for s in range(order.shape[0]):
        x = Z[order[s]]
        eta = eta0 / (1.0 + t / tau)
        for i in range(q):
            acc = 0.0
            for j in range(d):
                acc += W[i, j] * x[j]
            y[i] = acc
        for j in range(d):
            r[j] = x[j]
        for i in range(q):
            yi = y[i]
            for j in range(d):
                r[j] -= yi * W[i, j]
            g = eta * yi
            for j in range(d):
                W[i, j] += g * r[j]
        t += 1
    return t


@_jit
def llm_wta_pass(X, Y, centres, outputs, jacobians, order, eps_out, eps_a, delta):
    """One pass of the winner-take-all LLM output rule with fixed centres.

    For the nearest centre k: ``e = y* - (w_k^out + A_k (x - w_k^in))``,
    ``w_k^out += eps_out e`` and
    ``A_k += eps_a e (x - w_k^in)^T / (||x - w_k^in||^2 + delta)``.
    """
    n_nodes, d = centres.shape
    n_out = outputs.shape[1]
    dx = np.empty(d)
    e = np.empty(n_out)
    for s in range(order.shape[0]):
        x = X[order[s]]
        k = 0
        best = np.inf
        for i in range(n_nodes):
            dd = 0.0
            for j in range(d):
                t = x[j] - centres[i, j]
                dd += t * t
            if dd < best:
                best = dd
                k = i
        for j in range(d):
            dx[j] = x[j] - centres[k, j]
        for c in range(n_out):
            acc = outputs[k, c]
            for j in range(d):
                acc += jacobians[k, c, j] * dx[j]
            e[c] = Y[order[s], c] - acc
        for c in range(n_out):
            outputs[k, c] += eps_out * e[c]
        if best + delta > 0.0:
            g = eps_a / (best + delta)
            for c in range(n_out):
                for j in range(d):
                    jacobians[k, c, j] += g * e[c] * dx[j]


@_jit
def llm_soft_pass(X, Y, centres, outputs, jacobians, order, eps_out, eps_a, sigma, delta):
    """One pass of the soft-max LLM output rule with fixed centres.

    ``y(x) = sum_i g_i(x) (w_i^out + A_i (x - w_i^in))`` with Gaussian soft-max
    gates of width ``sigma``; every node learns in proportion to its gate,
    the matrices with the step normalised by ``||x - w_i^in||^2 + delta``.
    """
    n_nodes, d = centres.shape
    n_out = outputs.shape[1]
    dx = np.empty((n_nodes, d))
    d2 = np.empty(n_nodes)
    g = np.empty(n_nodes)
    e = np.empty(n_out)
    inv = 1.0 / (2.0 * sigma * sigma)
    for s in range(order.shape[0]):
        x = X[order[s]]
        for i in range(n_nodes):
            dd = 0.0
            for j in range(d):
                t = x[j] - centres[i, j]
                dx[i, j] = t
                dd += t * t
            d2[i] = dd
        m = d2.min()
        total = 0.0
        for i in range(n_nodes):
            g[i] = np.exp(-(d2[i] - m) * inv)
            total += g[i]
        for i in range(n_nodes):
            g[i] /= total
        for c in range(n_out):
            acc = 0.0
            for i in range(n_nodes):
                yi = outputs[i, c]
                for j in range(d):
                    yi += jacobians[i, c, j] * dx[i, j]
                acc += g[i] * yi
            e[c] = Y[order[s], c] - acc
        for i in range(n_nodes):
            gi = g[i]
            for c in range(n_out):
                outputs[i, c] += eps_out * gi * e[c]
            if d2[i] + delta > 0.0:
                h = eps_a * gi / (d2[i] + delta)
                for c in range(n_out):
                    for j in range(d):
                        jacobians[i, c, j] += h * e[c] * dx[i, j]


@_jit
def gha_epochs(Z, W, orders, eta0, t0, tau, tol):
    """Epochs of Sanger's rule, one per row of ``orders``, until the weights settle.

    Runs :func:`gha_pass` over ``Z[orders[e]]`` for each epoch ``e`` and stops
    after the first epoch that changes ``W`` by at most ``tol * ||W||``
    (Frobenius norms).  Returns ``(t, epochs_run, converged)``.
    """
    q, d = W.shape
    W_old = np.empty_like(W)
    t = t0
    for e in range(orders.shape[0]):
        W_old[:, :] = W
        t = gha_pass(Z, W, orders[e], eta0, t, tau)
        change = 0.0
        norm = 0.0
        for i in range(q):
            for j in range(d):
                diff = W[i, j] - W_old[i, j]
                change += diff * diff
                norm += W_old[i, j] * W_old[i, j]
        if change <= tol * tol * norm:
            return t, e + 1, True
    return t, orders.shape[0], False


# -- inference ----------------------------------------------------------------------------
#
# A window meets N_VQ + N_PCA filters: the distances to every reference vector, then the
# projections on its cell's components.  The products go through register-blocked
# micro-kernels, ``_dots4x4`` and ``_dots4x6``: four rows against four (six) filters, 16 (24)
# accumulators, so each load of a row serves four (six) filters and each load of a filter
# four rows (a one-row scalar product loads twice per multiply-add and is bound by the cache,
# not the arithmetic; the numba kernel of 8 rows x 1 filter before this took 1.7 x as long,
# benchmarks/bench_inference.py and docs/benchmarks.md).  A batch goes
# in tiles of ``_TILE`` rows, the tiles in parallel (a batch of one tile in the calling thread,
# with the same arithmetic): the distances of the tile's rows, their
# best matches, then the rows grouped by cell (a counting sort) so that four rows of one cell
# share every load of its components, then each row's LLM expert -- the tile's rows read from
# memory once and re-read from the cache.  A block short of four rows or filters repeats its
# last one, so every row goes through the same arithmetic wherever it sits: a window's result
# does not depend on the other windows of its batch.

_TILE = 128  # rows per tile: groups of about _TILE / n_cells rows share a cell's components
# fast-math and numpy's error model: a NaN window gives garbage, never an exception (the
# caller checks the distances for finiteness and raises)
_FAST = dict(cache=True, nogil=True, fastmath=True, error_model="numpy")
_fast = numba.njit(**_FAST)


@_fast
def _dots4x4(x0, x1, x2, x3, w0, w1, w2, w3, zero):
    """The 16 scalar products ``x_r . w_c`` (row-major: ``x0.w0, x0.w1, ..., x3.w3``)."""
    a00 = a01 = a02 = a03 = a10 = a11 = a12 = a13 = zero
    a20 = a21 = a22 = a23 = a30 = a31 = a32 = a33 = zero
    for j in range(x0.shape[0]):
        u0, u1, u2, u3 = x0[j], x1[j], x2[j], x3[j]
        v = w0[j]
        a00 += u0 * v
        a10 += u1 * v
        a20 += u2 * v
        a30 += u3 * v
        v = w1[j]
        a01 += u0 * v
        a11 += u1 * v
        a21 += u2 * v
        a31 += u3 * v
        v = w2[j]
        a02 += u0 * v
        a12 += u1 * v
        a22 += u2 * v
        a32 += u3 * v
        v = w3[j]
        a03 += u0 * v
        a13 += u1 * v
        a23 += u2 * v
        a33 += u3 * v
    return (a00, a01, a02, a03, a10, a11, a12, a13,
            a20, a21, a22, a23, a30, a31, a32, a33)


@_fast
def _dots4x6(x0, x1, x2, x3, w0, w1, w2, w3, w4, w5, zero):
    """The 24 scalar products ``x_r . w_c`` (row-major), as :func:`_dots4x4` with six filters:
    10 loads for 24 multiply-adds (the distances, where the filters are the same for all rows)."""
    a00 = a01 = a02 = a03 = a04 = a05 = a10 = a11 = a12 = a13 = a14 = a15 = zero
    a20 = a21 = a22 = a23 = a24 = a25 = a30 = a31 = a32 = a33 = a34 = a35 = zero
    for j in range(x0.shape[0]):
        u0, u1, u2, u3 = x0[j], x1[j], x2[j], x3[j]
        v = w0[j]
        a00 += u0 * v
        a10 += u1 * v
        a20 += u2 * v
        a30 += u3 * v
        v = w1[j]
        a01 += u0 * v
        a11 += u1 * v
        a21 += u2 * v
        a31 += u3 * v
        v = w2[j]
        a02 += u0 * v
        a12 += u1 * v
        a22 += u2 * v
        a32 += u3 * v
        v = w3[j]
        a03 += u0 * v
        a13 += u1 * v
        a23 += u2 * v
        a33 += u3 * v
        v = w4[j]
        a04 += u0 * v
        a14 += u1 * v
        a24 += u2 * v
        a34 += u3 * v
        v = w5[j]
        a05 += u0 * v
        a15 += u1 * v
        a25 += u2 * v
        a35 += u3 * v
    return (a00, a01, a02, a03, a04, a05, a10, a11, a12, a13, a14, a15,
            a20, a21, a22, a23, a24, a25, a30, a31, a32, a33, a34, a35)


@_fast
def _tile_distances(X, rows, m, refs, refs_sq, zero, D):
    """``D[i, c] = ||r_c||^2 - 2 x_i.r_c`` for the ``m`` rows ``rows[:m]`` of ``X``.

    The reference vectors go in blocks of six (:func:`_dots4x6`); a remainder of up to
    four in one block of four, of five in a block of six (the last one repeated).  The
    blocks are the same for every row."""
    n_cells = refs.shape[0]
    n6 = n_cells - n_cells % 6 + (6 if n_cells % 6 > 4 else 0)
    last = n_cells - 1
    for b in range(0, m, 4):
        i = (rows[b], rows[min(b + 1, m - 1)], rows[min(b + 2, m - 1)], rows[min(b + 3, m - 1)])
        x0, x1, x2, x3 = X[i[0]], X[i[1]], X[i[2]], X[i[3]]
        for c0 in range(0, n6, 6):
            c = (c0, min(c0 + 1, last), min(c0 + 2, last), min(c0 + 3, last),
                 min(c0 + 4, last), min(c0 + 5, last))
            a = _dots4x6(x0, x1, x2, x3, refs[c[0]], refs[c[1]], refs[c[2]], refs[c[3]],
                         refs[c[4]], refs[c[5]], zero)
            for r in range(4):
                for k in range(6):
                    D[i[r], c[k]] = refs_sq[c[k]] - 2 * a[6 * r + k]
        if n6 < n_cells:
            c0 = n6
            c = (c0, min(c0 + 1, last), min(c0 + 2, last), min(c0 + 3, last))
            a4 = _dots4x4(x0, x1, x2, x3, refs[c[0]], refs[c[1]], refs[c[2]], refs[c[3]], zero)
            for r in range(4):
                for k in range(4):
                    D[i[r], c[k]] = refs_sq[c[k]] - 2 * a4[4 * r + k]


@_fast
def _group_projections(X, rows, m, cell, comps, bias, zero, P):
    """``P[i] = comps[cell] x_i - bias[cell]`` for the ``m`` rows ``rows[:m]``, all of ``cell``."""
    q = comps.shape[1]
    for b in range(0, m, 4):
        i = (rows[b], rows[min(b + 1, m - 1)], rows[min(b + 2, m - 1)], rows[min(b + 3, m - 1)])
        for k0 in range(0, q, 4):
            k = (k0, min(k0 + 1, q - 1), min(k0 + 2, q - 1), min(k0 + 3, q - 1))
            a = _dots4x4(X[i[0]], X[i[1]], X[i[2]], X[i[3]], comps[cell, k[0]],
                         comps[cell, k[1]], comps[cell, k[2]], comps[cell, k[3]], zero)
            for r in range(4):
                for kk in range(4):
                    P[i[r], k[kk]] = a[4 * r + kk] - bias[cell, k[kk]]


@_fast
def _best_cells(D, i0, i1, cells, tied):
    """``cells[i] = argmin_c D[i, c]`` (the first of exact ties) and ``tied[i]``: was it tied."""
    n_cells = D.shape[1]
    for i in range(i0, i1):
        best = 0
        for c in range(1, n_cells):
            if D[i, c] < D[i, best]:
                best = c
        cells[i] = best
        t = False
        for c in range(best + 1, n_cells):
            if D[i, c] == D[i, best]:
                t = True
        tied[i] = t


@_fast
def _tile_vq_project(X, i0, i1, refs, refs_sq, comps, bias, zero, D, cells, tied, P, rows, count):
    """Distances, best match and projections of the rows ``i0:i1`` (``rows``, ``count``:
    scratch of ``i1 - i0`` and ``n_cells + 1`` entries)."""
    m = i1 - i0
    for r in range(m):
        rows[r] = i0 + r
    _tile_distances(X, rows, m, refs, refs_sq, zero, D)
    _best_cells(D, i0, i1, cells, tied)
    n_cells = refs.shape[0]
    count[:] = 0
    for i in range(i0, i1):  # counting sort of the tile's rows by cell (stable)
        count[cells[i] + 1] += 1
    for c in range(n_cells):
        count[c + 1] += count[c]
    for i in range(i0, i1):
        rows[count[cells[i]]] = i
        count[cells[i]] += 1
    start = 0
    for c in range(n_cells):  # count[c] is now the end of cell c's rows
        if count[c] > start:
            _group_projections(X, rows[start:], count[c] - start, c, comps, bias, zero, P)
        start = count[c]


def vq_project(X, refs, refs_sq, comps, bias, zero, D, cells, P):
    """Distances to the reference vectors, best match and local PCA features, one read of ``X``.

    For every row ``x``: ``D[i, c] = ||r_c||^2 - 2 x.r_c`` (the squared
    distance up to the row's own norm), ``cells[i] = argmin_c D[i, c]`` (the
    first of exact ties; the caller breaks ties by chance), and
    ``P[i] = comps[cells[i]] x - bias[cells[i]]``.  Tiles of ``_TILE`` rows in
    parallel (see above); a batch of one tile runs in the calling thread (a
    parallel start costs more than it brings there, and much more when the
    cores are busy), with the same arithmetic.  Compiled with fast-math, so a NaN in ``X`` gives an
    undefined (but valid) ``cells``: the caller checks ``D`` for finiteness.
    Returns the boolean array ``tied``: rows whose best match was an exact tie.

    Parameters
    ----------
    X : ndarray of shape (n, n_features)
    refs : ndarray of shape (n_cells, n_features)
    refs_sq : ndarray of shape (n_cells,)
    comps : ndarray of shape (n_cells, q, n_features)
    bias : ndarray of shape (n_cells, q)
    zero : scalar of X's dtype (the accumulators' type)
    D : ndarray of shape (n, n_cells), output
    cells : ndarray of shape (n,) of intp, output
    P : ndarray of shape (n, q), output
    """
    X = np.ascontiguousarray(X)  # one compiled layout (sliced and F-ordered inputs copied)
    f = _vq_project_serial if len(X) <= _TILE else _vq_project_parallel
    return f(X, refs, refs_sq, comps, bias, zero, D, cells, P)


@_fast
def _vq_tiles(X, t0, t1, refs, refs_sq, comps, bias, zero, D, cells, tied, P):
    """:func:`_tile_vq_project` on the tiles ``t0:t1``."""
    n = X.shape[0]
    rows = np.empty(_TILE, np.intp)
    count = np.empty(refs.shape[0] + 1, np.intp)
    for t in range(t0, t1):
        i0 = t * _TILE
        _tile_vq_project(X, i0, min(i0 + _TILE, n), refs, refs_sq, comps, bias, zero, D,
                         cells, tied, P, rows, count)


@numba.njit(**_FAST, parallel=True)
def _vq_project_parallel(X, refs, refs_sq, comps, bias, zero, D, cells, P):
    tied = np.empty(X.shape[0], np.bool_)
    for t in numba.prange((X.shape[0] + _TILE - 1) // _TILE):
        _vq_tiles(X, np.int64(t), np.int64(t + 1), refs, refs_sq, comps, bias, zero, D, cells,
                  tied, P)
    return tied


@_fast
def _vq_project_serial(X, refs, refs_sq, comps, bias, zero, D, cells, P):
    tied = np.empty(X.shape[0], np.bool_)
    _vq_tiles(X, np.int64(0), np.int64((X.shape[0] + _TILE - 1) // _TILE), refs, refs_sq,
              comps, bias, zero, D, cells, tied, P)
    return tied


@_fast
def _llm_row(p, c, centres, outputs, jacobians, n_nodes, sigmas, soft, g, y):
    """``y`` = the output of cell ``c``'s LLM expert at features ``p`` (``g``: scratch of
    ``centres.shape[1]`` entries).  Winner-take-all: ``w_k^out + A_k (p - w_k^in)`` of the
    nearest node ``k`` (the first of exact ties); soft: the same maps weighted by the
    Gaussian soft-max gates of the squared distances, width ``sigmas[c]``."""
    q = p.shape[0]
    n_out = y.shape[0]
    m = n_nodes[c]
    for k in range(m):
        d = p[0] - p[0]
        for j in range(q):
            e = p[j] - centres[c, k, j]
            d += e * e
        g[k] = d
    if not soft:
        best = 0
        for k in range(1, m):
            if g[k] < g[best]:
                best = k
        for o in range(n_out):
            a = outputs[c, best, o]
            for j in range(q):
                a += jacobians[c, best, o, j] * (p[j] - centres[c, best, j])
            y[o] = a
        return
    scale = -0.5 / (sigmas[c] * sigmas[c])
    top = g[0] * scale
    for k in range(1, m):
        top = max(top, g[k] * scale)
    total = g[0] - g[0]
    for k in range(m):
        g[k] = np.exp(g[k] * scale - top)
        total += g[k]
    for o in range(n_out):
        y[o] = 0
    for k in range(m):
        h = g[k] / total
        for o in range(n_out):
            a = outputs[c, k, o]
            for j in range(q):
                a += jacobians[c, k, o, j] * (p[j] - centres[c, k, j])
            y[o] += h * a


def vpl_channels(X, refs, refs_sq, comps, bias, centres, outputs, jacobians, n_nodes, sigmas,
                 soft, zero, D, cells, P, Y):
    """:func:`vq_project` and then every row's LLM expert, in the same pass over the tiles.

    ``Y[i]`` = the output of cell ``cells[i]``'s expert at ``P[i]``, as :func:`llm_rows`.
    Returns ``tied`` as :func:`vq_project` (the caller redoes those rows).

    Parameters (beyond :func:`vq_project`'s)
    ----------
    centres : ndarray of shape (n_cells, n_nodes_max, q)
    outputs : ndarray of shape (n_cells, n_nodes_max, n_outputs)
    jacobians : ndarray of shape (n_cells, n_nodes_max, n_outputs, q)
        Every cell's LLM nodes, the first ``n_nodes[c]`` of them in use.
    n_nodes : ndarray of shape (n_cells,) of intp
    sigmas : ndarray of shape (n_cells,)
        Gate widths of the soft mode.
    soft : bool
        Soft-max gating (else winner-take-all).
    Y : ndarray of shape (n, n_outputs), output
    """
    X = np.ascontiguousarray(X)  # one compiled layout (sliced and F-ordered inputs copied)
    f = _vpl_channels_serial if len(X) <= _TILE else _vpl_channels_parallel
    return f(X, refs, refs_sq, comps, bias, centres, outputs, jacobians, n_nodes, sigmas, soft,
             zero, D, cells, P, Y)


@_fast
def _channel_tiles(X, t0, t1, refs, refs_sq, comps, bias, centres, outputs, jacobians, n_nodes,
                   sigmas, soft, zero, D, cells, tied, P, Y):
    """:func:`_vq_tiles` and the LLM experts on the tiles ``t0:t1``, tile by tile."""
    n = X.shape[0]
    g = np.empty(centres.shape[1], P.dtype)
    for t in range(t0, t1):
        _vq_tiles(X, t, t + 1, refs, refs_sq, comps, bias, zero, D, cells, tied, P)
        for i in range(t * _TILE, min((t + 1) * _TILE, n)):
            _llm_row(P[i], cells[i], centres, outputs, jacobians, n_nodes, sigmas, soft, g, Y[i])


@numba.njit(**_FAST, parallel=True)
def _vpl_channels_parallel(X, refs, refs_sq, comps, bias, centres, outputs, jacobians, n_nodes,
                           sigmas, soft, zero, D, cells, P, Y):
    tied = np.empty(X.shape[0], np.bool_)
    for t in numba.prange((X.shape[0] + _TILE - 1) // _TILE):
        _channel_tiles(X, np.int64(t), np.int64(t + 1), refs, refs_sq, comps, bias, centres,
                       outputs, jacobians, n_nodes, sigmas, soft, zero, D, cells, tied, P, Y)
    return tied


@_fast
def _vpl_channels_serial(X, refs, refs_sq, comps, bias, centres, outputs, jacobians, n_nodes,
                         sigmas, soft, zero, D, cells, P, Y):
    tied = np.empty(X.shape[0], np.bool_)
    _channel_tiles(X, np.int64(0), np.int64((X.shape[0] + _TILE - 1) // _TILE), refs, refs_sq,
                   comps, bias, centres, outputs, jacobians, n_nodes, sigmas, soft, zero, D,
                   cells, tied, P, Y)
    return tied


def llm_rows(P, cells, centres, outputs, jacobians, n_nodes, sigmas, soft, Y):
    """``Y[i]`` = the output of cell ``cells[i]``'s LLM expert at ``P[i]``, every row.

    The arrays as in :func:`vpl_channels`; in parallel above one tile of rows.
    """
    f = _llm_rows_serial if len(P) <= _TILE else _llm_rows_parallel
    f(P, cells, centres, outputs, jacobians, n_nodes, sigmas, soft, Y)


@_fast
def _llm_rows_serial(P, cells, centres, outputs, jacobians, n_nodes, sigmas, soft, Y):
    g = np.empty(centres.shape[1], P.dtype)
    for i in range(P.shape[0]):
        _llm_row(P[i], cells[i], centres, outputs, jacobians, n_nodes, sigmas, soft, g, Y[i])


@numba.njit(**_FAST, parallel=True)
def _llm_rows_parallel(P, cells, centres, outputs, jacobians, n_nodes, sigmas, soft, Y):
    for t in numba.prange((P.shape[0] + _TILE - 1) // _TILE):
        g = np.empty(centres.shape[1], P.dtype)
        for i in range(t * _TILE, min((t + 1) * _TILE, P.shape[0])):
            _llm_row(P[i], cells[i], centres, outputs, jacobians, n_nodes, sigmas, soft, g, Y[i])


@_fast
def project_rows(X, rows, cells, comps, bias, zero, P):
    """``P[i] = comps[cells[i]] x_i - bias[cells[i]]`` for ``i`` in ``rows``, with the same
    arithmetic as :func:`vq_project` (rows whose cell was chosen afresh)."""
    one = np.empty(1, np.intp)
    for i in rows:
        one[0] = i
        _group_projections(X, one, 1, cells[i], comps, bias, zero, P)


def recon_cells(G, bias, means_sq, E, cells, P):
    """Cells by reconstruction (``cell_assignment="reconstruction"``) from the products
    ``G = X @ [means; components].T`` (n, n_cells (q + 1)).

    ``E[i, c] = ||m_c||^2 - 2 x.m_c - ||W_c (x - m_c)||^2``, the squared residual of row
    ``x`` in cell ``c`` up to the row's own norm; ``cells[i] = argmin_c E[i, c]`` (the first
    of exact ties), ``P[i] = W_c (x - m_c)`` of that cell.  Returns ``tied`` as
    :func:`vq_project`.  In parallel above one tile of rows.
    """
    G = np.ascontiguousarray(G)
    f = _recon_cells_serial if len(G) <= _TILE else _recon_cells_parallel
    return f(G, bias, means_sq, E, cells, P)


@_fast
def _recon_rows(G, i0, i1, bias, means_sq, E, cells, tied, P):
    n_cells, q = bias.shape
    for i in range(i0, i1):
        for c in range(n_cells):
            e = means_sq[c] - 2 * G[i, c]
            for k in range(q):
                p = G[i, n_cells + c * q + k] - bias[c, k]
                e -= p * p
            E[i, c] = e
    _best_cells(E, i0, i1, cells, tied)
    for i in range(i0, i1):
        c = cells[i]
        for k in range(q):
            P[i, k] = G[i, n_cells + c * q + k] - bias[c, k]


@_fast
def _recon_cells_serial(G, bias, means_sq, E, cells, P):
    tied = np.empty(G.shape[0], np.bool_)
    _recon_rows(G, np.int64(0), np.int64(G.shape[0]), bias, means_sq, E, cells, tied, P)
    return tied


@numba.njit(**_FAST, parallel=True)
def _recon_cells_parallel(G, bias, means_sq, E, cells, P):
    n = G.shape[0]
    tied = np.empty(n, np.bool_)
    for t in numba.prange((n + _TILE - 1) // _TILE):
        _recon_rows(G, np.int64(t * _TILE), np.int64(min((t + 1) * _TILE, n)), bias, means_sq,
                    E, cells, tied, P)
    return tied


def recon_channels(G, bias, means_sq, centres, outputs, jacobians, n_nodes, sigmas, soft, E,
                   cells, P, Y):
    """:func:`recon_cells` and then every row's LLM expert (``Y``, as :func:`vpl_channels`),
    in the same pass over the tiles.  Returns ``tied``."""
    G = np.ascontiguousarray(G)
    f = _recon_channels_serial if len(G) <= _TILE else _recon_channels_parallel
    return f(G, bias, means_sq, centres, outputs, jacobians, n_nodes, sigmas, soft, E, cells,
             P, Y)


@_fast
def _recon_channel_rows(G, i0, i1, bias, means_sq, centres, outputs, jacobians, n_nodes,
                        sigmas, soft, E, cells, tied, P, Y):
    _recon_rows(G, i0, i1, bias, means_sq, E, cells, tied, P)
    g = np.empty(centres.shape[1], P.dtype)
    for i in range(i0, i1):
        _llm_row(P[i], cells[i], centres, outputs, jacobians, n_nodes, sigmas, soft, g, Y[i])


@_fast
def _recon_channels_serial(G, bias, means_sq, centres, outputs, jacobians, n_nodes, sigmas,
                           soft, E, cells, P, Y):
    tied = np.empty(G.shape[0], np.bool_)
    _recon_channel_rows(G, np.int64(0), np.int64(G.shape[0]), bias, means_sq, centres,
                        outputs, jacobians, n_nodes, sigmas, soft, E, cells, tied, P, Y)
    return tied


@numba.njit(**_FAST, parallel=True)
def _recon_channels_parallel(G, bias, means_sq, centres, outputs, jacobians, n_nodes, sigmas,
                             soft, E, cells, P, Y):
    n = G.shape[0]
    tied = np.empty(n, np.bool_)
    for t in numba.prange((n + _TILE - 1) // _TILE):
        _recon_channel_rows(G, np.int64(t * _TILE), np.int64(min((t + 1) * _TILE, n)), bias,
                            means_sq, centres, outputs, jacobians, n_nodes, sigmas, soft, E,
                            cells, tied, P, Y)
    return tied
