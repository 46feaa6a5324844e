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

Prior validation of all arguments is assumed: C-contiguous float64 arrays,
indices in range.  The kernels update their array arguments in place.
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


@numba.njit(cache=True, nogil=True, parallel=True, fastmath=True)
def vq_project(X, refs, refs_sq, comps, bias, zero, D, cells, P):
    """Distances to the reference vectors, best match and local PCA features, one read of ``X``.

    For every row ``x``: ``D[i, c] = ||r_c||^2 - 2 x.r_c`` (the squared
    distance up to the row's own norm), ``cells[i] = argmin_c D[i, c]`` (the
    first of exact ties; the caller breaks ties by chance), and
    ``P[i] = comps[cells[i]] x - bias[cells[i]]``.  Rows go in tiles of eight
    that share every load of a reference vector, tiles in parallel.  Compiled
    with fast-math, so a NaN in ``X`` gives an undefined ``cells``: the caller
    checks ``D`` for finiteness.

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
    n, n_features = X.shape
    n_cells = refs.shape[0]
    q = comps.shape[1]
    n_tiles = (n + 7) // 8
    for t in numba.prange(n_tiles):
        i0 = 8 * t
        r = [min(i0 + k, n - 1) for k in range(8)]  # the tile's rows (the last repeated)
        x0, x1, x2, x3 = X[r[0]], X[r[1]], X[r[2]], X[r[3]]
        x4, x5, x6, x7 = X[r[4]], X[r[5]], X[r[6]], X[r[7]]
        for c in range(n_cells):
            w = refs[c]
            a0 = a1 = a2 = a3 = a4 = a5 = a6 = a7 = zero
            for j in range(n_features):
                wj = w[j]
                a0 += x0[j] * wj
                a1 += x1[j] * wj
                a2 += x2[j] * wj
                a3 += x3[j] * wj
                a4 += x4[j] * wj
                a5 += x5[j] * wj
                a6 += x6[j] * wj
                a7 += x7[j] * wj
            s = refs_sq[c]
            D[r[0], c] = s - 2 * a0
            D[r[1], c] = s - 2 * a1
            D[r[2], c] = s - 2 * a2
            D[r[3], c] = s - 2 * a3
            D[r[4], c] = s - 2 * a4
            D[r[5], c] = s - 2 * a5
            D[r[6], c] = s - 2 * a6
            D[r[7], c] = s - 2 * a7
        for i in range(i0, min(i0 + 8, n)):
            best = 0
            for c in range(1, n_cells):
                if D[i, c] < D[i, best]:
                    best = c
            cells[i] = best
            x = X[i]
            for k in range(q):
                w = comps[best, k]
                a = zero
                for j in range(n_features):
                    a += x[j] * w[j]
                P[i, k] = a - bias[best, k]
