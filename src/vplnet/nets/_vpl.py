"""The VPL's stages: vector quantisation -> local PCA -> Local Linear Map experts.

:class:`_BaseVPL` trains and applies them for both classifiers
(:class:`~vplnet.nets.VPLClassifier` in ``_classifier``, one label per window;
:class:`~vplnet.nets.HandCameraClassifier` in ``_tasks``, the paper's three tasks).
"""

import time
from numbers import Integral, Real

import numpy as np
from sklearn import config_context
from sklearn.base import BaseEstimator, clone
from sklearn.utils import check_random_state
from sklearn.utils._param_validation import HasMethods, Interval, StrOptions
from sklearn.utils.validation import check_is_fitted, validate_data
from threadpoolctl import threadpool_limits

from . import _kernels
from ._aev import AEVQuantizer
from ._common import SMALL_DATA, argmin_random_ties
from ._llm import LocalLinearMap
from ._online import OnlineVPL, llm_statistics
from ._packed import pack
from ._sanger import SangerPCA
from ._vpl_state import VPLState


def _check_finite_rows(D):
    """Raise for rows of the (n, n_cells) scores that are not finite (a NaN or inf window)."""
    if not np.isfinite(D).all():
        bad = np.flatnonzero(~np.isfinite(D).all(axis=1))
        raise ValueError(
            f"Input X contains NaN or infinity (in {len(bad)} window(s), the first at "
            f"row {int(bad[0])}); windows must be finite grey values."
        )


class _BaseVPL(VPLState, BaseEstimator):
    """Shared parameters, stage-wise training and inference of the VPL nets.

    Only this class knows the stage order: the VQ picks a cell, the cell's PCA
    net makes the features, the cell's LLM net maps them to the channels.
    """

    _parameter_constraints = {
        "n_vq": [Interval(Integral, 1, None, closed="left")],
        "n_pca": [Interval(Integral, 1, None, closed="left")],
        "n_llm": [Interval(Integral, 1, None, closed="left")],
        "vq_algorithm": [StrOptions({"aev", "wta", "fscl"})],
        "pca_solver": [StrOptions({"auto", "exact", "randomized", "gha"})],
        "llm_solver": [StrOptions({"lstsq", "online"})],
        "llm_mode": [StrOptions({"wta", "soft"})],
        "llm_alpha": [Interval(Real, 0, None, closed="left")],
        "partial_fit_buffer": [Interval(Integral, 1, None, closed="left")],
        "train_shifts": [Interval(Integral, 0, None, closed="left")],
        "window_shape": [tuple],
        "cell_assignment": [StrOptions({"nearest", "reconstruction", "soft"})],
        "cell_softness": [Interval(Real, 0, None, closed="neither")],
        "descriptor": [HasMethods(["fit", "transform"]), None],
        "verbose": ["verbose"],
        "random_state": ["random_state"],
    }

    def __init__(
        self,
        n_vq=12,
        n_pca=8,
        n_llm=20,
        *,
        vq_algorithm="aev",
        pca_solver="auto",
        llm_solver="lstsq",
        llm_mode="wta",
        llm_alpha=1e-3,
        partial_fit_buffer=2000,
        train_shifts=0,
        window_shape=(59, 81),
        cell_assignment="nearest",
        cell_softness=0.2,
        descriptor=None,
        verbose=0,
        random_state=None,
    ):
        self.n_vq = n_vq
        self.n_pca = n_pca
        self.n_llm = n_llm
        self.vq_algorithm = vq_algorithm
        self.pca_solver = pca_solver
        self.llm_solver = llm_solver
        self.llm_mode = llm_mode
        self.llm_alpha = llm_alpha
        self.partial_fit_buffer = partial_fit_buffer
        self.train_shifts = train_shifts
        self.window_shape = window_shape
        self.cell_assignment = cell_assignment
        self.cell_softness = cell_softness
        self.descriptor = descriptor
        self.verbose = verbose
        self.random_state = random_state

    def __sklearn_is_fitted__(self):
        return hasattr(self, "_packed")

    # -- training -------------------------------------------------------------

    def _fit_vpl(self, X, Y):
        """Train the three stages on windows ``X`` and channel targets ``Y`` (n, C).

        The fit runs with one BLAS thread, at every size: at the paper's scale its
        linear algebra is a few hundred small problems, where a second thread costs
        more than it brings (one fit: 164 ms with 2 threads, 79 ms with 1), and at
        scale its products are thin (12 reference vectors, 8 components) and bound by
        memory: 16,000 windows fit in 3.4 s with one thread and 5.1 s with two on the
        2-core reference machine (benchmarks/bench_training.py --sections threads), and
        fitting the cells in parallel threads was slower too (the PCA nets of 64,000
        windows, measured once: 6.1 s in sequence, 7.2 s on two threads).  The result
        then does not depend on the machine's thread count.
        """
        log = _StageLog(self.verbose)
        self.descriptor_ = None if self.descriptor is None else clone(self.descriptor).fit(X)
        X, Y = self._with_shifts(X, Y)
        F = self._describe(X)
        if self.descriptor_ is not None:
            log.stage(f"descriptor {type(self.descriptor_).__name__}: {len(X):,} windows -> "
                      f"{F.shape[1]:,} features")
        # the windows were validated (finite) by fit / partial_fit: the nets inside need
        # not check every cell again
        with threadpool_limits(limits=1, user_api="blas"), config_context(assume_finite=True):
            self._fit_stages(F, Y, log)
        log.total(len(X))

    def _describe(self, X):
        """The descriptor stage: features of validated windows ``X`` (``X`` itself without
        a descriptor).  Prior validation of ``X`` is assumed."""
        d = getattr(self, "descriptor_", None)
        return X if d is None else d.transform(X)

    def _with_shifts(self, X, Y):
        """The training windows plus their copies shifted by 1..train_shifts pixels along
        each axis (edge pixels repeated), with the same targets."""
        s = self.train_shifts
        if not s:
            return X, Y
        shape = tuple(self.window_shape)
        if len(shape) != 2 or shape[0] * shape[1] != X.shape[1]:
            raise ValueError(
                f"window_shape={self.window_shape!r} should be (height, width) with height * "
                f"width = {X.shape[1]} (the window size), for train_shifts={s}.")
        h, w = shape
        imgs = np.asarray(X).reshape(len(X), h, w)
        padded = np.pad(imgs, ((0, 0), (s, s), (s, s)), mode="edge")
        parts = [np.asarray(X)]
        for d in range(1, s + 1):
            for dy, dx in ((d, 0), (-d, 0), (0, d), (0, -d)):
                parts.append(padded[:, s + dy:s + dy + h, s + dx:s + dx + w].reshape(len(X), -1))
        return np.concatenate(parts), np.concatenate([Y] * len(parts))

    def _fit_stages(self, X, Y, log=None):
        n_samples, n_features = X.shape
        if self.n_vq > n_samples:
            raise ValueError(
                f"n_vq={self.n_vq} should be <= n_samples={n_samples}: every reference "
                "vector needs training windows. Lower n_vq or add windows."
            )
        rs = check_random_state(self.random_state)
        # small data in float64 (as the nets' gold tests run them); large data in their own
        # dtype, never copied whole (each cell is, one at a time)
        Xf = X if X.size > SMALL_DATA else np.asarray(X, dtype=np.float64)
        Y = np.asarray(Y, dtype=np.float64)

        # 1. VQ on the raw windows (unsupervised)
        vq = AEVQuantizer(self.n_vq, algorithm=self.vq_algorithm, random_state=rs.randint(2**31))
        labels = vq.fit(Xf).labels_
        n_cells = vq.n_nodes_
        log = log or _StageLog(0)
        log.stage(f"VQ ({self.vq_algorithm}): {n_cells} cells, {vq.n_iter_} intervals")
        pca_time = llm_time = 0.0
        q_max = min(self.n_pca, n_features)
        means = np.zeros((n_cells, n_features))
        comps = np.zeros((n_cells, q_max, n_features))
        variances = np.zeros(n_cells)  # each cell's total variance (novelty_score)
        pca_nets, llm_nets, llm_stats = [], [], []
        centres, outputs, jacobians, sigmas = [], [], [], []
        for c, idx in _groups(labels):  # every cell wins windows: c = 0, 1, ..., n_cells - 1
            Xc, Yc = Xf[idx], Y[idx]
            # 2. the cell's PCA net (unsupervised); a cell of n windows has rank n - 1, and
            # rank 0 when they are copies of one window (an empty table rendered again and
            # again): its principal directions would be rounding noise, and the expert's
            # Jacobians fitted to that noise overflow to NaN outputs for any other window
            t0 = time.perf_counter()
            q = min(q_max, len(Xc) - 1) if not _copies_of_one(Xc) else 0
            if q > 0:
                pca = SangerPCA(q, solver=self.pca_solver, random_state=rs.randint(2**31)).fit(Xc)
                means[c] = pca.mean_
                comps[c, :q] = pca.components_
                P = np.zeros((len(Xc), q_max))
                P[:, :q] = pca.transform(Xc)
            else:
                pca = None
                means[c] = Xc.mean(axis=0, dtype=np.float64)
                P = np.zeros((len(Xc), q_max))
            pca_nets.append(pca)
            variances[c] = _total_variance(Xc, means[c])
            t1 = time.perf_counter()
            pca_time += t1 - t0
            # 3. the cell's LLM expert (supervised)
            llm = LocalLinearMap(
                self.n_llm, mode=self.llm_mode, solver=self.llm_solver, alpha=self.llm_alpha,
                random_state=rs.randint(2**31),
            ).fit(P, Yc)
            llm_nets.append(llm)
            if self.llm_solver == "lstsq":  # what partial_fit needs to go on exactly
                llm_stats.append(llm_statistics(llm, P, Yc))
            centres.append(llm.centers_)
            outputs.append(llm.outputs_)
            jacobians.append(llm.jacobians_)
            sigmas.append(llm.sigma_)
            llm_time += time.perf_counter() - t1
        solvers = sorted({p.solver_ for p in pca_nets if p is not None})
        log.stage(f"cells: PCA nets ({'/'.join(solvers) or 'none'}) {pca_time:.2f} s, "
                  f"LLM experts ({self.llm_mode}, {self.llm_solver}) {llm_time:.2f} s")

        self.quantizer_ = vq
        self.pca_nets_ = pca_nets
        self.llm_nets_ = llm_nets
        self._llm_stats = llm_stats
        self.reference_vectors_ = vq.cluster_centers_.astype(X.dtype)
        self.n_cells_ = n_cells
        self.cell_sizes_ = np.bincount(labels, minlength=n_cells)
        self.cell_variances_ = variances
        self.__dict__.pop("_ppca", None)  # the novelty score's parameters of a former fit
        self._packed = pack(vq.cluster_centers_, means, comps, centres, outputs, jacobians,
                             sigmas)
        self._tie_seed = int(rs.randint(2**31))
        self._cell_tau = self._soft_temperature(X)
        log.stage("cell temperature")

    def _partial_fit_vpl(self, X, Y):
        """Learn from one batch of windows ``X`` and channel targets ``Y`` (streaming).

        See :mod:`vplnet.nets._online`.  The first call starts the stream; a model trained
        by :meth:`fit` (or loaded from a file) has no stream to continue.  While the
        warm-start buffer fills, its fit is left to the first use of the model
        (:meth:`__getattr__`) or to the batch that fills it.
        """
        if not hasattr(self, "_online") and hasattr(self, "quantizer_"):
            if self.llm_solver == "lstsq" and not hasattr(self, "_llm_stats"):
                raise ValueError(
                    f"this {type(self).__name__} was loaded from a model file, which keeps "
                    "no training statistics, so partial_fit cannot go on from it "
                    "(llm_solver='lstsq'); train a new estimator (sklearn.base.clone) on the "
                    "stream.")
            rs = check_random_state(self.random_state)
            self._stream_rng = np.random.default_rng(rs.randint(2**31))
            self._online = OnlineVPL.after_fit(self)
        if not hasattr(self, "_online"):
            if self.n_vq > self.partial_fit_buffer:
                raise ValueError(
                    f"partial_fit_buffer={self.partial_fit_buffer} should be >= n_vq="
                    f"{self.n_vq}: the warm start needs windows for every reference vector.")
            rs = check_random_state(self.random_state)
            self._stream_rng = np.random.default_rng(rs.randint(2**31))
            self._online = OnlineVPL(self, X.shape[1], Y.shape[1], self.partial_fit_buffer)
        on = self._online
        with threadpool_limits(limits=1, user_api="blas"):
            streamed = on.update(X, np.asarray(Y, dtype=np.float64))
        self.n_samples_seen_ = on.n_samples_seen
        if not streamed:
            return  # the buffer fills: its fit waits for the first use (or too few windows)
        for m, (outputs, jacobians) in zip(self.llm_nets_, on.llm_arrays()):
            m.outputs_, m.jacobians_ = outputs, jacobians
        self.cell_sizes_ = on.cell_sizes.copy()
        self.quantizer_.win_frequencies_ = self.cell_sizes_ / self.cell_sizes_.sum()
        pk = self._packed[np.dtype(np.float64)]
        self._packed = pack(pk.refs, pk.means, pk.comps, [m.centers_ for m in self.llm_nets_],
                             [m.outputs_ for m in self.llm_nets_],
                             [m.jacobians_ for m in self.llm_nets_], pk.sigmas)

    def __getattr__(self, name):
        """An attribute the estimator lacks: while :meth:`partial_fit`'s warm-start buffer
        fills, a fitted one (``reference_vectors_``, or ``_packed`` that
        ``check_is_fitted`` and so every inference and model file read) fits the buffer
        first (see :mod:`vplnet.nets._online`)."""
        online = self.__dict__.get("_online")
        if online is None:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}",
                                 name=name, obj=self)
        return online.fitted_attribute(name)

    # -- inference ------------------------------------------------------------

    def _input_features(self, X):
        """The descriptor's features of the validated windows ``X`` (the windows themselves
        without a descriptor); the finiteness check is left to :meth:`_cells_features`.

        A plain C-contiguous float32/float64 array (the live loop's case) skips
        scikit-learn's conversion machinery, which costs more than a whole
        single-window classification.
        """
        check_is_fitted(self)
        if (type(X) is np.ndarray and X.ndim == 2 and len(X) > 0
                and X.dtype in (np.float32, np.float64) and X.flags.c_contiguous
                and not hasattr(self, "feature_names_in_")):
            if X.shape[1] != self.n_features_in_:
                raise ValueError(
                    f"X has {X.shape[1]} features, but {type(self).__name__} is expecting "
                    f"{self.n_features_in_} features as input."
                )
            return self._describe(X)
        return self._describe(validate_data(
            self, X, dtype=[np.float64, np.float32], reset=False, ensure_all_finite=False
        ))

    def _cells_features(self, X):
        """Best-match cell and local PCA features of every window, in one pass over ``X``.

        The N_VQ + N_PCA filter operations of the paper, in the compiled kernel
        :func:`~vplnet.nets._kernels.vq_project` (register-blocked products over
        tiles of rows, see there).  Also the finiteness check of the input: the
        reference vectors are finite, so a window with a NaN or an infinity
        has a non-finite distance -- checked on the (n, n_vq) distances
        instead of all pixels.  An exact tie for the best match is broken by
        chance, as the paper says.
        """
        pk = self._packed[X.dtype]
        if getattr(self, "cell_assignment", "nearest") in ("reconstruction", "soft"):
            return self._cells_by_reconstruction(X, pk)
        D, cells, P = self._buffers(X, pk)
        tied = _kernels.vq_project(X, pk.refs, pk.refs_sq, pk.comps, pk.bias, X.dtype.type(0),
                                   D, cells, P)
        _check_finite_rows(D)
        self._break_ties(X, pk, D, cells, P, tied)
        return cells, P

    @staticmethod
    def _buffers(X, pk):
        """Empty distances, cells and features for the windows ``X``."""
        n = len(X)
        return (np.empty((n, len(pk.refs)), dtype=X.dtype), np.empty(n, dtype=np.intp),
                np.empty((n, pk.comps.shape[1]), dtype=X.dtype))

    def _break_ties(self, X, pk, D, cells, P, tied):
        """Rows whose best match was an exact tie (``tied``) get a cell by chance and its
        features, with the kernel's arithmetic; returns their indices."""
        rows = np.flatnonzero(tied)
        if len(rows):
            rng = np.random.default_rng(self._tie_seed)
            cells[rows] = argmin_random_ties(D[rows], rng)
            _kernels.project_rows(X, rows, cells, pk.comps, pk.bias, X.dtype.type(0), P)
        return rows

    def _cells_by_reconstruction(self, X, pk, Y=None):
        """The cell whose PCA net reconstructs each window best, and its features.

        ``cell_assignment="reconstruction"``: the squared residual of window ``x`` in cell
        ``c`` is ``||x - m_c||^2 - ||W_c (x - m_c)||^2``; all cells' projections come from
        one product with the stacked means and components (``N_VQ (N_PCA + 1)`` filter
        operations instead of ``N_VQ + N_PCA``), the residuals (up to ``||x||^2``, the same
        for every cell), the best cell and its features from the compiled
        :func:`~vplnet.nets._kernels.recon_cells`.  Ties are broken by chance.  With
        ``Y`` (n, n_channels), also the channels, in the same compiled pass.
        """
        n_cells, q = pk.comps.shape[:2]
        G = X @ pk.stack.T
        E = np.empty((len(X), n_cells), dtype=X.dtype)
        cells = np.empty(len(X), dtype=np.intp)
        P = np.empty((len(X), q), dtype=X.dtype)
        if Y is None:
            tied = _kernels.recon_cells(G, pk.bias, pk.means_sq, E, cells, P)
        else:
            tied = _kernels.recon_channels(G, pk.bias, pk.means_sq, *pk.llm(),
                                           self.llm_mode == "soft", E, cells, P, Y)
        _check_finite_rows(E)
        rows = np.flatnonzero(tied)
        if len(rows):
            cells[rows] = argmin_random_ties(E[rows], np.random.default_rng(self._tie_seed))
            cols = n_cells + cells[rows, None] * q + np.arange(q)
            P[rows] = np.take_along_axis(G[rows], cols, axis=1) - pk.bias[cells[rows]]
            if Y is not None:
                self._redo_channels(pk, rows, cells, P, Y)
        return cells, P

    def _channels(self, X):
        """Channel outputs, shape (n_samples, n_channels); ``X`` validated, float32/64.

        The best match, the projection and the LLM expert of every window in one compiled
        pass (:func:`~vplnet.nets._kernels.vpl_channels`); rows redone after a tie.
        """
        pk = self._packed[X.dtype]
        soft = self.llm_mode == "soft"
        Y = np.empty((len(X), pk.llm_outputs.shape[2]), dtype=X.dtype)
        if getattr(self, "cell_assignment", "nearest") == "reconstruction":
            self._cells_by_reconstruction(X, pk, Y)
            return Y
        if self.cell_assignment == "soft":
            return self._soft_channels(X, pk)
        D, cells, P = self._buffers(X, pk)
        tied = _kernels.vpl_channels(X, pk.refs, pk.refs_sq, pk.comps, pk.bias, *pk.llm(), soft,
                                     X.dtype.type(0), D, cells, P, Y)
        _check_finite_rows(D)
        rows = self._break_ties(X, pk, D, cells, P, tied)
        if len(rows):
            self._redo_channels(pk, rows, cells, P, Y)
        return Y

    def _cell_residuals(self, X, pk):
        """``(E, P_all)``: every window's squared residual in every cell, up to the same
        ``||x||^2`` for all cells (n, n_cells), and its features in every cell
        (n_cells, n, n_pca), from one product with the stacked means and components."""
        n_cells, q = pk.comps.shape[:2]
        G = X @ pk.stack.T
        P_all = np.ascontiguousarray(
            (G[:, n_cells:].reshape(len(X), n_cells, q) - pk.bias[None]).transpose(1, 0, 2))
        E = pk.means_sq[None] - 2 * G[:, :n_cells] - np.einsum("cnq,cnq->nc", P_all, P_all)
        _check_finite_rows(E)
        return E, P_all

    def _soft_temperature(self, X):
        """The scale ``tau`` of ``cell_assignment="soft"``: ``cell_softness`` times the mean
        squared distance of the training windows ``X`` to the mean of their
        best-reconstructing cell.  (Not their residual: a cell with no more windows than
        components reconstructs its own windows exactly, whereas the spread around the
        mean is what a new window's residuals vary on.)"""
        pk = self._packed[np.dtype(np.float64)]
        rows = np.arange(len(X))
        if len(X) > _TAU_SAMPLE:  # a mean: a random sample of the windows estimates it
            rows = np.sort(np.random.default_rng(self._tie_seed).choice(
                len(X), _TAU_SAMPLE, replace=False))
        total = 0.0
        for start in range(0, len(rows), 256):  # blocks: no window-sized temporaries
            Xf = np.asarray(X[rows[start:start + 256]], dtype=np.float64)
            E, _ = self._cell_residuals(Xf, pk)
            diff = Xf - pk.means[E.argmin(axis=1)]
            total += float(np.einsum("ij,ij->", diff, diff))
        return float(self.cell_softness) * max(total / len(rows), 1e-12)

    def _soft_channels(self, X, pk):
        """``cell_assignment="soft"``: the experts of all cells, mixed by their fit.

        Window ``x`` gets weight ``g_c = exp(-(e_c - min_k e_k) / tau) / sum_j ...`` on cell
        ``c``, ``e_c`` its squared residual there (as ``"reconstruction"`` computes it) and
        ``tau`` the scale learned in :meth:`fit` (``cell_softness`` x the training windows'
        mean squared distance to their cell's mean); the channels are ``sum_c g_c y_c(x)``,
        ``y_c``
        the output of cell ``c``'s LLM expert on ``x``'s features in that cell.
        """
        E, P_all = self._cell_residuals(X, pk)
        W = np.exp(-(E - E.min(axis=1, keepdims=True)) / X.dtype.type(self._cell_tau))
        W /= W.sum(axis=1, keepdims=True)
        n_cells, n, q = P_all.shape
        # every cell's expert on every window, in one compiled call (rows cell by cell)
        Yc = np.empty((n_cells * n, pk.llm_outputs.shape[2]), dtype=X.dtype)
        _kernels.llm_rows(P_all.reshape(n_cells * n, q), np.repeat(np.arange(n_cells), n),
                          *pk.llm(), self.llm_mode == "soft", Yc)
        return np.einsum("nc,cnk->nk", W, Yc.reshape(n_cells, n, -1)).astype(X.dtype,
                                                                           copy=False)

    def _redo_channels(self, pk, rows, cells, P, Y):
        """The channels of the rows ``rows`` again (their cell was chosen afresh)."""
        Yr = np.empty((len(rows), Y.shape[1]), dtype=Y.dtype)
        _kernels.llm_rows(P[rows], cells[rows], *pk.llm(), self.llm_mode == "soft", Yr)
        Y[rows] = Yr

    def describe(self, X):
        """The descriptor stage's output for every window: what the VQ and the PCA nets see.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features_in_)
            Windows.

        Returns
        -------
        F : ndarray of shape (n_samples, n_descriptor_features)
            ``descriptor_.transform(X)``; the validated windows themselves without a
            descriptor (``reference_vectors_`` live in this space).
        """
        return self._input_features(X)

    def features(self, X):
        """Best-match cell and local PCA features of every window.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)

        Returns
        -------
        cells : ndarray of shape (n_samples,)
            Index of the best-match reference vector.
        P : ndarray of shape (n_samples, n_pca)
            Projection on the cell's principal components (zero-padded).
        """
        return self._cells_features(self._input_features(X))

    def reference_distance(self, X):
        """Euclidean distance of every window to its nearest reference vector.

        Measured in the descriptor's space (on the windows themselves without a
        descriptor), in float64 whatever the windows' dtype.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)

        Returns
        -------
        distance : ndarray of shape (n_samples,), float64
        """
        return self._reference_distance(self._input_features(X))

    def _reference_distance(self, F):
        """:meth:`reference_distance` of validated features ``F``."""
        Fd = np.asarray(F, dtype=np.float64)  # float64: the expansion cancels
        R = np.asarray(self.reference_vectors_, dtype=np.float64)
        d2 = (np.einsum("ij,ij->i", Fd, Fd)[:, None] - 2.0 * (Fd @ R.T)
              + np.einsum("ij,ij->i", R, R)[None, :])
        return np.sqrt(np.maximum(d2.min(axis=1), 0.0))

    def reconstruction_error(self, X):
        """Squared distance of every window to its reconstruction by its cell's PCs.

        Measured in the descriptor's space (on the windows themselves without a descriptor).

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)

        Returns
        -------
        error : ndarray of shape (n_samples,)
        """
        return self._reconstruction_error(self._input_features(X))

    def _reconstruction_error(self, X):
        """:meth:`reconstruction_error` of validated features ``X``."""
        pk = self._packed[X.dtype]
        cells, P = self._cells_features(X)
        err = np.empty(len(X), dtype=X.dtype)
        for c, idx in _groups(cells):
            R = X[idx] - pk.means[c] - P[idx] @ pk.comps[c]
            err[idx] = np.einsum("ij,ij->i", R, R)
        return err


    # -- novelty: the cells as a mixture of probabilistic PCA ------------------

    def cell_log_likelihoods(self, X):
        """Log-density of every window under every cell's probabilistic PCA model.

        Each cell ``c`` is read as Tipping & Bishop's probabilistic PCA (the mixture of
        local PCA that the VPL's cells form): a Gaussian with mean ``m_c`` and covariance
        ``U_c diag(l_c) U_c^T + s_c (I - U_c U_c^T)``, ``U_c`` the cell's ``q_c`` principal
        components, ``l_c`` their variances on the cell's training windows
        (``pca_nets_[c].explained_variance_``, at least ``s_c``) and ``s_c`` the residual
        variance per discarded dimension: the cell's total variance (``cell_variances_``)
        less the retained ones, over ``d - q_c``, times ``(n_c - 1) / (n_c - 1 - q_c)`` for
        the ``n_c`` training windows of the cell.  (That factor is 1 for a cell of many
        windows; with fewer windows than features -- the paper's cells: tens of windows of
        4,779 pixels -- the components fitted to the cell took up most of its windows'
        spread, and their residual is that much smaller than a new window's: measured on
        the synthetic set, without it 2.5 % fewer held-out windows of the known classes
        were accepted and a blank window was.)  A cell whose windows all lie in its
        subspace -- no more windows than components -- takes the residual variance of the
        other cells, pooled by their degrees of freedom.  So::

            log p_c(x) = -1/2 [ sum_j y_j^2 / l_cj + r_c(x) / s_c
                                + sum_j log l_cj + (d - q_c) log s_c + d log(2 pi) ]

        with ``y = U_c (x - m_c)`` the window's features in the cell and ``r_c(x)`` its
        squared reconstruction residual there; measured in the descriptor's space
        (``d`` its features), in float64.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)

        Returns
        -------
        log_likelihood : ndarray of shape (n_samples, n_cells_), float64

        Raises
        ------
        ValueError
            A model read from a file written before vplnet kept the cells' variances
            (retrain it).
        """
        return self._cell_log_likelihoods(self._input_features(X))

    def novelty_score(self, X):
        """How unlike the training windows each window is: higher = more novel.

        The negative log-density of the window under the cells' mixture of probabilistic
        PCA, ``-log sum_c pi_c p_c(x)``, with ``p_c`` as in :meth:`cell_log_likelihoods`
        and the cells' priors ``pi_c`` their shares of the training windows
        (``cell_sizes_``), in nats per descriptor feature (the sum over the ``d`` features
        divided by ``d``: comparable between descriptors).  (scikit-learn's
        ``score_samples`` convention is the opposite sign: this is ``-score_samples / d``.)
        The live loop rejects a window whose score is above the calibrated threshold
        (:func:`vplnet.live.calibrate`).

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)

        Returns
        -------
        score : ndarray of shape (n_samples,), float64

        Raises
        ------
        ValueError
            As :meth:`cell_log_likelihoods`.
        """
        return self._novelty_score(self._input_features(X))

    def _novelty_score(self, F):
        """:meth:`novelty_score` of validated features ``F``."""
        L = self._cell_log_likelihoods(F)
        sizes = np.asarray(self.cell_sizes_, dtype=np.float64)
        L += np.log(np.maximum(sizes, 1e-300) / sizes.sum())[None]
        top = L.max(axis=1)
        log_p = top + np.log(np.exp(L - top[:, None]).sum(axis=1))
        return -log_p / F.shape[1]

    def _cell_log_likelihoods(self, F):
        """:meth:`cell_log_likelihoods` of validated features ``F``."""
        lam, s2, q = self._ppca_parameters()
        F = np.asarray(F, dtype=np.float64)
        pk = self._packed[np.dtype(np.float64)]
        d = F.shape[1]
        E, P_all = self._cell_residuals(F, pk)  # residuals up to ||x||^2; features (c, n, q)
        r = np.maximum(E + np.einsum("ij,ij->i", F, F)[:, None], 0.0)
        maha = np.einsum("cnq,cq->nc", P_all * P_all, 1.0 / lam)  # padded: 1/lam = 0
        logdet = np.log(np.where(np.isfinite(lam), lam, 1.0)).sum(axis=1) + (d - q) * np.log(s2)
        return -0.5 * (maha + r / s2[None] + logdet[None] + d * np.log(2 * np.pi))

    def _ppca_parameters(self):
        """``(lam, s2, q)``: every cell's component variances (n_cells, q_max; ``inf``
        in the padding, so that ``1 / lam`` is 0 there), residual variance per discarded
        dimension (n_cells,) and number of components (n_cells,); cached."""
        cached = self.__dict__.get("_ppca")
        if cached is not None:
            return cached
        if "cell_variances_" not in self.__dict__ and not hasattr(self, "cell_variances_"):
            raise ValueError(
                f"this {type(self).__name__} has no cell_variances_ (its model file was "
                "written by a vplnet before 0.2's novelty score, which did not keep them), "
                "so it has no novelty score; train it again (vplnet train SET) and "
                "calibrate the new model (vplnet live MODEL --calibrate SET).")
        pk = self._packed[np.dtype(np.float64)]
        n_cells, q_max, d = pk.comps.shape
        q = np.zeros(n_cells, dtype=np.int64)
        ev = np.zeros((n_cells, q_max))
        for c, pca in enumerate(self.pca_nets_):
            if pca is not None:
                q[c] = len(pca.explained_variance_)
                ev[c, :q[c]] = pca.explained_variance_
        total = np.asarray(self.cell_variances_, dtype=np.float64)
        resid = np.maximum(total - ev.sum(axis=1), 0.0)
        sizes = np.asarray(self.cell_sizes_, dtype=np.float64)
        free = (d - q) > 0
        own = free & (sizes - 1 > q)  # windows left outside the subspace
        dof = np.where(own, sizes - 1 - q, 0.0)  # the residual's degrees of freedom
        with np.errstate(divide="ignore", invalid="ignore"):
            own_s2 = np.where(own, resid / np.maximum(d - q, 1)
                              * (sizes - 1) / np.maximum(dof, 1), 0.0)
        if dof.sum() > 0:
            pooled = float((dof * own_s2).sum() / dof.sum())
        else:
            pooled = float(total.sum() / max(n_cells * d, 1))
        s2 = np.where(own, own_s2, pooled)
        floor = max(1e-12 * float(total.max(initial=0.0)) / d, 1e-300)
        s2 = np.maximum(s2, floor)
        lam = np.full((n_cells, q_max), np.inf)
        for c in range(n_cells):
            lam[c, :q[c]] = np.maximum(ev[c, :q[c]], s2[c])
        self._ppca = (lam, s2, q)
        return self._ppca


def _copies_of_one(Xc):
    """Whether the windows ``Xc`` are one window up to rounding: their spread about their
    mean under 1e-6 of the mean's norm (float32 windows carry about 7 digits)."""
    if len(Xc) < 2:
        return True
    mean = Xc.mean(axis=0, dtype=np.float64)
    spread = _total_variance(Xc, mean) * (len(Xc) - 1) / len(Xc)
    return spread <= 1e-12 * max(float(mean @ mean), np.finfo(np.float64).tiny)


def _total_variance(Xc, mean):
    """The trace of the covariance of the windows ``Xc`` about ``mean`` (``n - 1``
    normalised, as the PCA nets' variances; 0 for one window), in float64 blocks."""
    total = 0.0
    for start in range(0, len(Xc), 1024):
        D = np.asarray(Xc[start:start + 1024], dtype=np.float64) - mean
        total += float(np.einsum("ij,ij->", D, D))
    return total / max(len(Xc) - 1, 1)


_TAU_SAMPLE = 4096  # training windows that estimate cell_assignment="soft"'s temperature


class _StageLog:
    """``verbose`` lines of a fit: each stage with its time since the previous one."""

    def __init__(self, verbose):
        self.verbose = verbose
        self.start = self.last = time.perf_counter()

    def stage(self, text):
        now = time.perf_counter()
        if self.verbose:
            print(f"[VPL] {text}: {now - self.last:.2f} s", flush=True)
        self.last = now

    def total(self, n_windows):
        if self.verbose:
            seconds = time.perf_counter() - self.start
            print(f"[VPL] fit: {n_windows:,} windows in {seconds:.2f} s "
                  f"({n_windows / max(seconds, 1e-9):,.0f} windows/s)", flush=True)


def _groups(cells):
    """``(cell, indices)`` for every cell that occurs, one pass of a stable sort."""
    order = np.argsort(cells, kind="stable")
    bounds = np.flatnonzero(np.diff(cells[order])) + 1
    for idx in np.split(order, bounds):
        if len(idx):
            yield int(cells[idx[0]]), idx
