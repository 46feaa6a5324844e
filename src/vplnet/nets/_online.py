"""Streaming training of a VPL (``partial_fit``): a set larger than memory, batch by batch.

The stream is learnt in two phases:

1. **Warm start.**  The first ``buffer_size`` windows are kept (float32) and the VPL is
   fitted on them exactly as :meth:`fit` does, lazily: once, when the buffer fills, or
   before that at the first use of the model -- any inference (``predict``,
   ``channel_outputs``, ``features``, ...), :func:`~vplnet.io.save_model`, or reading a
   fitted attribute such as ``reference_vectors_`` (``_BaseVPL.__getattr__`` calls
   :meth:`OnlineVPL.fitted_attribute`; the gate of inference, ``check_is_fitted``, reads
   one).  So a model is usable after the first call, a stream no longer than the buffer
   gives exactly ``fit``'s result, and a model used between batches is exactly the fit on
   the windows so far; a batch after such a use drops that fit's attributes (they are
   stale), and the next use fits the buffer again.  Many small batches without a use in
   between cost one fit, not one per batch (quadratic in the stream's length).  An error
   of the fit (a descriptor that does not fit the windows, say) is raised by the use or
   the batch that runs it.
2. **Streaming.**  Once the buffer is full, the unsupervised stages -- the reference
   vectors, the cells' PCA nets and the LLM nodes' positions -- are kept as the warm start
   made them, the buffer is dropped, and every later window trains the supervised stage:
   each LLM keeps the sufficient statistics of its least-squares problem (per node for the
   winner-take-all LLM, jointly for the soft-max one; a few hundred numbers per node), so
   after any number of batches its outputs and Jacobians are *exactly* what
   :func:`~vplnet.nets._llm.fit_llm_outputs` gives on all windows seen (buffer included)
   with those features.  With ``llm_solver="online"`` the LLMs instead continue the
   paper's online output rule at the rate that ends its schedule.

Why freeze the unsupervised stages: they only need to cover the window distribution, which a
few thousand shuffled windows do, while letting them move makes the features the LLMs were
trained on drift -- measured on COIL-20 (a 240-window warm start of 360, batches of 32), a
moving VQ + incremental PCA lost 4-10 points of test accuracy against the frozen warm start,
whereas the frozen stages with streamed LLM statistics only gain.  Memory is the buffer plus
``O(n_vq * (n_pca * n_features + n_llm * (n_pca + 1) * (n_pca + n_channels)))`` plus one
batch, whatever the length of the stream (``benchmarks/bench_streaming.py`` measures it).

:class:`OnlineVPL` holds the state; :meth:`~vplnet.nets._vpl._BaseVPL._partial_fit_vpl`
exports it as the same fitted attributes as :meth:`fit`, so inference, model files and plots
do not know how a model was trained.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from . import _kernels
from ._common import squared_distances
from ._llm import soft_gates

# the LLM output rule's rate while streaming (llm_solver="online"): the end rate of
# fit_llm_outputs' schedule
_STREAM_EPS = 0.01

# read by scikit-learn's input validation (with a default) while partial_fit's buffer
# fills: they are no fitted attributes, and reading them must not fit the warm start
_NOT_FITTED_ATTRIBUTES = frozenset({"feature_names_in_", "n_features_in_"})


class _WTAStats:
    """Sufficient statistics of a winner-take-all LLM's per-node least squares."""

    def __init__(self, n_nodes, q, n_out):
        self.n = np.zeros(n_nodes)
        self.sx = np.zeros((n_nodes, q))
        self.sy = np.zeros((n_nodes, n_out))
        self.sxx = np.zeros((n_nodes, q, q))
        self.sxy = np.zeros((n_nodes, q, n_out))
        self.y_sum = np.zeros(n_out)

    def add(self, P, Y, labels):
        np.add.at(self.n, labels, 1.0)
        np.add.at(self.sx, labels, P)
        np.add.at(self.sy, labels, Y)
        np.add.at(self.sxx, labels, P[:, :, None] * P[:, None, :])
        np.add.at(self.sxy, labels, P[:, :, None] * Y[:, None, :])
        self.y_sum += Y.sum(axis=0)

    def solve(self, centres, alpha):
        """``(outputs, jacobians)`` as :func:`fit_llm_outputs` (``lstsq``, ``wta``) gives."""
        n_nodes, q = self.sx.shape
        n_out = self.sy.shape[1]
        outputs = np.tile(self.y_sum / max(self.n.sum(), 1.0), (n_nodes, 1))
        jacobians = np.zeros((n_nodes, n_out, q))
        for k in np.flatnonzero(self.n > 0):
            n = self.n[k]
            mx, my = self.sx[k] / n, self.sy[k] / n
            if n > 1:
                G = self.sxx[k] - n * np.outer(mx, mx)
                B = self.sxy[k] - n * np.outer(mx, my)
                lam = alpha * float(np.trace(G)) / q  # alpha * mean offset^2 * n
                G.flat[:: q + 1] += lam
                try:
                    if lam <= 0:
                        raise np.linalg.LinAlgError
                    jacobians[k] = scipy.linalg.solve(G, B, assume_a="pos",
                                                      check_finite=False).T
                except np.linalg.LinAlgError:  # no spread (repeated windows) or no ridge
                    jacobians[k] = (np.linalg.pinv(G) @ B).T
            outputs[k] = my + jacobians[k] @ (centres[k] - mx)
        return outputs, jacobians


class _SoftStats:
    """Sufficient statistics of a soft-max LLM's joint ridge least squares."""

    def __init__(self, n_nodes, q, n_out):
        m = n_nodes * (q + 1)
        self.AtA = np.zeros((m, m))
        self.AtY = np.zeros((m, n_out))
        self.sq_offset = 0.0  # sum over windows of ||x - winning centre||^2
        self.n = 0

    def add(self, P, Y, centres, sigma):
        n, q = P.shape
        d2 = squared_distances(P, centres)
        g = soft_gates(d2, sigma)
        dx = P[:, None, :] - centres[None, :, :]
        A = np.concatenate([g[:, :, None], g[:, :, None] * dx], axis=2).reshape(n, -1)
        self.AtA += A.T @ A
        self.AtY += A.T @ Y
        self.sq_offset += float(d2.min(axis=1).sum())
        self.n += n

    def solve(self, n_nodes, q, alpha):
        """``(outputs, jacobians)`` as :func:`fit_llm_outputs` (``lstsq``, ``soft``) gives."""
        lam = alpha * self.n * (self.sq_offset / (self.n * q))
        penalty = np.tile(np.r_[1e-10, np.ones(q)], n_nodes)
        M = self.AtA.copy()
        M.flat[:: M.shape[0] + 1] += np.maximum(lam, 1e-12) * penalty
        theta = scipy.linalg.solve(M, self.AtY, assume_a="pos", check_finite=False)
        theta = theta.reshape(n_nodes, q + 1, -1)
        return theta[:, 0, :].copy(), np.ascontiguousarray(theta[:, 1:, :].transpose(0, 2, 1))


def llm_statistics(llm, P, Y):
    """The least-squares statistics of a fitted ``lstsq`` LLM's training data ``(P, Y)``."""
    centres = np.asarray(llm.centers_, dtype=np.float64)
    P = np.asarray(P, dtype=np.float64)
    Y = np.asarray(Y, dtype=np.float64)
    if llm.mode == "wta":
        stats = _WTAStats(len(centres), P.shape[1], Y.shape[1])
        stats.add(P, Y, llm.quantizer_.labels_)
    else:
        stats = _SoftStats(len(centres), P.shape[1], Y.shape[1])
        stats.add(P, Y, centres, llm.sigma_)
    return stats


class OnlineVPL:
    """The streaming state of one VPL.

    Parameters
    ----------
    estimator : _BaseVPL
        The VPL being trained (its parameters, and its ``_fit_vpl`` for the warm start).
    n_features, n_out : int
        Window size and number of channels.
    buffer_size : int
        Windows of the warm start.
    """

    def __init__(self, estimator, n_features, n_out, buffer_size):
        self.est = estimator
        self.n_features, self.n_out = n_features, n_out
        self.buffer_size = int(buffer_size)
        self.buffer_X = np.empty((0, n_features), dtype=np.float32)
        self.buffer_Y = np.empty((0, n_out))
        self.streaming = False
        self.n_samples_seen = 0
        self.stats = None
        self.cell_sizes = None
        self.fitted_on = 0  # buffer windows the estimator's nets are fitted on (0: none)
        self.fit_names = set()  # the estimator attributes a warm-start fit sets

    @classmethod
    def after_fit(cls, estimator):
        """The stream of an estimator trained by :meth:`fit`: its nets are the warm start."""
        pk = estimator._packed[np.dtype(np.float64)]
        self = cls(estimator, pk.means.shape[1], pk.outputs[0].shape[1], 0)
        self.n_samples_seen = int(np.sum(estimator.cell_sizes_))
        self._start_streaming()
        return self

    def update(self, X, Y):
        """Learn from the batch ``X`` (float32/64, (b, n_features)) with channel targets ``Y``.

        Returns True when the streamed LLMs must be exported by :meth:`llm_arrays`; False
        while the buffer fills: its fit is then left to the first use (:attr:`pending`,
        :meth:`fitted_attribute`), or nothing is fitted yet when fewer windows than
        reference vectors have come.
        """
        self.n_samples_seen += len(X)
        if not self.streaming:
            room = self.buffer_size - len(self.buffer_X)
            if len(X):
                self.buffer_X = np.vstack([self.buffer_X, np.asarray(X[:room], np.float32)])
                self.buffer_Y = np.vstack([self.buffer_Y, Y[:room]])
                self._drop_stale_fit()
            if len(self.buffer_X) < self.buffer_size:
                return False
            # the buffer is full: its fit is the warm start; it seeds the statistics
            self.fit_pending()
            self._start_streaming()
            X, Y = X[room:], Y[room:]
        if len(X):
            self._stream(np.asarray(X, dtype=np.float64), Y)
        return True

    @property
    def pending(self):
        """Whether the buffer holds windows the estimator's nets are not fitted on (and
        enough of them for the reference vectors)."""
        return (not self.streaming and len(self.buffer_X) >= self.est.n_vq
                and self.fitted_on != len(self.buffer_X))

    def fit_pending(self):
        """Fit the VPL on the buffer (as :meth:`fit` does) when that fit is pending."""
        if not self.pending:
            return
        est = self.est
        before = set(est.__dict__)
        try:
            est._fit_vpl(self.buffer_X, self.buffer_Y)  # one BLAS thread, as every fit
        finally:  # what a failed fit left goes with the rest at the next batch
            self.fit_names |= set(est.__dict__) - before
        self.fitted_on = len(self.buffer_X)

    def _drop_stale_fit(self):
        """New windows in the buffer: the fitted attributes no longer describe it."""
        for name in self.fit_names:
            self.est.__dict__.pop(name, None)
        self.fitted_on = 0

    def fitted_attribute(self, name):
        """The estimator's attribute ``name``, read where it has none (its ``__getattr__``):
        a fitted attribute (public and ending in ``_``, or one a fit sets) fits the pending
        warm start first.  AttributeError when it still has none."""
        est = self.est
        fitted = (name in self.fit_names or name == "_packed"
                  or (name.endswith("_") and not name.startswith("_")
                      and name not in _NOT_FITTED_ATTRIBUTES))
        if fitted and self.pending:
            try:
                self.fit_pending()
            except AttributeError as e:  # hasattr would read it as "not fitted"
                raise RuntimeError(f"the warm-start fit of partial_fit failed: {e}") from e
            if name in est.__dict__:
                return est.__dict__[name]
        raise AttributeError(f"{type(est).__name__!r} object has no attribute {name!r}",
                             name=name, obj=est)

    def _start_streaming(self):
        """Phase 2 from the estimator's fitted nets (the warm start's, or :meth:`fit`'s)."""
        est = self.est
        self.cell_sizes = np.asarray(est.cell_sizes_, dtype=np.int64).copy()
        if est.llm_solver == "lstsq":  # fit left the statistics of its windows
            self.stats = est._llm_stats
        else:  # the online rule goes on from the fitted solution
            self.stats = [None] * len(est.llm_nets_)
            self.outputs = [np.array(m.outputs_, dtype=np.float64) for m in est.llm_nets_]
            self.jacobians = [np.array(m.jacobians_, dtype=np.float64) for m in est.llm_nets_]
        self.buffer_X = self.buffer_Y = None
        self.streaming = True

    def _stream(self, X, Y):
        X = self.est._describe(X)  # the buffer keeps windows; the nets see features
        if self.est.llm_solver == "lstsq":
            self._add(X, Y)
            return
        cells, P = self.est._cells_features(X)
        for c in np.unique(cells):
            idx = cells == c
            m = self.est.llm_nets_[c]
            Pc, Yc = np.ascontiguousarray(P[idx]), np.ascontiguousarray(Y[idx])
            centres = np.ascontiguousarray(m.centers_, dtype=np.float64)
            delta = float(np.mean(squared_distances(Pc, centres).min(axis=1))) + 1e-12
            order = self.est._stream_rng.permutation(len(Pc))
            if m.mode == "wta":
                _kernels.llm_wta_pass(Pc, Yc, centres, self.outputs[c], self.jacobians[c],
                                      order, _STREAM_EPS, _STREAM_EPS, delta)
            else:
                _kernels.llm_soft_pass(Pc, Yc, centres, self.outputs[c], self.jacobians[c],
                                       order, _STREAM_EPS, _STREAM_EPS, m.sigma_, delta)
            self.cell_sizes[c] += int(idx.sum())

    def _add(self, X, Y):
        cells, P = self.est._cells_features(X)
        for c in np.unique(cells):
            idx = cells == c
            m = self.est.llm_nets_[c]
            centres = np.asarray(m.centers_, dtype=np.float64)
            if m.mode == "wta":
                labels = squared_distances(P[idx], centres).argmin(axis=1)
                self.stats[c].add(P[idx], Y[idx], labels)
            else:
                self.stats[c].add(P[idx], Y[idx], centres, m.sigma_)
            self.cell_sizes[c] += int(idx.sum())

    def llm_arrays(self):
        """``(outputs, jacobians)`` per cell, from the statistics or the online rule."""
        est = self.est
        out = []
        for c, m in enumerate(est.llm_nets_):
            if self.stats[c] is None:
                out.append((self.outputs[c].copy(), self.jacobians[c].copy()))
            elif m.mode == "wta":
                out.append(self.stats[c].solve(np.asarray(m.centers_, np.float64),
                                               est.llm_alpha))
            else:
                q = self.stats[c].AtA.shape[0] // len(m.centers_) - 1
                out.append(self.stats[c].solve(len(m.centers_), q, est.llm_alpha))
        return out
