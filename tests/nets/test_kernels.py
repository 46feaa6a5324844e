"""The compiled kernels against slow, readable per-sample numpy loops ("gold" loops).

Each gold loop is the learning rule exactly as written in algorithms.md, in
full feature space; the kernels run the same rule, partly in coordinates of the
data span, and must give the same weights.
"""

import numpy as np
import pytest

from vplnet.nets import _kernels
from vplnet.nets._aev import _Nodes
from vplnet.nets._common import span_coordinates

EMPTY = np.empty(0)


def gold_wta(X, W, order, lr):
    W = W.copy()
    wins = np.zeros(len(W), dtype=int)
    for s in order:
        x = X[s]
        k = int(np.argmin(((x - W) ** 2).sum(axis=1)))
        W[k] += lr * (x - W[k])
        wins[k] += 1
    return W, wins


def gold_gha(X, W, order, eta0, tau):
    W = W.copy()
    for t, s in enumerate(order):
        x = X[s]
        y = W @ x
        eta = eta0 / (1.0 + t / tau)
        W += eta * (np.outer(y, x) - np.tril(np.outer(y, y)) @ W)
    return W


def gold_llm(X, Y, centres, outputs, jacobians, order, eps, mode, sigma, delta):
    out, A = outputs.copy(), jacobians.copy()
    for s in order:
        x, target = X[s], Y[s]
        dx = x - centres
        d2 = (dx**2).sum(axis=1)
        if mode == "wta":
            g = np.zeros(len(centres))
            g[np.argmin(d2)] = 1.0
        else:
            g = np.exp(-(d2 - d2.min()) / (2 * sigma**2))
            g /= g.sum()
        y = sum(g[i] * (out[i] + A[i] @ dx[i]) for i in range(len(centres)))
        e = target - y
        for i in range(len(centres)):
            if g[i] == 0:
                continue
            out[i] += eps * g[i] * e
            A[i] += eps * g[i] * np.outer(e, dx[i]) / (d2[i] + delta)
    return out, A


@pytest.fixture
def windows(coil20_like):
    """36 32x32 windows of two objects (1024 pixels > 36 samples: span coordinates)."""
    sel = np.isin(coil20_like["object"], [3, 11]) & (coil20_like["pose"] % 4 == 0)
    return coil20_like["X"][sel].astype(np.float64)


def test_wta_pass_in_span_coordinates_equals_full_space_loop(windows, seed):
    rng = np.random.default_rng(seed)
    X = windows
    W0 = rng.uniform(X.min(axis=0), X.max(axis=0), size=(6, X.shape[1]))
    order = np.concatenate([rng.permutation(len(X)) for _ in range(3)])
    W_gold, wins_gold = gold_wta(X, W0, order, 0.2)

    Z, B = span_coordinates(X)
    nodes = _Nodes(W0, B)
    wins = np.zeros(6, dtype=np.int64)
    _kernels.wta_pass(Z, nodes.C, nodes.res_scale, nodes.res_norm2, order, 0.2, wins,
                      np.zeros(6), EMPTY)
    np.testing.assert_array_equal(wins, wins_gold)
    np.testing.assert_allclose(nodes.full_space(), W_gold, atol=1e-9)


def test_fscl_pass_uses_the_conscience(seed):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(50, 3))
    W0 = rng.normal(size=(4, 3))
    order = rng.permutation(50)
    # gold FSCL: k = argmin u_i ||x - w_i||^2, u_k += 1
    W, u = W0.copy(), np.ones(4)
    for s in order:
        k = int(np.argmin(u * ((X[s] - W) ** 2).sum(axis=1)))
        W[k] += 0.1 * (X[s] - W[k])
        u[k] += 1
    C, conscience = W0.copy(), np.ones(4)
    _kernels.wta_pass(X, C, np.ones(4), np.zeros(4), order, 0.1, np.zeros(4, np.int64),
                      np.zeros(4), conscience)
    np.testing.assert_allclose(C, W, atol=1e-12)
    np.testing.assert_array_equal(conscience, u)


def test_gha_kernel_in_span_coordinates_equals_full_space_gold_loop(windows, seed):
    rng = np.random.default_rng(seed)
    Xc = windows - windows.mean(axis=0)
    Z, B = span_coordinates(Xc)
    C0 = rng.standard_normal((5, Z.shape[1]))
    C0 /= np.linalg.norm(C0, axis=1, keepdims=True)
    W0 = C0 @ B  # initial weights within the data span
    order = np.concatenate([rng.permutation(len(Xc)) for _ in range(20)])
    lam1 = np.linalg.eigvalsh(Xc.T @ Xc / len(Xc))[-1]
    eta0, tau = 0.1 / lam1, 10.0 * len(Xc)

    W_gold = gold_gha(Xc, W0, order, eta0, tau)
    C = C0.copy()
    t = _kernels.gha_pass(Z, C, order, eta0, 0, tau)
    assert t == len(order)
    np.testing.assert_allclose(C @ B, W_gold, atol=1e-8)
    # and the same kernel in full feature space
    W = W0.copy()
    _kernels.gha_pass(np.ascontiguousarray(Xc), W, order, eta0, 0, tau)
    np.testing.assert_allclose(W, W_gold, atol=1e-8)


def test_gha_kernel_continues_the_rate_schedule(seed):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(30, 4))
    W0 = rng.normal(size=(2, 4)) * 0.5
    order = rng.permutation(30)
    whole = W0.copy()
    _kernels.gha_pass(X, whole, np.r_[order, order], 0.05, 0, 7.0)
    parts = W0.copy()
    t = _kernels.gha_pass(X, parts, order, 0.05, 0, 7.0)
    _kernels.gha_pass(X, parts, order, 0.05, t, 7.0)
    np.testing.assert_allclose(parts, whole, atol=1e-13)


@pytest.mark.parametrize("mode", ["wta", "soft"])
def test_llm_kernels_equal_gold_loop(mode, seed):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(60, 3))
    Y = rng.normal(size=(60, 2))
    centres = rng.normal(size=(5, 3))
    outputs = rng.normal(size=(5, 2))
    jac = rng.normal(size=(5, 2, 3)) * 0.1
    order = np.concatenate([rng.permutation(60) for _ in range(3)])
    out_gold, A_gold = gold_llm(X, Y, centres, outputs, jac, order, 0.3, mode, 0.8, 0.5)
    out, A = outputs.copy(), jac.copy()
    if mode == "wta":
        _kernels.llm_wta_pass(X, Y, centres, out, A, order, 0.3, 0.3, 0.5)
    else:
        _kernels.llm_soft_pass(X, Y, centres, out, A, order, 0.3, 0.3, 0.8, 0.5)
    np.testing.assert_allclose(out, out_gold, atol=1e-10)
    np.testing.assert_allclose(A, A_gold, atol=1e-10)


def test_span_coordinates_are_an_isometry(windows):
    Z, B = span_coordinates(windows)
    np.testing.assert_allclose(B @ B.T, np.eye(len(B)), atol=1e-8)
    np.testing.assert_allclose(Z @ B, windows, atol=1e-8)


def test_gha_epochs_equals_repeated_passes_and_stops_at_tol(seed):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(25, 4)) * [3, 2, 1, 0.5]
    W0 = rng.normal(size=(2, 4)) * 0.5
    orders = np.stack([rng.permutation(25) for _ in range(30)])
    W = W0.copy()
    t, ran, converged = _kernels.gha_epochs(X, W, orders, 0.01, 0, 50.0, 0.0)
    assert (t, ran, converged) == (30 * 25, 30, False)
    ref = W0.copy()
    t_ref = 0
    changes = []
    for order in orders:
        before = ref.copy()
        t_ref = _kernels.gha_pass(X, ref, order, 0.01, t_ref, 50.0)
        changes.append(np.linalg.norm(ref - before) / np.linalg.norm(before))
    np.testing.assert_allclose(W, ref, atol=1e-13)
    # with a tolerance it stops after the first epoch whose relative change is below it
    tol = float(np.median(changes))
    first = int(np.argmax(np.array(changes) <= tol)) + 1
    W = W0.copy()
    _, ran, converged = _kernels.gha_epochs(X, W, orders, 0.01, 0, 50.0, tol)
    assert converged and ran == first


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_vq_project_equals_the_plain_computation(coil20_like, dtype, seed):
    rng = np.random.default_rng(seed)
    windows = coil20_like["X"]
    X = np.ascontiguousarray(windows[rng.permutation(1440)[:203]], dtype=dtype)  # not 4k
    refs = np.ascontiguousarray(windows[rng.permutation(1440)[:7]], dtype=dtype)
    comps = rng.normal(size=(7, 3, X.shape[1])).astype(dtype)
    bias = rng.normal(size=(7, 3)).astype(dtype)
    refs_sq = (refs.astype(np.float64) ** 2).sum(axis=1).astype(dtype)
    D = np.empty((len(X), 7), dtype)
    cells = np.empty(len(X), np.intp)
    P = np.empty((len(X), 3), dtype)
    _kernels.vq_project(X, refs, refs_sq, comps, bias, dtype(0), D, cells, P)
    X64 = X.astype(np.float64)
    D_ref = refs_sq.astype(np.float64) - 2 * X64 @ refs.astype(np.float64).T
    tol = 1e-3 if dtype == np.float32 else 1e-9
    np.testing.assert_allclose(D, D_ref, rtol=tol, atol=tol * np.abs(D_ref).max())
    np.testing.assert_array_equal(cells, np.argmin(D, axis=1))
    P_ref = np.einsum("nd,nqd->nq", X64, comps[cells].astype(np.float64)) - bias[cells]
    np.testing.assert_allclose(P, P_ref, rtol=tol, atol=tol * np.abs(P_ref).max())


def _inference_problem(coil20, dtype, seed, n=203, n_cells=7, q=3, n_out=5):
    """Windows, reference vectors (some of them the same: exact ties), components and
    padded LLM experts of ``n_cells`` cells (n, n_cells, q not multiples of the kernel's
    blocks of four; the windows not of the tile size)."""
    rng = np.random.default_rng(seed)
    X = np.ascontiguousarray(coil20["X"][rng.permutation(1440)[:n]], dtype=dtype)
    refs = np.ascontiguousarray(coil20["X"][rng.permutation(1440)[:n_cells]], dtype=dtype)
    refs[n_cells - 1] = refs[n_cells - 2]  # a duplicated reference vector: every window
    X[:3] = refs[n_cells - 1]              # at it is an exact tie
    comps = rng.normal(size=(n_cells, q, X.shape[1])).astype(dtype)
    bias = rng.normal(size=(n_cells, q)).astype(dtype)
    refs_sq = (refs.astype(np.float64) ** 2).sum(axis=1).astype(dtype)
    nodes = rng.integers(1, 6, n_cells).astype(np.intp)
    L = nodes.max()
    centres = rng.normal(0, 20, (n_cells, L, q)).astype(dtype)
    outputs = rng.normal(size=(n_cells, L, n_out)).astype(dtype)
    jacobians = rng.normal(0, 0.05, (n_cells, L, n_out, q)).astype(dtype)
    for c in range(n_cells):  # the padding is never read: poison it
        centres[c, nodes[c]:] = 1e4
        outputs[c, nodes[c]:] = 1e4
    sigmas = rng.uniform(20, 40, n_cells).astype(dtype)
    return X, (refs, refs_sq, comps, bias), (centres, outputs, jacobians, nodes, sigmas)


def gold_llm_outputs(P, cells, centres, outputs, jacobians, nodes, sigmas, soft):
    """Every row's expert output, in float64, with the unpadded nodes."""
    Y = np.empty((len(P), outputs.shape[2]))
    for i, (p, c) in enumerate(zip(P.astype(np.float64), cells)):
        m = nodes[c]
        C, O, J = (a[c, :m].astype(np.float64) for a in (centres, outputs, jacobians))
        d2 = ((p - C) ** 2).sum(axis=1)
        maps = O + np.einsum("koj,kj->ko", J, p - C)
        if soft:
            g = np.exp(-(d2 - d2.min()) / (2 * float(sigmas[c]) ** 2))
            Y[i] = (g / g.sum()) @ maps
        else:
            Y[i] = maps[np.argmin(d2)]
    return Y


@pytest.mark.parametrize("n_cells, q", [(7, 3), (5, 8), (1, 5)])
@pytest.mark.parametrize("soft", [False, True], ids=["wta", "soft"])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_vpl_channels_equals_the_plain_computation(coil20_like, dtype, soft, n_cells, q, seed):
    # reference vectors in blocks of six and four (7: 6 + 1, 5: one block of six, 1)
    X, (refs, refs_sq, comps, bias), llm = _inference_problem(coil20_like, dtype, seed,
                                                              n_cells=n_cells, q=q)
    n, n_cells, q = len(X), len(refs), comps.shape[1]
    D, cells, P = np.empty((n, n_cells), dtype), np.empty(n, np.intp), np.empty((n, q), dtype)
    Y = np.empty((n, llm[1].shape[2]), dtype)
    tied = _kernels.vpl_channels(X, refs, refs_sq, comps, bias, *llm, soft, dtype(0), D, cells,
                                 P, Y)
    # the first three parts are vq_project's, bit for bit
    D2, cells2, P2 = np.empty_like(D), np.empty_like(cells), np.empty_like(P)
    tied2 = _kernels.vq_project(X, refs, refs_sq, comps, bias, dtype(0), D2, cells2, P2)
    for a, b in ((D, D2), (cells, cells2), (P, P2), (tied, tied2)):
        np.testing.assert_array_equal(a, b)
    # the ties: rows whose smallest distance occurs twice (the duplicated reference vector)
    np.testing.assert_array_equal(tied, (D == D.min(axis=1, keepdims=True)).sum(axis=1) > 1)
    assert tied[:3].all() == (n_cells > 1)
    D_ref = refs_sq.astype(np.float64) - 2 * X.astype(np.float64) @ refs.astype(np.float64).T
    np.testing.assert_allclose(D, D_ref, rtol=1e-3 if dtype == np.float32 else 1e-9,
                               atol=(1e-3 if dtype == np.float32 else 1e-9) * np.abs(D_ref).max())
    Y_ref = gold_llm_outputs(P, cells, *llm, soft)
    tol = 1e-4 if dtype == np.float32 else 1e-10
    np.testing.assert_allclose(Y, Y_ref, rtol=tol, atol=tol * np.abs(Y_ref).max())
    # llm_rows: the same outputs from given features and cells
    Y3 = np.empty_like(Y)
    _kernels.llm_rows(P, cells, *llm, soft, Y3)
    np.testing.assert_array_equal(Y3, Y)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_inference_kernels_do_not_depend_on_the_batch(coil20_like, dtype, seed):
    # every row goes through the same arithmetic wherever it sits in its tile and block: a
    # window alone gives, bit for bit, what it gives in a batch (of more than one tile)
    X, (refs, refs_sq, comps, bias), llm = _inference_problem(coil20_like, dtype, seed, n=300,
                                                              n_cells=12, q=8, n_out=10)
    X = np.ascontiguousarray(np.tile(X, (2, 1))[::-1][:317])
    n, n_cells, q = len(X), len(refs), comps.shape[1]

    def run(Xs):
        m = len(Xs)
        out = (np.empty((m, n_cells), dtype), np.empty(m, np.intp), np.empty((m, q), dtype),
               np.empty((m, 10), dtype))
        tied = _kernels.vpl_channels(Xs, refs, refs_sq, comps, bias, *llm, False, dtype(0), *out)
        return out + (tied,)

    batch = run(X)
    # above one tile the tiles go in parallel; the calling thread alone gives the same
    out = (np.empty((n, n_cells), dtype), np.empty(n, np.intp), np.empty((n, q), dtype),
           np.empty((n, 10), dtype))
    tied = _kernels._vpl_channels_serial(X, refs, refs_sq, comps, bias, *llm, False, dtype(0),
                                         *out)
    for a, b in zip(out + (tied,), batch):
        np.testing.assert_array_equal(a, b)
    for i in np.random.default_rng(seed).choice(n, 40, replace=False):
        for a, b in zip(run(np.ascontiguousarray(X[i:i + 1])), batch):
            np.testing.assert_array_equal(a[0], b[i])
    # project_rows (the rows redone after a tie) uses the same arithmetic
    rows = np.arange(0, n, 7)
    P = np.zeros((n, q), dtype)
    _kernels.project_rows(X, rows, batch[1], comps, bias, dtype(0), P)
    np.testing.assert_array_equal(P[rows], batch[2][rows])


@pytest.mark.parametrize("soft", [False, True], ids=["wta", "soft"])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_recon_cells_equal_the_plain_computation(coil20_like, dtype, soft, seed):
    # cell_assignment="reconstruction": from G = X @ [means; components].T, the residual of
    # every cell up to ||x||^2, the best cell, its features, and then its LLM expert
    X, (means, _, comps, _), llm = _inference_problem(coil20_like, dtype, seed, n=301)
    n, n_cells, q = len(X), len(means), comps.shape[1]
    comps = np.linalg.qr(comps.astype(np.float64).transpose(0, 2, 1))[0].transpose(0, 2, 1)
    comps = np.ascontiguousarray(comps, dtype=dtype)
    bias = np.einsum("cqd,cd->cq", comps, means).astype(dtype)
    means_sq = np.einsum("cd,cd->c", means, means).astype(dtype)
    G = X @ np.concatenate([means, comps.reshape(-1, X.shape[1])]).T
    E, cells, P = np.empty((n, n_cells), dtype), np.empty(n, np.intp), np.empty((n, q), dtype)
    tied = _kernels.recon_cells(G, bias, means_sq, E, cells, P)
    X64, M64, C64 = (a.astype(np.float64) for a in (X, means, comps))
    R = X64[:, None, :] - M64[None]                            # (n, cells, d)
    P_all = np.einsum("cqd,ncd->ncq", C64, R)
    E_ref = (R ** 2).sum(axis=2) - (P_all ** 2).sum(axis=2) - (X64 ** 2).sum(axis=1)[:, None]
    tol = 1e-3 if dtype == np.float32 else 1e-9
    np.testing.assert_allclose(E, E_ref, rtol=tol, atol=tol * np.abs(E_ref).max())
    np.testing.assert_array_equal(cells, np.argmin(E, axis=1))
    np.testing.assert_array_equal(tied, (E == E.min(axis=1, keepdims=True)).sum(axis=1) > 1)
    P_ref = P_all[np.arange(n), cells]
    np.testing.assert_allclose(P, P_ref, rtol=tol, atol=tol * np.abs(P_ref).max())
    Y = np.empty((n, llm[1].shape[2]), dtype)
    E2, cells2, P2 = np.empty_like(E), np.empty_like(cells), np.empty_like(P)
    tied2 = _kernels.recon_channels(G, bias, means_sq, *llm, soft, E2, cells2, P2, Y)
    for a, b in ((E, E2), (cells, cells2), (P, P2), (tied, tied2)):
        np.testing.assert_array_equal(a, b)
    Y_ref = gold_llm_outputs(P, cells, *llm, soft)
    tol = 1e-4 if dtype == np.float32 else 1e-10
    np.testing.assert_allclose(Y, Y_ref, rtol=tol, atol=tol * np.abs(Y_ref).max())


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("fscl", [False, True])
def test_wta_pass_direct_equals_the_gold_loop(windows, dtype, fscl, seed):
    # the large-data kernel: the same rule in feature space, in the data's dtype
    rng = np.random.default_rng(seed)
    X = windows
    W0 = rng.uniform(X.min(axis=0), X.max(axis=0), size=(6, X.shape[1]))
    order = np.concatenate([rng.permutation(len(X)) for _ in range(3)])
    W, u, wins_gold = W0.copy(), np.ones(6), np.zeros(6, np.int64)
    for s in order:  # gold: sample by sample, in float64
        d = ((X[s] - W) ** 2).sum(axis=1)
        k = int(np.argmin(u * d if fscl else d))
        wins_gold[k] += 1
        W[k] += 0.2 * (X[s] - W[k])
        u[k] += fscl
    C = np.ascontiguousarray(W0, dtype=dtype)
    wins, dist, conscience = np.zeros(6, np.int64), np.zeros(6), np.ones(6) if fscl else EMPTY
    _kernels.wta_pass_direct(np.ascontiguousarray(X, dtype=dtype), C, order, 0.2, wins, dist,
                             conscience)
    assert C.dtype == dtype
    np.testing.assert_array_equal(wins, wins_gold)
    np.testing.assert_allclose(C, W, atol=1e-9 if dtype == np.float64 else 1e-5)


def test_cell_sums_equal_numpy_and_do_not_depend_on_the_threads(windows, seed):
    import numba

    rng = np.random.default_rng(seed)
    X = np.ascontiguousarray(windows, dtype=np.float32)
    labels = rng.integers(5, size=len(X))
    gold = np.zeros((5, X.shape[1]))
    np.add.at(gold, labels, X.astype(np.float64))
    sums = _kernels.cell_sums(X, labels, 5)
    assert sums.dtype == np.float64
    np.testing.assert_allclose(sums, gold, rtol=1e-12, atol=1e-12)
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = _kernels.cell_sums(X, labels, 5)
    finally:
        numba.set_num_threads(before)
    np.testing.assert_array_equal(one, sums)
