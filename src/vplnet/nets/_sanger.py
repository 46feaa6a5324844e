"""Principal component analysis by Sanger's rule (GHA), with an exact solver."""

from numbers import Integral, Real

import numpy as np
import scipy.linalg
from sklearn.base import (
    BaseEstimator,
    ClassNamePrefixFeaturesOutMixin,
    TransformerMixin,
    _fit_context,
)
from sklearn.utils import check_random_state
from sklearn.utils._param_validation import Interval, StrOptions
from sklearn.utils.extmath import randomized_svd, svd_flip
from sklearn.utils.metaestimators import available_if
from sklearn.utils.validation import check_is_fitted, validate_data

from . import _kernels
from ._common import orient_rows, span_coordinates
from ._state import json_params, memory_order, params_from_json


_EPOCH_BLOCK = 50  # GHA epochs per kernel call

# solver="randomized": scikit-learn's randomized_svd with 10 oversamples and 4 power
# iterations; on cells of 1500 jittered COIL-20 windows all 8 components agree with the
# exact ones to |cos| >= 1 - 1.8e-5, the variances to 2.1e-5 (5 seeds; with scikit-learn's
# 7 iterations for few components: 1 - 4e-9, for 1.6 x the time; tests/nets/test_sanger.py)
_OVERSAMPLES = 10
_POWER_ITER = 4
# solver="auto": cost model in multiply-adds (the constants: eigh and SVD cost a few
# times a matrix product of the same size)
_EIG_FACTOR = 3.0
_SVD_FACTOR = 3.0
_RANDOMIZED_GAIN = 4.0  # randomized only where it is at least this many times cheaper


def _exact_cost(n, d):
    """Multiply-adds of ``solver="exact"`` on ``n`` samples of ``d`` features."""
    if n < d:  # Gram matrix and its eigendecomposition
        return n * n * d + _EIG_FACTOR * n**3
    return _SVD_FACTOR * (n * d * d + d**3)


def _randomized_cost(n, d, q):
    """Multiply-adds of ``solver="randomized"``: ``2 (n_iter + 1)`` products with
    ``q + oversamples`` vectors."""
    return 2 * (_POWER_ITER + 1) * n * d * (q + _OVERSAMPLES)


def _auto_solver(n, d, q):
    """``"randomized"`` where it is ``_RANDOMIZED_GAIN`` times cheaper than ``"exact"``."""
    cheaper = _RANDOMIZED_GAIN * _randomized_cost(n, d, q) <= _exact_cost(n, d)
    return "randomized" if cheaper and q + _OVERSAMPLES < min(n, d) else "exact"


def _top_eigenvalue(Xc, rng, n_iter=20):
    """Largest eigenvalue of the covariance of centred ``Xc`` by power iteration."""
    v = rng.standard_normal(Xc.shape[1])
    lam = 0.0
    for _ in range(n_iter):
        w = Xc.T @ (Xc @ v) / max(len(Xc), 1)
        lam = float(np.linalg.norm(w))
        if lam == 0.0:
            return 0.0
        v = w / lam
    return lam


_COMPLETION_SEED = 20030101  # a fixed seed: the same completion on every machine


def _complete(W, short):
    """``W`` with the rows flagged ``short`` (directions of no variance: the data's rank is
    below ``n_components``) replaced by an orthonormal completion of the other rows.

    Any orthonormal basis of the null space is exact, and the one a full SVD returns
    depends on the LAPACK kernel the CPU gets; this one is fixed: Gaussian rows from a
    fixed seed, projected off the kept rows (twice, against round-off) and orthonormalised
    in order, so the cell's reconstruction error -- which chooses soft cells -- is the same
    on every machine.
    """
    if not short.any():
        return W
    keep = W[~short]
    G = np.random.default_rng(_COMPLETION_SEED).standard_normal((int(short.sum()), W.shape[1]))
    for _ in range(2):
        G -= (G @ keep.T) @ keep
    Q, R = np.linalg.qr(G.T)
    Q *= np.where(np.diag(R) < 0, -1.0, 1.0)  # Gram-Schmidt's signs: G's own directions
    W = W.copy()
    W[short] = Q.T
    return W


def _orient(W):
    """Fix the sign of every row so its largest-magnitude entry is positive (one
    convention on every CPU: :func:`~vplnet.nets._common.orient_rows`)."""
    return orient_rows(W)


class SangerPCA(ClassNamePrefixFeaturesOutMixin, TransformerMixin, BaseEstimator):
    """Principal components by Sanger's rule (the Generalized Hebbian Algorithm).

    The PCA nets of VPL are single-layer linear networks trained by Sanger's
    rule; ``solver="exact"`` gives the same components from a singular value
    decomposition, for reference and speed.

    Parameters
    ----------
    n_components : int, default=8
        Number of leading components ``q``; at most
        ``min(n_samples, n_features)``.
    solver : {"gha", "exact", "randomized", "auto"}, default="gha"
        ``"gha"``: Sanger's rule, sample by sample over shuffled epochs;
        ``"exact"``: the leading eigenvectors of the covariance, from the SVD of
        the centred data (or the eigendecomposition of its Gram matrix when there
        are fewer samples than features);
        ``"randomized"``: the same components by a randomized SVD (Halko et al.,
        scikit-learn's ``randomized_svd`` with 4 power iterations), in the data's
        dtype, ``O(n d q)`` -- for large data, where ``"exact"`` costs
        ``O(n d min(n, d))``;
        ``"auto"``: ``"randomized"`` where a cost model says it is at least 4
        times cheaper than ``"exact"`` (large cells: thousands of windows of
        thousands of pixels), else ``"exact"``.
    max_iter : int, default=1000
        Maximum number of epochs of the ``"gha"`` solver.
    tol : float, default=1e-7
        The ``"gha"`` solver stops when an epoch changes the weights by less
        than ``tol`` relative to their norm.
    learning_rate : float, default=0.1
        ``eta_0 * lambda_1``: the initial rate relative to the inverse leading
        eigenvalue ``lambda_1`` of the data (estimated by power iteration), so
        the schedule scales with the data and needs no tuning; capped so that
        ``eta_0 max ||x||^2 <= 1`` (larger steps diverge).
    decay_epochs : float, default=100
        ``tau`` of ``eta_t = eta_0 / (1 + t / tau)``, in epochs.  The defaults
        were chosen on COIL-20 (72 poses of each object, 1024 pixels, 8
        components): all 8 components within ``|cos| >= 0.99`` of the SVD
        for 18 of the 20 objects; the other two have leading eigenvalues
        within a few percent of each other, where GHA converges slowly.
    random_state : int, RandomState instance or None, default=None
        Seeds the initial weights and the presentation order.

    Attributes
    ----------
    components_ : ndarray of shape (n_components, n_features)
        The learned weight rows, ordered by eigenvalue (GHA's deflation orders
        them; the sign of each is fixed so its largest entry is positive).
    explained_variance_ : ndarray of shape (n_components,)
        Variance of the training data along each component.
    mean_ : ndarray of shape (n_features,)
        Mean of the training data, subtracted before projection.
    n_components_ : int
        Number of components.
    n_iter_ : int
        Epochs run by the ``"gha"`` solver (1 for the others: one decomposition).
    solver_ : str
        The solver that ran (``"auto"`` resolved).
    n_samples_seen_ : int
        Number of samples the model has learned from.
    n_features_in_ : int
        Number of features seen during :meth:`fit`.

    Notes
    -----
    For centred input ``x``, weights ``W`` of shape (q, n_features) and
    ``y = W x``, Sanger's rule is::

        dW = eta_t (y x^T - LT[y y^T] W),   LT = lower triangle incl. diagonal
        eta_t = eta_0 / (1 + t / tau),      eta_0 = learning_rate / lambda_1

    With distinct eigenvalues and a decaying rate, the rows converge to the
    leading eigenvectors of the covariance, in order.  When
    ``n_samples < n_features`` the rule runs, exactly, in coordinates of the
    span of the centred data (GHA's updates never leave it when the initial
    weights lie in it), which makes a VPL cell of 16 windows of 4779 pixels
    cost 16-dimensional arithmetic.  :meth:`partial_fit` runs the rule in
    feature space on a running mean.

    References
    ----------
    T. D. Sanger, "Optimal unsupervised learning in a single-layer linear
    feedforward neural network", Neural Networks 2, 459-473, 1989.

    Examples
    --------
    >>> import numpy as np
    >>> from vplnet import SangerPCA
    >>> X = np.random.default_rng(0).normal(size=(200, 5)) * [5, 3, 1, .5, .1]
    >>> gha = SangerPCA(n_components=2, random_state=0).fit(X)
    >>> svd = SangerPCA(n_components=2, solver="exact").fit(X)
    >>> np.abs(np.sum(gha.components_ * svd.components_, axis=1)).round(2)
    array([1., 1.])
    """

    _parameter_constraints = {
        "n_components": [Interval(Integral, 1, None, closed="left")],
        "solver": [StrOptions({"gha", "exact", "randomized", "auto"})],
        "max_iter": [Interval(Integral, 1, None, closed="left")],
        "tol": [Interval(Real, 0, None, closed="left")],
        "learning_rate": [Interval(Real, 0, 2, closed="neither")],
        "decay_epochs": [Interval(Real, 0, None, closed="neither")],
        "random_state": ["random_state"],
    }

    def __init__(
        self,
        n_components=8,
        *,
        solver="gha",
        max_iter=1000,
        tol=1e-7,
        learning_rate=0.1,
        decay_epochs=100.0,
        random_state=None,
    ):
        self.n_components = n_components
        self.solver = solver
        self.max_iter = max_iter
        self.tol = tol
        self.learning_rate = learning_rate
        self.decay_epochs = decay_epochs
        self.random_state = random_state

    def _check_n_components(self, n_samples, n_features):
        limit = min(n_samples, n_features)
        if self.n_components > limit:
            raise ValueError(
                f"n_components={self.n_components} should be <= min(n_samples, n_features)"
                f"={limit} (n_samples={n_samples}, n_features={n_features})."
            )

    @_fit_context(prefer_skip_nested_validation=True)
    def fit(self, X, y=None):
        """Learn the leading principal components of ``X``.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
        y : ignored

        Returns
        -------
        self : SangerPCA
        """
        X = validate_data(self, X, dtype=[np.float64, np.float32])
        n_samples, n_features = X.shape
        self._check_n_components(n_samples, n_features)
        rng = np.random.default_rng(check_random_state(self.random_state).randint(2**31))
        q = self.n_components
        solver = self.solver
        if solver == "auto":
            solver = _auto_solver(n_samples, n_features, q)
        if solver == "randomized":  # in the data's dtype: float32 cells are not copied twice
            mean = X.mean(axis=0, dtype=np.float64)
            Xc = X - mean.astype(X.dtype)
            _, _, Vt = randomized_svd(Xc, q, n_oversamples=_OVERSAMPLES, n_iter=_POWER_ITER,
                                      random_state=int(rng.integers(2**31)))
            W = Vt.astype(np.float64)
            self.n_iter_ = 1
        else:
            Xf = np.asarray(X, dtype=np.float64)
            mean = Xf.mean(axis=0)
            Xc = Xf - mean
            if solver == "exact":
                W = self._exact(Xc, q)
                self.n_iter_ = 1
            else:
                W, self.n_iter_ = self._gha(Xc, q, rng)
        self.solver_ = solver
        W = _orient(W)
        self.components_ = W.astype(X.dtype)
        self.mean_ = mean.astype(X.dtype)
        proj = Xc @ W.T.astype(Xc.dtype)
        self.explained_variance_ = (proj.astype(np.float64) ** 2).sum(axis=0) / max(
            n_samples - 1, 1)
        self.n_components_ = q
        self.n_samples_seen_ = n_samples
        return self

    @staticmethod
    def _exact(Xc, q):
        n_samples, n_features = Xc.shape
        if n_samples < n_features:
            # Murase-Nayar: eigenvectors of the n x n Gram matrix
            evals, U = scipy.linalg.eigh(Xc @ Xc.T, check_finite=False)
            order = np.argsort(evals)[::-1][:q]
            evals, U = np.maximum(evals[order], 0.0), U[:, order]
            W = U.T @ Xc
            norms = np.sqrt(evals)
            norms[norms == 0] = 1.0
            W /= norms[:, None]
            # exact null directions (rank < q): orthonormal completion
            return _complete(W, evals <= 1e-12 * max(evals[0], 1e-300))
        U, S, Vt = scipy.linalg.svd(Xc, full_matrices=False, check_finite=False)
        U, Vt = svd_flip(U, Vt)
        W = Vt[:q].copy()
        evals = np.zeros(q)
        evals[:min(q, len(S))] = S[:q] ** 2
        return _complete(W, evals <= 1e-12 * max(evals[0], 1e-300))

    def _rate(self, lam1, max_norm2):
        if lam1 <= 0.0:
            return 0.0
        # eta * ||x||^2 near 1 diverges (algorithms.md): cap it there
        return min(self.learning_rate / lam1, 1.0 / max(max_norm2, 1e-300))

    def _gha(self, Xc, q, rng):
        n_samples, n_features = Xc.shape
        if n_samples < n_features:
            Z, B = span_coordinates(Xc)
        else:
            Z, B = np.ascontiguousarray(Xc), None
        dim = Z.shape[1]
        eta0 = self._rate(_top_eigenvalue(Z, rng), float((Z**2).sum(axis=1).max()))
        tau = self.decay_epochs * n_samples
        # initial weights in the span: random unit rows
        W = rng.standard_normal((q, dim))
        W /= np.linalg.norm(W, axis=1, keepdims=True)
        t = 0
        n_iter = 0
        while n_iter < self.max_iter:  # epochs in blocks: one kernel call per block
            block = min(_EPOCH_BLOCK, self.max_iter - n_iter)
            orders = np.stack([rng.permutation(n_samples) for _ in range(block)])
            t, ran, converged = _kernels.gha_epochs(Z, W, orders, eta0, t, tau, self.tol)
            n_iter += ran
            if converged:
                break
        if B is not None:
            W = W @ B
        if dim < q:  # fewer span directions than components: complete with
            W = np.vstack([W, np.zeros((q - dim, n_features))])  # pragma: no cover
        return W, n_iter

    @available_if(lambda self: self.solver == "gha")
    @_fit_context(prefer_skip_nested_validation=True)
    def partial_fit(self, X, y=None):
        """Run one epoch of Sanger's rule on the batch ``X``.

        Only with ``solver="gha"`` (the streaming rule); with ``"exact"`` the
        method does not exist.

        The mean is a running mean over all batches seen; each batch is
        centred with the mean including it.  The learning rate is set from the
        first batch and decays with the number of samples seen.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
        y : ignored

        Returns
        -------
        self : SangerPCA
        """
        first = not hasattr(self, "_stream")
        X = validate_data(self, X, dtype=[np.float64, np.float32], reset=first)
        Xf = np.asarray(X, dtype=np.float64)
        n_batch, n_features = Xf.shape
        if first:
            self._check_n_components(n_batch, n_features)
            rng = np.random.default_rng(check_random_state(self.random_state).randint(2**31))
            mean = Xf.mean(axis=0)
            Xc = Xf - mean
            eta0 = self._rate(_top_eigenvalue(Xc, rng), float((Xc**2).sum(axis=1).max()))
            W = rng.standard_normal((self.n_components, n_features))
            W /= np.linalg.norm(W, axis=1, keepdims=True)
            self._stream = {"rng": rng, "W": W, "t": 0, "eta0": eta0,
                            "tau": self.decay_epochs * n_batch, "sq": np.zeros(self.n_components)}
            self.n_samples_seen_ = 0
            self.mean_ = np.zeros(n_features)
            self.n_iter_ = 0
        s = self._stream
        n_seen = self.n_samples_seen_ + n_batch
        mean = np.asarray(self.mean_, dtype=np.float64)
        mean = mean + (Xf.sum(axis=0) - n_batch * mean) / n_seen
        Xc = np.ascontiguousarray(Xf - mean)
        s["t"] = _kernels.gha_pass(Xc, s["W"], s["rng"].permutation(n_batch), s["eta0"], s["t"], s["tau"])
        W = _orient(s["W"])
        s["sq"] += ((Xc @ W.T) ** 2).sum(axis=0)
        self.components_ = W.astype(X.dtype)
        self.mean_ = mean.astype(X.dtype)
        self.explained_variance_ = s["sq"] / max(n_seen - 1, 1)
        self.n_components_ = self.n_components
        self.n_samples_seen_ = n_seen
        self.n_iter_ += 1
        return self

    def transform(self, X):
        """Project ``X`` on the components: ``(X - mean_) @ components_.T``.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)

        Returns
        -------
        X_new : ndarray of shape (n_samples, n_components_)
        """
        check_is_fitted(self)
        X = validate_data(self, X, dtype=[np.float64, np.float32], reset=False)
        W = self.components_.astype(X.dtype, copy=False)
        return X @ W.T - (self.mean_.astype(X.dtype, copy=False) @ W.T)

    def inverse_transform(self, X):
        """Map projections back to feature space: ``X @ components_ + mean_``."""
        check_is_fitted(self)
        X = np.asarray(X)
        if X.ndim != 2 or X.shape[1] != self.n_components_:
            raise ValueError(
                f"X has shape {X.shape}; expected (n_samples, {self.n_components_}) projections."
            )
        return X @ self.components_ + self.mean_

    def reconstruction_error(self, X):
        """Squared distance of every sample to its reconstruction from the components.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)

        Returns
        -------
        error : ndarray of shape (n_samples,)
        """
        P = self.transform(X)
        R = self.inverse_transform(P) - np.asarray(X, dtype=P.dtype)
        return np.einsum("ij,ij->i", R, R)

    # -- saved state (see vplnet.nets._state) ---------------------------------

    _SOLVERS = ("gha", "exact", "randomized")

    def _get_state(self):
        """``(arrays, values)``: components, mean and explained variance; the epochs, the
        solver that ran, the components' memory order and the samples seen."""
        arrays = {"components": self.components_, "mean": self.mean_,
                  "explained_variance": np.asarray(self.explained_variance_,
                                                   dtype=np.float64)}
        values = {"params": json_params(self)[0], "n_iter": int(self.n_iter_),
                  "solver": str(getattr(self, "solver_", self.solver)),
                  "components_order": memory_order(self.components_),
                  "n_samples_seen": int(self.n_samples_seen_)}
        return arrays, values

    @classmethod
    def _from_state(cls, arrays, values):
        """The fitted net of a :meth:`_get_state` state (the components in their stored
        memory order, C where none is given; the solver parameter where no solver is)."""
        p = cls(**params_from_json(values["params"]))
        p.components_ = arrays["components"].copy(order=values.get("components_order", "C"))
        p.mean_ = arrays["mean"].copy()
        p.explained_variance_ = arrays["explained_variance"].copy()
        p.n_components_ = len(p.components_)
        p.n_samples_seen_ = int(values["n_samples_seen"])
        p.n_features_in_ = len(p.mean_)
        p.n_iter_ = int(values["n_iter"])
        solver = values.get("solver", p.solver)
        if solver not in cls._SOLVERS:
            raise ValueError(f"PCA solver {solver!r}, expected 'gha', 'exact' or 'randomized'")
        p.solver_ = solver
        return p

    @property
    def _n_features_out(self):
        return self.n_components_

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.transformer_tags.preserves_dtype = ["float64", "float32"]
        return tags
