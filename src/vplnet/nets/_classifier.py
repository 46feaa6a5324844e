"""The VPL classifier of one label per window (the paper's classifier)."""

import numpy as np
from sklearn.base import ClassifierMixin, _fit_context
from sklearn.preprocessing import LabelEncoder
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import validate_data

from ._state import StateError
from ._vpl import _BaseVPL

__all__ = ["VPLClassifier"]


class VPLClassifier(ClassifierMixin, _BaseVPL):
    """The VPL classifier: best match -> the cell's PCA net -> the cell's LLM expert.

    A window ``x`` is assigned to its best-match reference vector ``r_n(x)``
    (vector quantisation by :class:`AEVQuantizer`), projected on the
    ``n_pca`` principal components of that cell (a :class:`SangerPCA` net),
    and mapped by the cell's :class:`LocalLinearMap` expert to one output
    channel per class; the class is the channel with the largest output.  The
    stages are trained one after the other: VQ and PCA unsupervised, then the
    LLM nets on one-hot targets.  ``n_vq=1`` is the paper's plain-PCA
    baseline.  A classification costs ``n_vq + n_pca`` filter operations
    (scalar products with a window), whatever ``n_vq * n_pca`` detectors were
    learned.

    Parameters
    ----------
    n_vq : int, default=12
        Number of reference vectors (VQ cells).  Cells that win no training
        window are removed (``n_cells_``).  Must not exceed the number of
        training windows.
    n_pca : int, default=8
        Principal components per cell (fewer in a cell of ``n_pca`` windows or
        less, whose data have lower rank).
    n_llm : int, default=20
        Nodes per LLM expert (pruned to the nodes that win training data).
    vq_algorithm : {"aev", "wta", "fscl"}, default="aev"
        Quantiser of the first stage (the paper: AEV).
    pca_solver : {"auto", "exact", "randomized", "gha"}, default="auto"
        ``"gha"`` is the paper's Sanger's rule; ``"exact"`` the SVD it
        converges to; ``"randomized"`` the same components by a randomized SVD
        (``O(n d q)`` instead of ``O(n d min(n, d))``); ``"auto"``, the
        default, is ``"exact"`` except for cells large enough that the
        randomized solver is at least 4 times cheaper (thousands of windows of
        thousands of pixels; see :class:`SangerPCA`).  The closed-form solvers
        give the converged nets, faster (see ``benchmarks/bench_training.py``).
    llm_solver : {"lstsq", "online"}, default="lstsq"
        ``"online"`` is the LLM learning rule; ``"lstsq"`` the ridge
        least-squares solution it approaches, faster and exact.
    llm_mode : {"wta", "soft"}, default="wta"
        Winner-take-all LLM (the paper's reading) or soft-max gating.
    llm_alpha : float, default=1e-3
        Relative ridge penalty of the LLM matrices (see :class:`LocalLinearMap`).
    partial_fit_buffer : int, default=2000
        Windows of :meth:`partial_fit`'s warm start: the first ones are kept and
        fitted once as by :meth:`fit` (when they are all in, or at the first use of the
        model before that), the rest streamed (see :mod:`vplnet.nets._online`;
        2000 windows of 81 x 59 are 38 MB).
    train_shifts : int, default=0
        Beyond the paper: also train on every window shifted by 1 to ``train_shifts``
        pixels up, down, left and right (``4 * train_shifts`` copies, edge pixels
        repeated), since a hand or an object is never centred exactly in the window.
        ``cell_sizes_`` count the copies.  See docs/benchmarks.md for what it brings.
    window_shape : tuple of int, default=(59, 81)
        Height and width of a window (81 x 59 pixels as in the paper); used by
        ``train_shifts`` only.
    descriptor : transformer or None, default=None
        The descriptor stage before the VQ (beyond the paper): a transformer of windows to
        feature vectors, e.g. :class:`vplnet.features.HOG`; cloned and fitted on the
        training windows (``descriptor_``).  Every method still takes windows; the reference
        vectors, the PCA nets and :meth:`reconstruction_error` live in its output space.
        ``None`` (the paper) classifies the grey values themselves, as
        :class:`vplnet.features.Raw` does.
    cell_assignment : {"nearest", "reconstruction", "soft"}, default="nearest"
        How a window picks its cell at prediction: ``"nearest"``, the best-match
        reference vector (the paper; ``N_VQ + N_PCA`` filter operations), or
        ``"reconstruction"`` (beyond the paper), the cell whose PCA net reconstructs
        it best, as in Kambhatla & Leen's VQPCA (``N_VQ (N_PCA + 1)`` operations), or
        ``"soft"`` (beyond the paper), a mixture of every cell's expert weighted by how
        well the cell reconstructs the window (``exp(-residual / tau)``, normalised; the
        expert of the best cell dominates, its neighbours' blend in near a cell border).
        ``features`` and ``reconstruction_error`` use the best-reconstructing cell for
        both.  See docs/benchmarks.md for what each brings.
    cell_softness : float > 0, default=0.2
        ``cell_assignment="soft"``: the temperature ``tau`` as a multiple of the training
        windows' mean squared distance to the mean of their cell (learned in ``fit``);
        small values approach ``"reconstruction"``, large ones average all experts.
    verbose : int, default=0
        ``1``: :meth:`fit` prints a line per stage (descriptor, VQ, the cells' PCA and
        LLM nets) with its time, and the windows per second of the whole fit, to
        standard output, as scikit-learn's estimators do.
    random_state : int, RandomState instance or None, default=None

    Attributes
    ----------
    classes_ : ndarray of shape (n_classes,)
        Class labels, in channel order.
    descriptor_ : transformer or None
        The fitted clone of ``descriptor``.
    reference_vectors_ : ndarray of shape (n_cells_, n_descriptor_features)
        The VQ reference vectors (in the descriptor's space; windows without one).
    quantizer_ : AEVQuantizer
    pca_nets_ : list of SangerPCA or None
        The PCA net of each cell (``None`` for a cell of one window).
    llm_nets_ : list of LocalLinearMap
        The LLM expert of each cell.
    n_cells_ : int
        Number of cells kept.
    cell_sizes_ : ndarray of shape (n_cells_,)
        Training windows per cell.
    cell_variances_ : ndarray of shape (n_cells_,)
        Each cell's total variance on its training windows (the trace of their covariance,
        in the descriptor's space): with the PCA nets' variances, the cells' probabilistic
        PCA of :meth:`novelty_score`.
    n_features_in_ : int

    References
    ----------
    G. Heidemann and H. Ritter, "Learning to Recognise Objects and Situations
    to Control a Robot End-Effector", Kuenstliche Intelligenz 2, 24-29, 2003.

    Examples
    --------
    >>> import numpy as np
    >>> from vplnet import VPLClassifier
    >>> rng = np.random.default_rng(0)
    >>> X = np.r_[rng.normal(0, 1, (40, 6)), rng.normal(4, 1, (40, 6))]
    >>> y = np.r_[np.zeros(40), np.ones(40)]
    >>> clf = VPLClassifier(n_vq=2, n_pca=2, n_llm=4, random_state=0).fit(X, y)
    >>> clf.score(X, y)
    1.0
    """

    @_fit_context(prefer_skip_nested_validation=True)
    def fit(self, X, y):
        """Train the VQ, the PCA nets and the LLM experts on windows ``X``, labels ``y``.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
        y : array-like of shape (n_samples,)

        Returns
        -------
        self : VPLClassifier
        """
        X, y = validate_data(self, X, y, dtype=[np.float64, np.float32])
        check_classification_targets(y)
        enc = LabelEncoder().fit(y)
        self.classes_ = enc.classes_
        codes = enc.transform(y)
        Y = np.zeros((len(y), len(self.classes_)))
        Y[np.arange(len(y)), codes] = 1.0
        self.__dict__.pop("_online", None)  # a new fit ends any stream
        self._fit_vpl(X, Y)
        return self

    def partial_fit(self, X, y, classes=None):
        """Learn from one batch of windows (streaming; see :mod:`vplnet.nets._online`).

        The first ``partial_fit_buffer`` windows are fitted as by :meth:`fit`, once:
        when they are all in, or at the first use of the model before that (any
        inference, a model file, or reading a fitted attribute such as
        ``reference_vectors_``), so many small batches cost one fit.  After them the
        VQ and PCA nets stay and every window trains the LLM experts, exactly
        as least squares on all windows seen.  A model trained by :meth:`fit` goes on
        the same way (one loaded from a file cannot: it keeps no training statistics).

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
        y : array-like of shape (n_samples,)
        classes : array-like of shape (n_classes,), required on the first call
            Every class of the stream (the channels are fixed by it), as in
            scikit-learn's ``SGDClassifier.partial_fit``.

        Returns
        -------
        self : VPLClassifier
        """
        first = not hasattr(self, "classes_")
        if first:
            self._validate_params()
            if classes is None:
                raise ValueError("classes is required on the first call of partial_fit: "
                                 "every class of the stream (the channels are fixed by it).")
        X, y = validate_data(self, X, y, dtype=[np.float64, np.float32], reset=first)
        if first:
            self.classes_ = np.unique(np.asarray(classes))
        unknown = np.setdiff1d(y, self.classes_)
        if len(unknown):
            raise ValueError(f"y holds label(s) {unknown.tolist()} not in classes "
                             f"{self.classes_.tolist()}.")
        Y = np.zeros((len(y), len(self.classes_)))
        Y[np.arange(len(y)), np.searchsorted(self.classes_, y)] = 1.0
        self._partial_fit_vpl(X, Y)
        return self

    def channel_outputs(self, X):
        """The output channels, one per class (in ``classes_`` order).

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)

        Returns
        -------
        Y : ndarray of shape (n_samples, n_classes)
        """
        return self._channels(self._input_features(X))

    def decision_function(self, X):
        """The channel outputs; for two classes, channel 1 minus channel 0 (scikit-learn's form).

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)

        Returns
        -------
        scores : ndarray of shape (n_samples, n_classes) or (n_samples,)
        """
        Y = self.channel_outputs(X)
        if len(self.classes_) == 2:
            return Y[:, 1] - Y[:, 0]
        return Y

    def predict(self, X):
        """The class of the channel with the largest output.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)

        Returns
        -------
        y : ndarray of shape (n_samples,)
        """
        channels = self.channel_outputs(X)
        return self.classes_[np.argmax(channels, axis=1)]

    # -- saved state (see vplnet.nets._vpl_state) -------------------------------

    def _output_state(self):
        classes = np.asarray(self.classes_)
        kind = classes.dtype.kind
        if kind == "O":
            if not all(isinstance(v, str) for v in classes):
                raise StateError(
                    f"classes_ of {type(self).__name__} hold non-str objects "
                    f"({sorted({type(v).__name__ for v in classes})}); only numbers, bools "
                    "and str can be stored without pickle.")
            stored = classes.astype(str)
        elif kind in "biufUS":
            stored = classes
        else:
            raise StateError(f"classes_ have dtype {classes.dtype}; expected numbers, bools "
                             "or str.")
        names = [str(v) for v in classes]
        fields = {"classes": classes.tolist() if kind in "biufO" else names,
                  "channels": {"names": names, "groups": None}}
        return ({"classes": stored}, fields,
                {"classes_dtype": "object" if kind == "O" else stored.dtype.str})

    def _restore_outputs(self, arrays, values, state):
        classes = arrays["classes"]
        if state["classes_dtype"] == "object":
            classes = classes.astype(object)
        self.classes_ = classes
