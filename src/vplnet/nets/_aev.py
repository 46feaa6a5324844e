"""Activity Equalisation Vector quantisation (AEV), with plain WTA and FSCL.

(Over 600 lines: one estimator whose docstring carries the reconstructed rule; its node
state, sample stream and cost model are the rule's own parts.)
"""

import math
from numbers import Integral, Real

import numpy as np
from sklearn.base import BaseEstimator, ClusterMixin, TransformerMixin, _fit_context
from sklearn.utils import check_random_state
from sklearn.utils._param_validation import Interval, StrOptions
from sklearn.utils.validation import check_is_fitted, validate_data

from . import _kernels
from ._common import (
    SMALL_DATA,
    argmin_random_ties,
    best_matches,
    span_coordinates,
    squared_distances,
    squared_norm_sum,
)
from ._state import json_params, params_from_json

_EMPTY = np.empty(0)

# Whether a fit of large data runs in span coordinates (``_span_pays``): a cost model in
# seconds per operation, measured on the 2-core reference machine (benchmarks/
# bench_training.py, section kernels); only the ratios matter, and they are fixed
# constants, so the choice -- and with it the result -- does not depend on the machine.
_STEP_SPAN = 13 / 1.6e9      # one sequential step per span coordinate (wta_pass, float64)
_STEP_DIRECT = 13 / 4.4e9    # one step per feature (wta_pass_direct, float64; float32: x 2)
_GEMM = 1 / 2e10             # one multiply-add of the Gram matrix X X^T (one BLAS thread)
_EIGH = 1.5e-10              # eigh of an n x n matrix: _EIGH * n^3 seconds


def _span_pays(n_samples, n_features, steps):
    """Whether the rule is cheaper in span coordinates than in feature space.

    In span coordinates every one of ``steps`` sequential steps costs ``n_samples``
    coordinates instead of ``n_features``, after a Gram matrix and its eigendecomposition
    (:func:`~vplnet.nets._common.span_coordinates`, ``O(n^2 d + n^3)``): worth it for
    few windows of many pixels (the paper's 190 of 4779), not for thousands (on 4000
    windows of 4779 pixels the eigendecomposition alone took 10.7 s; the whole fit in
    feature space now takes 1.6 s, benchmarks/bench_training.py --sections scaling).
    """
    span = (steps * n_samples * _STEP_SPAN + n_samples**2 * n_features * _GEMM
            + n_samples**3 * _EIGH)
    return span < steps * n_features * _STEP_DIRECT


class _Nodes:
    """Node state of one quantiser run: ``w_i = B^T C_i + res_scale_i R_i``.

    ``B`` (rows orthonormal, spanning the training data) is ``None`` when the
    nodes live directly in feature space; then ``C`` are the nodes and there
    is no residual.  The residual ``R_i = P_perp origin_i`` is the part of the
    point where node ``i`` was last placed that lies outside the data span;
    the WTA update only shrinks it, never turns it.  It is kept implicitly
    (the placement point and the squared norm), and formed only at the end.
    """

    def __init__(self, W, B, dtype=np.float64):
        self.B = B
        self.res_scale = np.ones(len(W))
        if B is None:
            self.C = np.ascontiguousarray(W, dtype=dtype)
            self.res_norm2 = np.zeros(len(W))
            return
        self.origin = np.array(W, dtype=np.float64)
        self.C = W @ B.T
        self.res_norm2 = np.maximum(np.einsum("ij,ij->i", W, W) - np.einsum("ij,ij->i", self.C, self.C), 0.0)

    def place(self, i, w):
        """Put node ``i`` at the full-space point ``w``."""
        if self.B is None:
            self.C[i] = w
            return
        self.origin[i] = w
        self.C[i] = self.B @ w
        self.res_norm2[i] = max(float(w @ w - self.C[i] @ self.C[i]), 0.0)
        self.res_scale[i] = 1.0

    def split(self, i, m, radius, rng):
        """Put node ``i`` at a random point at distance ``~radius`` from node ``m``.

        The jump is drawn isotropically within the span of the data (in
        feature space when there is no basis): a jump out of the span would
        only add the same distance to every sample.
        """
        dim = self.C.shape[1]
        self.C[i] = self.C[m] + rng.standard_normal(dim) * (radius / math.sqrt(dim))
        if self.B is not None:
            self.origin[i] = self.origin[m]
            self.res_norm2[i] = self.res_norm2[m]
            self.res_scale[i] = self.res_scale[m]

    def centroid(self, i, z_mean):
        """Move node ``i`` to the in-span point with coordinates ``z_mean``."""
        self.C[i] = z_mean  # cast to the nodes' dtype
        self.res_scale[i] = 0.0

    def squared_distances(self, Z):
        d = squared_distances(Z, self.C)
        d += (self.res_scale**2 * self.res_norm2)[None, :]
        return d

    def full_space(self):
        if self.B is None:
            return self.C.copy()
        W = self.C @ self.B
        off = np.flatnonzero(self.res_scale != 0)
        if len(off):
            R = self.origin[off] - (self.origin[off] @ self.B.T) @ self.B
            W[off] += self.res_scale[off, None] * R
        return W


def _direct_wta(Z, C, res_scale, res_norm2, order, lr, wins, dist_sum, conscience):
    """:func:`~vplnet.nets._kernels.wta_pass_direct` with :func:`wta_pass`'s arguments
    (no residual in feature space: ``res_norm2`` is 0)."""
    _kernels.wta_pass_direct(Z, C, order, lr, wins, dist_sum, conscience)


class _SampleStream:
    """Sample indices in presentation order: shuffled passes, one after the other.

    ``take(T)`` returns the next ``T`` indices, drawing a fresh permutation whenever the
    current one is used up; an interval of ``k`` whole passes therefore draws exactly
    ``k`` permutations, as a loop of ``rng.permutation`` per pass would.
    """

    def __init__(self, n, rng):
        self.n, self.rng = n, rng
        self.buffer = np.empty(0, dtype=np.int64)

    def take(self, count):
        parts, have = [self.buffer], len(self.buffer)
        while have < count:
            parts.append(self.rng.permutation(self.n))
            have += self.n
        joined = np.concatenate(parts) if len(parts) > 1 else self.buffer
        self.buffer = joined[count:]
        return joined[:count]


class AEVQuantizer(ClusterMixin, TransformerMixin, BaseEstimator):
    """Vector quantisation by winner-takes-all learning with activity equalisation.

    AEV (Heidemann & Ritter, 2001) is winner-takes-all (WTA) learning that
    watches the average activity of every node over a training interval and
    re-positions the nodes that are under-used, so that the whole codebook is
    used even in high dimension, starting from nothing but the bounding box of
    the data.  VPL uses it for its reference vectors and for the centres of
    its Local Linear Map experts.

    **This is a reconstruction.**  Only the abstract of the AEV paper could be
    obtained; the rule below is one implementable reading of it, and every
    choice in it is ours (see Notes).  ``algorithm="wta"`` and
    ``algorithm="fscl"`` run plain WTA and frequency-sensitive competitive
    learning with the same schedule, so the equalisation can be compared.

    Parameters
    ----------
    n_nodes : int, default=10
        Number of nodes (reference vectors) to start with.  Nodes that end up
        winning no training sample are removed; with at least as many nodes as
        distinct samples, the codebook is the distinct samples (no training:
        that is where the rule converges).  The number kept is ``n_nodes_``.
    algorithm : {"aev", "wta", "fscl"}, default="aev"
        ``"aev"``: WTA with activity supervision and re-positioning;
        ``"wta"``: plain WTA; ``"fscl"``: frequency-sensitive competitive
        learning (Ahalt et al., 1990), the winner minimising
        ``u_i ||x - w_i||^2`` with ``u_i`` the node's running win count.
    n_intervals : int, default=50
        Maximum number of training intervals ``C``.
    interval_epochs : int, default=2
        Length ``T`` of an interval in passes over the data (each pass a fresh
        random permutation, so activities are exact counts of the cells), up to
        ``max_interval`` samples.
    max_interval : int, default=4096
        The most samples in one interval.  Beyond ``max_interval / interval_epochs``
        training samples an interval is the next ``max_interval`` samples of the
        shuffled stream (a fresh permutation whenever one is used up) instead of whole
        passes: the activities are then counts over ``max_interval`` samples, about 340
        per node for 12 nodes, and the cost of the rule no longer grows with the data
        (the batch refinement sees every sample).  Sets of up to 2048 samples are
        unaffected.
    learning_rate : tuple of (float, float), default=(0.5, 0.01)
        WTA learning rate in the first and the last interval, decayed
        geometrically in between.
    threshold : float, default=0.5
        A node is under-used when its average activity is below
        ``threshold / n_nodes`` (the ideal being ``1 / n_nodes``); a cell is
        crowded above ``(2 - threshold) / n_nodes``.
    split_scale : float, default=0.1
        Length ``s`` of the jump that splits a crowded cell, in units of the
        cell's RMS radius.
    explore_rate : float, default=0.5
        Probability ``p`` in the first interval that an under-used node is
        re-placed uniformly in the bounding box (exploration) instead of
        splitting the most crowded cell; it falls linearly to 0 at half of
        ``n_intervals``.
    patience : int, default=3
        AEV stops when no node has been under-used for this many intervals
        in a row.
    refine : bool, default=True
        Finish with batch centroid steps (k-means / Lloyd iterations) from the
        learned codebook, until the assignment no longer changes or, for large data,
        the distortion gains at most ``tol`` (at most 20 steps).
    tol : float, default=1e-4
        Data of more than 2^20 values: the refinement stops once an iteration lowers
        the distortion (the sum of squared distances to the best match) by at most
        ``tol`` of it.  (On 64,000 jittered COIL-20 windows the first step gains 1.3 %,
        the next ones 1e-4 to 1e-5 each, for 20 steps and more: a few windows at cell
        borders.)  Smaller data refine until the assignment no longer changes.
    random_state : int, RandomState instance or None, default=None
        Seeds the initialisation, the presentation order, the re-positioning
        and the random breaking of exact ties in :meth:`predict`.

    Attributes
    ----------
    cluster_centers_ : ndarray of shape (n_nodes_, n_features)
        The reference vectors.
    win_frequencies_ : ndarray of shape (n_nodes_,)
        Fraction of the training samples each node wins (ideal: ``1 / n_nodes_``).
    labels_ : ndarray of shape (n_samples,)
        Best-match node of every training sample.
    inertia_ : float
        Sum of squared distances of the training samples to their best match (after
        :meth:`partial_fit`: of the last batch's samples).
    n_nodes_ : int
        Number of nodes kept.
    n_iter_ : int
        Number of training intervals run (0 when the codebook is the samples).
    n_features_in_ : int
        Number of features seen during :meth:`fit`.

    Notes
    -----
    The rule as implemented (``N`` nodes, data ``x``, bounding box ``[l, h]``)::

        w_i ~ Uniform([l, h])                              i = 1..N
        for interval c = 1..C:
            eps_c = eps_0 (eps_C / eps_0)^((c-1)/(C-1));  p_c = p (1 - 2(c-1)/C)^+
            T draws (interval_epochs shuffled passes):
                k = argmin_i ||x - w_i||;  w_k += eps_c (x - w_k);  a_k += 1
            L = nodes with a_i / T < threshold / N, lowest first, at most ceil(N/4);
                if L is empty but some a_i / T > (2 - threshold) / N (a crowded
                cell): L = {the least active node}
            for i in L:   with prob. p_c:  w_i ~ Uniform([l, h])       (exploration)
                          else:  m = next most active node,
                                 w_i = w_m + s * rms_m * xi,  (split)
                                 xi a random unit direction in the data span
            stop when L has been empty for `patience` intervals
        refine: Lloyd iterations;  remove nodes that win no sample

    ``rms_m`` is the RMS distance of the samples node ``m`` won in the
    interval to it (the cell's radius), so the jump is ``s`` cell radii.

    With fewer samples than features the rule can run, exactly, in coordinates
    of the span of the data: a node is ``w = B^T c + r`` with ``r`` orthogonal
    to the data; a win moves ``c`` towards the sample and shrinks ``r`` by
    ``1 - eps``, and ``||x - w||^2 = ||z - c||^2 + ||r||^2``.  Data of up to
    2^20 values always do so when they have fewer samples than features (the
    paper's 190 windows of 4779 pixels), and otherwise run in float64 feature
    space.  Larger data use the span only where a cost model says it pays (its
    eigendecomposition is ``O(n^3)``); otherwise they run in their own dtype
    without a copy (float32 windows stay float32) through a vectorised kernel of
    the same rule, step for step, with the refinement's centroids accumulated in
    float64.  With ``max_interval`` bounding the intervals and one BLAS pass per
    refinement step, the cost of a fit grows linearly with the data
    (docs/benchmarks.md, "Training at scale").

    References
    ----------
    G. Heidemann and H. Ritter, "Efficient Vector Quantization Using the
    WTA-Rule with Activity Equalization", Neural Processing Letters 13(1),
    17-30, 2001.

    S. C. Ahalt, A. K. Krishnamurthy, P. Chen and D. E. Melton, "Competitive
    learning algorithms for vector quantization", Neural Networks 3, 277-290,
    1990.

    Examples
    --------
    >>> import numpy as np
    >>> from vplnet import AEVQuantizer
    >>> X = np.r_[np.zeros((20, 2)), np.ones((20, 2))]
    >>> vq = AEVQuantizer(n_nodes=2, random_state=0).fit(X)
    >>> sorted(vq.win_frequencies_.tolist())
    [0.5, 0.5]
    """

    _parameter_constraints = {
        "n_nodes": [Interval(Integral, 1, None, closed="left")],
        "algorithm": [StrOptions({"aev", "wta", "fscl"})],
        "n_intervals": [Interval(Integral, 1, None, closed="left")],
        "interval_epochs": [Interval(Integral, 1, None, closed="left")],
        "learning_rate": [tuple],
        "threshold": [Interval(Real, 0, 1, closed="neither")],
        "split_scale": [Interval(Real, 0, None, closed="left")],
        "explore_rate": [Interval(Real, 0, 1, closed="both")],
        "patience": [Interval(Integral, 1, None, closed="left")],
        "refine": ["boolean"],
        "max_interval": [Interval(Integral, 1, None, closed="left")],
        "tol": [Interval(Real, 0, 1, closed="left")],
        "random_state": ["random_state"],
    }

    def __init__(
        self,
        n_nodes=10,
        *,
        algorithm="aev",
        n_intervals=50,
        interval_epochs=2,
        learning_rate=(0.5, 0.01),
        threshold=0.5,
        split_scale=0.1,
        explore_rate=0.5,
        patience=3,
        refine=True,
        max_interval=4096,
        tol=1e-4,
        random_state=None,
    ):
        self.n_nodes = n_nodes
        self.algorithm = algorithm
        self.n_intervals = n_intervals
        self.interval_epochs = interval_epochs
        self.learning_rate = learning_rate
        self.threshold = threshold
        self.split_scale = split_scale
        self.explore_rate = explore_rate
        self.patience = patience
        self.refine = refine
        self.max_interval = max_interval
        self.tol = tol
        self.random_state = random_state

    # -- training -----------------------------------------------------------

    def _learning_rates(self):
        lr = self.learning_rate
        if len(lr) != 2 or not all(isinstance(v, Real) and 0 < v <= 1 for v in lr):
            raise ValueError(
                f"learning_rate={lr!r} should be a pair (start, end) of floats in (0, 1]."
            )
        return float(lr[0]), float(lr[1])

    def _schedule(self, c):
        """Learning rate and exploration probability of interval ``c`` (0-based)."""
        lr0, lr1 = self._learning_rates()
        frac = min(1.0, c / (self.n_intervals - 1)) if self.n_intervals > 1 else 1.0
        explore_p = self.explore_rate * max(0.0, 1.0 - 2.0 * c / self.n_intervals)
        return lr0 * (lr1 / lr0) ** frac, explore_p

    def _supervise(self, nodes, wins, dist_sum, explore_p, lo, hi, rng):
        """Activity supervision at the end of an interval; return the number of nodes moved."""
        if self.algorithm != "aev":
            return 0
        n_nodes = len(nodes.C)
        activity = wins / max(wins.sum(), 1)
        under = np.flatnonzero(activity < self.threshold / n_nodes)
        if len(under) == 0 and activity.max() > (2.0 - self.threshold) / n_nodes:
            # a crowded cell and no idle node: the least active node splits it
            under = np.array([int(np.argmin(activity))])
        under = under[np.argsort(activity[under], kind="stable")][: math.ceil(n_nodes / 4)]
        if len(under) == 0:
            return 0
        donors = np.setdiff1d(np.argsort(-activity, kind="stable"), under, assume_unique=True)
        donors = donors[np.argsort(-activity[donors], kind="stable")]
        for j, i in enumerate(under):
            if rng.random() < explore_p or len(donors) == 0:
                nodes.place(i, rng.uniform(lo, hi))
            else:
                m = donors[j % len(donors)]
                radius = math.sqrt(dist_sum[m] / max(wins[m], 1))
                nodes.split(i, m, self.split_scale * radius, rng)
        return len(under)

    @_fit_context(prefer_skip_nested_validation=True)
    def fit(self, X, y=None):
        """Train the codebook on ``X`` from a bounding-box start.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
        y : ignored

        Returns
        -------
        self : AEVQuantizer
        """
        X = validate_data(self, X, dtype=[np.float64, np.float32])
        self._learning_rates()
        rng = np.random.default_rng(check_random_state(self.random_state).randint(2**31))
        n_samples, n_features = X.shape
        n_nodes = min(self.n_nodes, n_samples)
        if n_nodes > 1 and n_samples <= 10 * n_nodes:
            Xf = np.asarray(X, dtype=np.float64)
            distinct, inverse = np.unique(Xf, axis=0, return_inverse=True)
            if self.n_nodes >= len(distinct):
                # as many nodes as distinct samples: the codebook is the samples
                # themselves (zero distortion, every node used once), which is
                # where the rule converges -- skip the training
                return self._set_codebook(X, Xf, distinct, inverse.ravel(), 0, rng)
        lo = X.min(axis=0).astype(np.float64)
        hi = X.max(axis=0).astype(np.float64)

        interval = min(self.interval_epochs * n_samples, self.max_interval)
        small = n_samples * n_features <= SMALL_DATA
        if n_samples < n_features and (
                small or _span_pays(n_samples, n_features, interval * self.n_intervals / 2)):
            Z, B = span_coordinates(X)  # float64
            wta = _kernels.wta_pass
        elif small:
            Z, B = np.ascontiguousarray(X, dtype=np.float64), None
            wta = _kernels.wta_pass
        else:  # large: no copy, the vectorised kernel in the data's dtype
            Z, B = np.ascontiguousarray(X), None
            wta = _direct_wta
        nodes = _Nodes(rng.uniform(lo, hi, size=(n_nodes, n_features)), B, dtype=Z.dtype)
        conscience = np.ones(n_nodes) if self.algorithm == "fscl" else _EMPTY

        stream = _SampleStream(n_samples, rng)
        calm = 0
        n_iter = 0
        for c in range(self.n_intervals):
            lr, explore_p = self._schedule(c)
            order = stream.take(interval)
            wins = np.zeros(n_nodes, dtype=np.int64)
            dist_sum = np.zeros(n_nodes)
            wta(Z, nodes.C, nodes.res_scale, nodes.res_norm2, order, lr, wins, dist_sum,
                conscience)
            n_moved = self._supervise(nodes, wins, dist_sum, explore_p, lo, hi, rng)
            n_iter = c + 1
            calm = calm + 1 if n_moved == 0 else 0
            if self.algorithm == "aev" and calm >= self.patience:
                break

        large = wta is _direct_wta
        if large:  # one product per pass; the rows' norms once
            norm_sum = squared_norm_sum(Z)

            def nearest():
                return best_matches(Z, nodes.C, norm_sum)
        else:
            def nearest():
                return np.argmin(nodes.squared_distances(Z), axis=1), None

        labels, distortion = nearest()
        if self.refine:
            for _ in range(20):
                self._centroids(nodes, Z, labels, large)
                new, new_distortion = nearest()
                changed = bool((new != labels).any())
                gain = None if distortion is None else distortion - new_distortion
                labels, distortion = new, new_distortion
                if not changed or (large and gain <= self.tol * distortion):
                    break

        used = np.unique(labels)
        remap = np.full(n_nodes, -1)
        remap[used] = np.arange(len(used))
        Xd = X if large else np.asarray(X, dtype=np.float64)
        return self._set_codebook(X, Xd, nodes.full_space()[used], remap[labels], n_iter, rng,
                                  inertia=distortion)

    @staticmethod
    def _centroids(nodes, Z, labels, large):
        """One batch step: every node that wins a sample moves to the mean of its samples
        (of large data, from cell sums accumulated in float64 in one pass)."""
        if not large:
            for i in np.unique(labels):
                nodes.centroid(i, Z[labels == i].mean(axis=0))
            return
        sums = _kernels.cell_sums(Z, labels, len(nodes.C))
        counts = np.bincount(labels, minlength=len(sums))
        for i in np.flatnonzero(counts):
            nodes.centroid(i, sums[i] / counts[i])

    def _set_codebook(self, X, Xf, centres, labels, n_iter, rng, inertia=None):
        """Store the trained codebook (every node wins a sample) and its statistics
        (``inertia``: the labels' distortion where the caller has it)."""
        n_samples = len(Xf)
        self.cluster_centers_ = centres.astype(X.dtype)
        self.labels_ = labels
        self.win_frequencies_ = np.bincount(labels, minlength=len(centres)) / n_samples
        if inertia is None:
            d = squared_distances(Xf, centres)
            inertia = d[np.arange(n_samples), labels].sum()
        self.inertia_ = float(inertia)
        self.n_nodes_ = len(centres)
        self.n_iter_ = n_iter
        self._tie_seed = int(rng.integers(2**31))
        return self

    @_fit_context(prefer_skip_nested_validation=True)
    def partial_fit(self, X, y=None):
        """Learn from the batch ``X`` (streaming training).

        The first call places ``n_nodes`` nodes uniformly in the batch's
        bounding box; later calls widen the box with each batch.  Every call
        runs one WTA pass over its batch; an interval of the rule in the class
        docstring ends once ``max(interval_epochs * len(first batch),
        20 * n_nodes)`` samples have been seen since the last one (so the
        activities are counts over enough samples), and then the activity
        supervision runs.  The learning rate and exploration probability decay
        with the number of intervals as in :meth:`fit`.  No node is removed
        while streaming (an unused node is re-positioned instead), so
        ``n_nodes_ == n_nodes`` and ``win_frequencies_`` counts all batches.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
        y : ignored

        Returns
        -------
        self : AEVQuantizer
        """
        first = not hasattr(self, "_stream")
        X = validate_data(self, X, dtype=[np.float64, np.float32], reset=first)
        self._learning_rates()
        Xf = np.ascontiguousarray(X, dtype=np.float64)
        n_nodes = self.n_nodes
        if first:
            rng = np.random.default_rng(check_random_state(self.random_state).randint(2**31))
            lo, hi = Xf.min(axis=0), Xf.max(axis=0)
            self._stream = {
                "rng": rng, "lo": lo, "hi": hi,
                "nodes": _Nodes(rng.uniform(lo, hi, size=(n_nodes, Xf.shape[1])), None),
                "conscience": np.ones(n_nodes) if self.algorithm == "fscl" else _EMPTY,
                "wins": np.zeros(n_nodes, np.int64),  # all batches
                "interval_wins": np.zeros(n_nodes, np.int64),
                "interval_dist": np.zeros(n_nodes),
                "interval_length": max(self.interval_epochs * len(Xf), 20 * n_nodes),
            }
            self.n_iter_ = 0
        s = self._stream
        s["lo"] = np.minimum(s["lo"], Xf.min(axis=0))
        s["hi"] = np.maximum(s["hi"], Xf.max(axis=0))
        lr, explore_p = self._schedule(self.n_iter_)
        nodes = s["nodes"]
        _kernels.wta_pass(Xf, nodes.C, nodes.res_scale, nodes.res_norm2,
                          s["rng"].permutation(len(Xf)), lr, s["interval_wins"],
                          s["interval_dist"], s["conscience"])
        if s["interval_wins"].sum() >= s["interval_length"]:
            self._supervise(nodes, s["interval_wins"], s["interval_dist"], explore_p,
                            s["lo"], s["hi"], s["rng"])
            s["wins"] += s["interval_wins"]
            s["interval_wins"][:] = 0
            s["interval_dist"][:] = 0.0
            self.n_iter_ += 1
        self.cluster_centers_ = nodes.full_space().astype(X.dtype)
        total = s["wins"] + s["interval_wins"]
        self.win_frequencies_ = total / total.sum()
        self.n_nodes_ = n_nodes
        self._tie_seed = int(s["rng"].integers(2**31))
        d = squared_distances(X, self.cluster_centers_)
        self.labels_ = argmin_random_ties(d, np.random.default_rng(self._tie_seed))
        self.inertia_ = float(d[np.arange(len(d)), self.labels_].sum())
        return self

    # -- saved state (see vplnet.nets._state) ---------------------------------

    def _get_state(self):
        """``(arrays, values)``: the codebook and its win frequencies; the tie seed, the
        inertia and the number of intervals (``labels_`` are the training data's)."""
        arrays = {"cluster_centers": self.cluster_centers_,
                  "win_frequencies": np.asarray(self.win_frequencies_, dtype=np.float64)}
        values = {"params": json_params(self)[0], "tie_seed": int(self._tie_seed),
                  "inertia": float(self.inertia_), "n_iter": int(self.n_iter_)}
        return arrays, values

    @classmethod
    def _from_state(cls, arrays, values):
        """The fitted quantiser of a :meth:`_get_state` state, without ``labels_``."""
        vq = cls(**params_from_json(values["params"]))
        vq.cluster_centers_ = arrays["cluster_centers"].copy()
        vq.n_features_in_ = vq.cluster_centers_.shape[1]
        vq.n_nodes_ = len(vq.cluster_centers_)
        vq.win_frequencies_ = arrays["win_frequencies"]
        vq.inertia_ = float(values["inertia"])
        vq.n_iter_ = int(values["n_iter"])
        vq._tie_seed = int(values["tie_seed"])
        return vq

    # -- inference ------------------------------------------------------------

    def _predict(self, X):
        d = squared_distances(X, self.cluster_centers_)
        return argmin_random_ties(d, np.random.default_rng(self._tie_seed))

    def predict(self, X):
        """Index of the best-match node of every sample; an exact tie is broken by chance.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)

        Returns
        -------
        labels : ndarray of shape (n_samples,)
        """
        check_is_fitted(self)
        X = validate_data(self, X, dtype=[np.float64, np.float32], reset=False)
        return self._predict(X)

    def transform(self, X):
        """Euclidean distance of every sample to every node.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)

        Returns
        -------
        distances : ndarray of shape (n_samples, n_nodes_)
        """
        check_is_fitted(self)
        X = validate_data(self, X, dtype=[np.float64, np.float32], reset=False)
        return np.sqrt(squared_distances(X, self.cluster_centers_))

    def fit_predict(self, X, y=None):
        """Fit and return the best-match node of every training sample."""
        return self.fit(X).labels_

    def quantization_error(self, X):
        """Mean squared distance of the samples in ``X`` to their best match."""
        check_is_fitted(self)
        X = validate_data(self, X, dtype=[np.float64, np.float32], reset=False)
        return float(squared_distances(X, self.cluster_centers_).min(axis=1).mean())

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.transformer_tags.preserves_dtype = ["float64", "float32"]
        return tags
