"""Local Linear Map (LLM) networks: locally valid linear maps on AEV centres."""

from numbers import Integral, Real

import numpy as np
import scipy.linalg
from sklearn.base import BaseEstimator, MultiOutputMixin, RegressorMixin, _fit_context
from sklearn.utils import check_random_state
from sklearn.utils._param_validation import Interval, StrOptions
from sklearn.utils.validation import check_is_fitted, validate_data

from . import _kernels
from ._aev import AEVQuantizer
from ._common import squared_distances
from ._state import json_params, params_from_json


def auto_sigma(centres):
    """Soft-max width: the median distance from a centre to its nearest other centre.

    Centres that coincide up to rounding (within 1e-6 of the centres' spread: a cell whose
    windows are copies of one view, such as an empty table rendered twice) do not count
    when they are the median: a width of rounding noise (1e-16) makes every gate's
    exponent overflow and the expert's output NaN.  Without two distinct centres: 1.0 (the
    gates are then all equal anyway)."""
    if len(centres) < 2:
        return 1.0
    c = np.asarray(centres, dtype=np.float64)
    d = squared_distances(c, c)
    np.fill_diagonal(d, np.inf)
    nearest = d.min(axis=1)
    spread = float(np.mean(np.sum((c - c.mean(axis=0)) ** 2, axis=1)))
    tiny = 1e-12 * spread  # (1e-6 of the spread, squared)
    sigma2 = float(np.median(nearest))
    if not sigma2 > tiny:
        distinct = nearest[nearest > tiny]
        sigma2 = float(np.median(distinct)) if len(distinct) else 0.0
    sigma = float(np.sqrt(sigma2))
    return sigma if sigma > 0 else 1.0


def soft_gates(d2, sigma):
    """Gaussian soft-max gates from squared distances, shape (n_samples, n_nodes)."""
    logits = d2 * (-0.5 / (sigma * sigma))
    logits -= logits.max(axis=1, keepdims=True)
    g = np.exp(logits)
    g /= g.sum(axis=1, keepdims=True)
    return g


def llm_evaluate(X, centres, outputs, jacobians, mode, sigma):
    """Output of an LLM net; prior validation assumed, all arrays in one dtype.

    Parameters
    ----------
    X : ndarray of shape (n_samples, n_features)
    centres : ndarray of shape (n_nodes, n_features)
    outputs : ndarray of shape (n_nodes, n_outputs)
    jacobians : ndarray of shape (n_nodes, n_outputs, n_features)
    mode : {"wta", "soft"}
    sigma : float
        Gate width of the soft-max mode.

    Returns
    -------
    Y : ndarray of shape (n_samples, n_outputs)
    """
    d2 = squared_distances(X, centres)
    if mode == "wta":
        k = np.argmin(d2, axis=1)
        return outputs[k] + np.einsum("nij,nj->ni", jacobians[k], X - centres[k])
    g = soft_gates(d2, sigma)
    offset = np.einsum("icj,ij->ic", jacobians, centres)
    return g @ (outputs - offset) + np.einsum("ni,icj,nj->nc", g, jacobians, X, optimize=True)


class LocalLinearMap(MultiOutputMixin, RegressorMixin, BaseEstimator):
    """Local Linear Map network: a set of locally valid linear maps (multi-output regressor).

    Each node ``i`` has an input centre ``w_i^in``, an output vector
    ``w_i^out`` and a matrix ``A_i``; the node nearest to the input
    (``mode="wta"``) or all nodes weighted by a Gaussian soft-max
    (``mode="soft"``) give the output.  As in VPL, the centres are placed by
    :class:`AEVQuantizer` (nodes that win no sample are pruned), then the
    output layer is trained with the centres fixed.

    Parameters
    ----------
    n_nodes : int, default=20
        Number of nodes to start the AEV with; the number kept is ``n_nodes_``.
    mode : {"wta", "soft"}, default="wta"
        Winner-take-all or soft-max combination of the local maps.
    solver : {"lstsq", "online"}, default="lstsq"
        ``"lstsq"``: ridge least squares of ``[w^out, A]`` (per node for
        ``"wta"``, jointly for ``"soft"``); ``"online"``: the LLM learning rule
        sample by sample over shuffled epochs.
    alpha : float, default=1e-3
        Ridge penalty on the matrices ``A_i``, relative to the number of
        samples and their mean squared offset per feature from the centre
        (the node's own samples for ``"wta"``, all for ``"soft"``), so it is
        scale-free.  ``alpha=0`` gives the minimum-norm least-squares fit.
    sigma : float or None, default=None
        Gate width of ``mode="soft"``; ``None`` takes the median distance from
        a centre to its nearest other centre.
    max_iter : int, default=100
        Epochs of the ``"online"`` solver.
    learning_rate : tuple of (float, float), default=(0.5, 0.01)
        ``eps_out = eps_A`` of the ``"online"`` solver in the first and last
        epoch, decayed geometrically.
    n_intervals : int, default=50
        ``n_intervals`` of the AEV that places the centres.
    random_state : int, RandomState instance or None, default=None

    Attributes
    ----------
    centers_ : ndarray of shape (n_nodes_, n_features)
        Input centres ``w_i^in``.
    outputs_ : ndarray of shape (n_nodes_, n_outputs)
        Output vectors ``w_i^out``.
    jacobians_ : ndarray of shape (n_nodes_, n_outputs, n_features)
        Local matrices ``A_i``.
    sigma_ : float
        Gate width used by ``mode="soft"``.
    n_nodes_ : int
        Number of nodes kept.
    quantizer_ : AEVQuantizer
        The quantiser that placed the centres.
    n_iter_ : int
        Epochs of the online solver (1 for ``"lstsq"``: one solve).
    n_features_in_ : int

    Notes
    -----
    ::

        wta:   y(x) = w_k^out + A_k (x - w_k^in),   k = argmin_i ||x - w_i^in||
        soft:  y(x) = sum_i g_i(x) (w_i^out + A_i (x - w_i^in)),
               g_i(x) = softmax_i(-||x - w_i^in||^2 / 2 sigma^2)
        online rule for (x, y*), centres fixed (eps_in = 0; wta: g_k = 1, else 0):
               w_i^out += eps_out g_i (y* - y(x))
               A_i     += eps_A   g_i (y* - y(x)) (x - w_i^in)^T / (||x - w_i^in||^2 + delta)

    ``delta`` is the mean squared distance of the training samples to their
    best-match centre.  The published rule has ``delta = 0``; then a sample
    that lies next to a centre makes an unbounded step of ``A`` (we saw the
    online fit diverge so), which ``delta`` bounds while keeping the rule's
    normalisation for samples at the typical distance.

    References
    ----------
    H. Ritter, T. Martinetz and K. Schulten, *Neuronale Netze*, Addison-Wesley,
    1992.  J. Walter, *Rapid Learning in Robotics*, Cuvillier, 1996.

    Examples
    --------
    >>> import numpy as np
    >>> from vplnet import LocalLinearMap
    >>> X = np.linspace(-1, 1, 200)[:, None]
    >>> llm = LocalLinearMap(n_nodes=2, alpha=0, random_state=0).fit(X, np.abs(X[:, 0]))
    >>> float(np.round(llm.predict([[0.5]])[0], 6))
    0.5
    """

    _parameter_constraints = {
        "n_nodes": [Interval(Integral, 1, None, closed="left")],
        "mode": [StrOptions({"wta", "soft"})],
        "solver": [StrOptions({"lstsq", "online"})],
        "alpha": [Interval(Real, 0, None, closed="left")],
        "sigma": [Interval(Real, 0, None, closed="neither"), None],
        "max_iter": [Interval(Integral, 1, None, closed="left")],
        "learning_rate": [tuple],
        "n_intervals": [Interval(Integral, 1, None, closed="left")],
        "random_state": ["random_state"],
    }

    def __init__(
        self,
        n_nodes=20,
        *,
        mode="wta",
        solver="lstsq",
        alpha=1e-3,
        sigma=None,
        max_iter=100,
        learning_rate=(0.5, 0.01),
        n_intervals=50,
        random_state=None,
    ):
        self.n_nodes = n_nodes
        self.mode = mode
        self.solver = solver
        self.alpha = alpha
        self.sigma = sigma
        self.max_iter = max_iter
        self.learning_rate = learning_rate
        self.n_intervals = n_intervals
        self.random_state = random_state

    @_fit_context(prefer_skip_nested_validation=True)
    def fit(self, X, y):
        """Place the centres by AEV, then fit the local linear maps.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
        y : array-like of shape (n_samples,) or (n_samples, n_outputs)

        Returns
        -------
        self : LocalLinearMap
        """
        X, y = validate_data(
            self, X, y, dtype=[np.float64, np.float32], multi_output=True, y_numeric=True
        )
        lr = self.learning_rate
        if len(lr) != 2 or not all(isinstance(v, Real) and 0 < v <= 1 for v in lr):
            raise ValueError(
                f"learning_rate={lr!r} should be a pair (start, end) of floats in (0, 1]."
            )
        rs = check_random_state(self.random_state)
        Xf = np.ascontiguousarray(X, dtype=np.float64)
        Y = np.asarray(y, dtype=np.float64)
        self._single_output = Y.ndim == 1
        Y = np.ascontiguousarray(Y.reshape(len(Y), -1))
        vq = AEVQuantizer(
            self.n_nodes, n_intervals=self.n_intervals, random_state=rs.randint(2**31)
        ).fit(Xf)
        centres = np.asarray(vq.cluster_centers_, dtype=np.float64)
        self.sigma_ = float(self.sigma) if self.sigma is not None else auto_sigma(centres)
        fit = fit_llm_outputs(
            Xf, Y, centres, vq.labels_, mode=self.mode, solver=self.solver, alpha=self.alpha,
            sigma=self.sigma_, max_iter=self.max_iter, learning_rate=lr,
            rng=np.random.default_rng(rs.randint(2**31)),
        )
        self.outputs_, self.jacobians_ = fit
        self.centers_ = centres
        self.quantizer_ = vq
        self.n_nodes_ = len(centres)
        self.n_iter_ = self.max_iter if self.solver == "online" else 1
        return self

    def predict(self, X):
        """Output of the net.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)

        Returns
        -------
        y : ndarray of shape (n_samples,) or (n_samples, n_outputs)
        """
        check_is_fitted(self)
        X = validate_data(self, X, dtype=[np.float64, np.float32], reset=False)
        dt = X.dtype
        Y = llm_evaluate(
            X, self.centers_.astype(dt), self.outputs_.astype(dt), self.jacobians_.astype(dt),
            self.mode, self.sigma_,
        )
        return Y[:, 0] if self._single_output else Y


    # -- saved state (see vplnet.nets._state) ---------------------------------

    def _get_state(self):
        """``(arrays, values)``: centres, output vectors, matrices and the gate width (a
        0-d array); the epochs and whether ``y`` was one column (``quantizer_``, which
        placed the centres on the training data, is not kept)."""
        arrays = {"centers": self.centers_, "outputs": self.outputs_,
                  "jacobians": self.jacobians_,
                  "sigma": np.asarray(self.sigma_, dtype=np.float64)}
        values = {"params": json_params(self)[0], "n_iter": int(self.n_iter_),
                  "single_output": bool(self._single_output)}
        return arrays, values

    @classmethod
    def _from_state(cls, arrays, values):
        """The fitted net of a :meth:`_get_state` state, with ``quantizer_ = None``; a
        multi-output net where ``single_output`` is not given."""
        m = cls(**params_from_json(values["params"]))
        m.centers_ = arrays["centers"].copy()
        m.outputs_ = arrays["outputs"].copy()
        m.jacobians_ = arrays["jacobians"].copy()
        m.sigma_ = float(arrays["sigma"])
        m.quantizer_ = None
        m.n_nodes_ = len(m.centers_)
        m.n_features_in_ = m.centers_.shape[1]
        m.n_iter_ = int(values["n_iter"])
        m._single_output = bool(values.get("single_output", False))
        return m

def _ridge(Xc, Yc, lam):
    """``A`` minimising ``||Yc - Xc A^T||^2 + lam ||A||^2`` (min-norm when lam = 0)."""
    if lam > 0:
        G = Xc.T @ Xc
        G.flat[:: G.shape[0] + 1] += lam
        try:
            return scipy.linalg.solve(G, Xc.T @ Yc, assume_a="pos", check_finite=False).T
        except np.linalg.LinAlgError:  # no spread to speak of (repeated windows)
            pass
    return scipy.linalg.lstsq(Xc, Yc, check_finite=False)[0].T


def fit_llm_outputs(X, Y, centres, labels, *, mode, solver, alpha, sigma, max_iter,
                    learning_rate, rng):
    """Fit ``(outputs, jacobians)`` of an LLM with fixed ``centres``.

    ``labels`` is the best-match centre of each sample.  Prior validation is
    assumed (float64 arrays, every centre wins at least one sample).
    """
    n_samples, n_features = X.shape
    n_nodes, n_out = len(centres), Y.shape[1]
    # ridge scale: the mean squared offset per feature from the winning centre
    scale = float(np.mean((X - centres[labels]) ** 2))
    outputs = np.zeros((n_nodes, n_out))
    jacobians = np.zeros((n_nodes, n_out, n_features))
    # per-node local least squares: the exact WTA solution, and the online start
    for k in range(n_nodes):
        idx = labels == k
        Xk, Yk = X[idx], Y[idx]
        if len(Xk) == 0:
            outputs[k] = Y.mean(axis=0)
            continue
        mx, my = Xk.mean(axis=0), Yk.mean(axis=0)
        if len(Xk) > 1 and solver == "lstsq" and mode == "wta":
            Xkc = Xk - mx
            jacobians[k] = _ridge(Xkc, Yk - my, alpha * float(np.mean(Xkc**2)) * len(Xk))
        outputs[k] = my + jacobians[k] @ (centres[k] - mx)
    if solver == "lstsq" and mode == "soft":
        outputs, jacobians = _soft_lstsq(X, Y, centres, sigma, alpha * n_samples * scale)
    elif solver == "online":
        jacobians[:] = 0.0
        lr0, lr1 = learning_rate
        # the matrix step is normalised by ||x - w||^2 + delta: the plain
        # normalisation makes unbounded steps for samples next to a centre
        delta = scale * n_features
        for epoch in range(max_iter):
            eps = lr0 * (lr1 / lr0) ** (epoch / max(max_iter - 1, 1))
            order = rng.permutation(n_samples)
            if mode == "wta":
                _kernels.llm_wta_pass(X, Y, centres, outputs, jacobians, order, eps, eps, delta)
            else:
                _kernels.llm_soft_pass(X, Y, centres, outputs, jacobians, order, eps, eps, sigma,
                                       delta)
    return outputs, jacobians


def _soft_lstsq(X, Y, centres, sigma, lam):
    """Joint ridge least squares of all ``[w_i^out, A_i]`` of a soft-max LLM."""
    n_samples, n_features = X.shape
    n_nodes = len(centres)
    g = soft_gates(squared_distances(X, centres), sigma)
    dx = X[:, None, :] - centres[None, :, :]
    design = np.concatenate([g[:, :, None], g[:, :, None] * dx], axis=2).reshape(n_samples, -1)
    penalty = np.tile(np.r_[0.0, np.ones(n_features)], n_nodes)
    # intercepts get a tiny penalty too, so nodes with no gate mass stay defined
    penalty[penalty == 0] = 1e-10
    aug = np.vstack([design, np.diag(np.sqrt(np.maximum(lam, 1e-12) * penalty))])
    target = np.vstack([Y, np.zeros((len(penalty), Y.shape[1]))])
    theta = scipy.linalg.lstsq(aug, target, check_finite=False)[0]
    theta = theta.reshape(n_nodes, n_features + 1, -1)
    return theta[:, 0, :].copy(), np.ascontiguousarray(theta[:, 1:, :].transpose(0, 2, 1))
