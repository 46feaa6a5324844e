"""LocalLinearMap: exact piecewise-linear recovery, online vs least squares, refinement."""

import numpy as np
import pytest

from vplnet import LocalLinearMap


def piecewise_linear(X):
    """Two linear pieces in 2-D, split at x0 = 0, with two outputs."""
    left = np.c_[2 * X[:, 0] - X[:, 1] + 1, 0.5 * X[:, 1]]
    right = np.c_[-X[:, 0] + 3 * X[:, 1] - 2, X[:, 0] + X[:, 1]]
    return np.where(X[:, :1] < 0, left, right)


def two_blobs(seed, n=200):
    rng = np.random.default_rng(seed)
    return np.r_[rng.normal([-3, 0], 0.6, (n // 2, 2)), rng.normal([3, 0], 0.6, (n // 2, 2))]


def test_exact_recovery_of_a_piecewise_linear_function(seed):
    X = two_blobs(seed)
    Y = piecewise_linear(X)
    llm = LocalLinearMap(2, alpha=0.0, random_state=seed).fit(X, Y)
    assert llm.n_nodes_ == 2
    Xt = two_blobs(seed + 1)
    np.testing.assert_allclose(llm.predict(Xt), piecewise_linear(Xt), atol=1e-9)
    # the local matrices are the true Jacobians
    A = llm.jacobians_[np.argsort(llm.centers_[:, 0])]
    np.testing.assert_allclose(A[0], [[2, -1], [0, 0.5]], atol=1e-9)
    np.testing.assert_allclose(A[1], [[-1, 3], [1, 1]], atol=1e-9)


@pytest.mark.parametrize("mode", ["wta", "soft"])
def test_online_rule_approaches_the_least_squares_solution(mode, seed):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, (300, 2))
    Y = np.c_[np.sin(2 * X[:, 0]) + X[:, 1] ** 2, X[:, 0] * X[:, 1]]
    ls = LocalLinearMap(6, mode=mode, alpha=1e-6, random_state=seed).fit(X, Y)
    gaps = []
    for epochs in (2, 20, 200):
        on = LocalLinearMap(6, mode=mode, solver="online", max_iter=epochs,
                            random_state=seed).fit(X, Y)
        np.testing.assert_array_equal(on.centers_, ls.centers_)  # same AEV centres
        gaps.append(np.sqrt(np.mean((on.predict(X) - ls.predict(X)) ** 2)))
    assert gaps[2] < gaps[0], gaps
    # training error of the online rule ends within 1 % of the target variance
    # of the least-squares optimum (both explain > 99 % of it)
    err_ls = np.mean((ls.predict(X) - Y) ** 2)
    err_on = np.mean((on.predict(X) - Y) ** 2)
    assert err_on - err_ls <= 0.01 * Y.var(), (err_on, err_ls, Y.var())


@pytest.mark.parametrize("mode", ["wta", "soft"])
def test_more_nodes_approximate_a_smooth_function_better(mode, seed):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-np.pi, np.pi, (800, 1))
    f = lambda x: np.sin(2 * x[:, 0])  # noqa: E731
    Xt = np.linspace(-np.pi, np.pi, 400)[:, None]
    errs = []
    for n in (1, 3, 8, 20):
        llm = LocalLinearMap(n, mode=mode, random_state=seed).fit(X, f(X))
        errs.append(np.sqrt(np.mean((llm.predict(Xt) - f(Xt)) ** 2)))
    assert all(b < a for a, b in zip(errs, errs[1:])), errs
    assert errs[-1] < 0.05 * errs[0], errs


def test_nodes_without_data_are_pruned():
    X = np.array([[0.0], [0.1], [5.0], [5.1]])
    llm = LocalLinearMap(20, random_state=0).fit(X, [0.0, 0.0, 1.0, 1.0])
    assert llm.n_nodes_ <= 4
    assert llm.centers_.shape == (llm.n_nodes_, 1)
    np.testing.assert_allclose(llm.predict(X), [0, 0, 1, 1], atol=1e-6)


def test_single_output_shape_and_float32():
    X = np.random.default_rng(0).normal(size=(50, 3)).astype(np.float32)
    llm = LocalLinearMap(3, random_state=0).fit(X, X[:, 0])
    out = llm.predict(X)
    assert out.shape == (50,) and out.dtype == np.float32


def test_the_soft_width_ignores_centres_that_coincide_up_to_rounding():
    """A cell whose windows are copies of one view (issue 21's teach flow: the empty table
    rendered twice) had two centres 1e-16 apart as its median nearest distance: width
    1e-16, every gate's exponent overflowed in float32 and the expert's outputs were NaN."""
    from vplnet.nets._llm import auto_sigma

    rng = np.random.default_rng(0)
    base = rng.normal(size=(2, 5)) * 10
    centres = np.vstack([base[0], base[0] + 1e-15, base[1], base[1] + 1e-15,
                         base[0] + np.r_[3.0, 0, 0, 0, 0]])
    sigma = auto_sigma(centres)
    assert sigma == pytest.approx(3.0)  # the one distinct nearest distance (|3| in 5-d)
    # distinct centres: the median nearest distance, as before
    spread = rng.normal(size=(6, 4))
    d = np.sqrt(((spread[:, None] - spread[None]) ** 2).sum(-1))
    np.fill_diagonal(d, np.inf)
    assert auto_sigma(spread) == pytest.approx(np.sqrt(np.median(d.min(axis=1) ** 2)))
    assert auto_sigma(np.ones((3, 4))) == 1.0  # all one point: any width, 1.0
    # the soft LLM fitted on such copies answers finite values far from them too
    X = np.repeat(rng.normal(size=(3, 4)), [4, 4, 1], axis=0).astype(np.float32)
    Y = np.eye(3, dtype=np.float32)[np.repeat([0, 1, 2], [4, 4, 1])]
    net = LocalLinearMap(n_nodes=3, mode="soft", random_state=0).fit(X, Y)
    assert np.isfinite(net.predict(X * 1000)).all()
