"""The descriptor stage: fixed functions of one window, between the window and the nets.

A descriptor maps windows -- the rows of ``X``, each a grey image of ``window_shape``
(height, width) flattened row by row, as :meth:`vplnet.data.Window.apply_many` makes them --
to feature vectors: ``(n, height * width) -> (n, n_features_out_)``.  It learns nothing
from the data (``fit`` only checks the shape), so a model file stores its parameters alone,
as JSON (:meth:`WindowDescriptor.to_dict`, ``_registry.descriptor_from_dict``), and the same
parameters give the same features on any machine.

Every descriptor is a scikit-learn transformer: it works in a ``Pipeline`` before any
classifier, and as the ``descriptor`` parameter of :class:`vplnet.VPLClassifier` and
:class:`vplnet.HandCameraClassifier`, which then store it with the nets.
"""

from __future__ import annotations

import numbers

import numpy as np
from sklearn.base import BaseEstimator, TransformerMixin, _fit_context
from sklearn.utils._param_validation import InvalidParameterError
from sklearn.utils.validation import check_is_fitted, validate_data

__all__ = ["Raw", "WindowDescriptor", "check_window_shape", "feature_rows"]


def check_window_shape(window_shape, *, name="window_shape"):
    """``window_shape`` as a pair of positive ints ``(height, width)``, or ValueError."""
    ok = (not isinstance(window_shape, (str, bytes)) and hasattr(window_shape, "__len__")
          and len(window_shape) == 2
          and all(isinstance(v, numbers.Integral) and not isinstance(v, bool) and v >= 1
                  for v in window_shape))
    if not ok:
        raise ValueError(f"{name}={window_shape!r} should be (height, width), two positive "
                         "integers, e.g. (59, 81) for the paper's 81 x 59 window.")
    return int(window_shape[0]), int(window_shape[1])


class WindowDescriptor(TransformerMixin, BaseEstimator):
    """Base class of the descriptors: windows ``(n, height * width)`` to features ``(n, d)``.

    Subclasses take ``window_shape`` (height, width) as a parameter where the layout of the
    window matters, and implement :meth:`_n_features_out` and :meth:`_describe`.  ``fit``
    validates the parameters and the window length; ``transform`` validates ``X`` and calls
    ``_describe`` on a C-contiguous float32 or float64 array (the dtype of the input is
    kept: float32 windows give float32 features).

    Attributes
    ----------
    n_features_in_ : int
        Window length, ``height * width``.
    n_features_out_ : int
        Length of one feature vector.
    """

    _parameter_constraints: dict = {}

    # -- what a subclass provides ----------------------------------------------------------
    def _n_features_out(self, n_features_in):
        """Length of the feature vector of one window of ``n_features_in`` pixels."""
        raise NotImplementedError

    def _describe(self, X):
        """Features of validated windows ``X`` (C-contiguous float32/float64, 2-D).

        Prior validation of the data is assumed.  Returns an array of shape
        ``(len(X), n_features_out_)`` in ``X``'s dtype.
        """
        raise NotImplementedError

    def _check_shape(self, n_features):
        """Raise ValueError when a window of ``n_features`` pixels does not fit the
        descriptor's parameters (e.g. ``window_shape``)."""
        shape = getattr(self, "window_shape", None)
        if shape is None:
            return
        h, w = check_window_shape(shape)
        if h * w != n_features:
            raise ValueError(
                f"{type(self).__name__}(window_shape={tuple(shape)!r}) describes windows of "
                f"{h} x {w} = {h * w} pixels, but X has {n_features} features; set "
                "window_shape to the (height, width) of the windows.")

    # -- the scikit-learn contract ---------------------------------------------------------
    @_fit_context(prefer_skip_nested_validation=True)
    def fit(self, X, y=None):
        """Check the windows' length against the parameters (nothing is learned).

        Parameters
        ----------
        X : array-like of shape (n_samples, height * width)
        y : ignored

        Returns
        -------
        self
        """
        X = validate_data(self, X, dtype=[np.float64, np.float32])
        self._check_shape(X.shape[1])
        self._check_windows(X)
        self.n_features_out_ = int(self._n_features_out(X.shape[1]))
        return self

    def _check_windows(self, X):
        """Raise ValueError for validated training windows the parameters cannot describe
        (e.g. negative grey values for a square root); nothing by default."""

    def fitted_for(self, n_features_in):
        """Fit for windows of ``n_features_in`` pixels without data (what :meth:`fit` learns
        from ``X`` is its width), e.g. when a model file is read.

        Returns
        -------
        self

        Raises
        ------
        ValueError
            Invalid parameters, or windows of that length do not fit them.
        """
        try:
            self._validate_params()
        except InvalidParameterError as e:
            raise ValueError(str(e)) from None
        self._check_shape(int(n_features_in))
        self.n_features_in_ = int(n_features_in)
        self.n_features_out_ = int(self._n_features_out(self.n_features_in_))
        return self

    def transform(self, X):
        """Features of every window.

        Parameters
        ----------
        X : array-like of shape (n_samples, height * width)

        Returns
        -------
        F : ndarray of shape (n_samples, n_features_out_)
            float32 for float32 windows, else float64.
        """
        check_is_fitted(self)
        if not (type(X) is np.ndarray and X.ndim == 2 and X.dtype in (np.float32, np.float64)
                and X.flags.c_contiguous and X.shape[1] == self.n_features_in_):
            X = validate_data(self, X, dtype=[np.float64, np.float32], reset=False,
                              order="C")
        return self._describe(X)

    def __sklearn_is_fitted__(self):
        return hasattr(self, "n_features_out_")

    # -- pictures --------------------------------------------------------------------------
    #: One sentence on what :meth:`feature_image` draws (None: it draws nothing).
    feature_image_text = None

    def feature_image(self, features, *, window_shape=None):
        """A picture of feature vectors as the window they describe.

        What a descriptor can picture (a reference vector, a cell mean, a principal
        component of its space) depends on its layout, so each descriptor says how:
        :class:`Raw` reshapes to the window, :class:`HOG` draws orientation glyphs.  This
        base raises NotImplementedError: a descriptor without a picture of its features.

        Parameters
        ----------
        features : array-like of shape (n_features_out_,) or (n, n_features_out_)
            Vectors of the descriptor's output space (they may be negative).
        window_shape : (int, int), optional
            ``(height, width)`` of the windows, where the descriptor has no
            ``window_shape`` of its own.

        Returns
        -------
        image : ndarray of shape (H, W) or (n, H, W)
            One float64 image per vector, of the window's aspect.

        Raises
        ------
        NotImplementedError
            The descriptor has no picture of its features.
        """
        raise NotImplementedError(
            f"{type(self).__name__} has no picture of its feature vectors (it defines no "
            "feature_image)")

    def get_feature_names_out(self, input_features=None):
        """``descriptorname0``, ``descriptorname1``, ... (one per output feature)."""
        check_is_fitted(self)
        prefix = type(self).__name__.lower()
        return np.array([f"{prefix}{i}" for i in range(self.n_features_out_)], dtype=object)

    # -- JSON ------------------------------------------------------------------------------
    def to_dict(self):
        """The descriptor as JSON-compatible data: ``{"name": ..., "params": {...}}``.

        Tuples become lists; a nested descriptor becomes its own dict.
        """
        return {"name": type(self).__name__,
                "params": {k: _jsonable(v) for k, v in self.get_params(deep=False).items()}}


def _jsonable(v):
    if isinstance(v, WindowDescriptor):
        return v.to_dict()
    if v is None or isinstance(v, (bool, str)):
        return v
    if isinstance(v, numbers.Integral):
        return int(v)
    if isinstance(v, numbers.Real):
        return float(v)
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    raise TypeError(f"descriptor parameter value {v!r} ({type(v).__name__}) cannot be "
                    "stored as JSON")


class Raw(WindowDescriptor):
    """The identity: the window's grey values are the features (the paper's input).

    Examples
    --------
    >>> import numpy as np
    >>> from vplnet.features import Raw
    >>> X = np.arange(6, dtype=np.float32).reshape(2, 3)
    >>> Raw().fit_transform(X) is X
    True
    """

    def _n_features_out(self, n_features_in):
        return n_features_in

    def _describe(self, X):
        return X

    feature_image_text = "the window's grey values"

    def feature_image(self, features, *, window_shape=None):
        """The feature vectors as windows: each reshaped to ``window_shape``.

        Parameters
        ----------
        features : array-like of shape (height * width,) or (n, height * width)
        window_shape : (int, int)
            ``(height, width)`` of the windows (Raw has none of its own).

        Returns
        -------
        image : ndarray of shape (height, width) or (n, height, width)
            float64.

        Raises
        ------
        ValueError
            No ``window_shape``, or vectors of another length than ``height * width``.
        """
        if window_shape is None:
            raise ValueError("Raw.feature_image needs window_shape=(height, width): the raw "
                             "features are the window's pixels, in an unknown shape.")
        h, w = check_window_shape(window_shape)
        F = feature_rows(features, h * w, type(self).__name__)
        images = F.reshape(len(F), h, w)
        return images[0] if np.ndim(features) == 1 else images


def feature_rows(features, n_features, name):
    """``features`` as a finite float64 array (n, n_features) (one row for a 1-D vector),
    or ValueError naming the descriptor and the expected length."""
    F = np.asarray(features, dtype=np.float64)
    if F.ndim not in (1, 2) or F.shape[-1] != n_features:
        raise ValueError(f"{name}.feature_image: features of shape {F.shape}; expected "
                         f"({n_features},) or (n, {n_features}) vectors of its output space.")
    if not np.all(np.isfinite(F)):
        raise ValueError(f"{name}.feature_image: the features contain NaN or infinity.")
    return F.reshape(-1, n_features)
