"""Histograms of oriented gradients (HOG): a compiled, batched descriptor equal to scikit-image's.

:class:`HOG` computes, for every window of a batch, the descriptor of Dalal & Triggs (2005)
as :func:`skimage.feature.hog` defines it -- its parameter names, feature layout and
arithmetic -- in one compiled pass per window (gradient, cell histograms and block
normalisation fused), windows in parallel.  ``tests/features/test_hog.py`` holds it equal
to scikit-image on real windows for every option.

Binning without arctan2
-----------------------
scikit-image bins a pixel by ``o = degrees(arctan2(g_row, g_col)) mod 180``: bin ``i`` holds
``[180 i / n, 180 (i + 1) / n)``.  The kernel never calls arctan2 on the fast path.  With
``t = |y| / (|x| + |y|)`` (``x``, ``y`` the column and row derivatives), the *pseudo-angle*
``p = t`` where ``x`` and ``y`` have the same sign (or one is zero), ``2 - t`` where they
have opposite signs, is a strictly increasing function of ``o`` on [0, 180) (0 at 0
degrees, 1/2 at 45, 1 at 90, 3/2 at 135); a pixel's bin is the number of bin edges, mapped
to pseudo-angles the same way, at or below its ``p`` -- one division and ``n - 1``
comparisons, vectorised over a row of pixels, all in float64 (also for float32 windows, so
the comparison is exact far below the resolution of the data).

Exactly on an edge (possible only at multiples of 45 degrees, where ``p`` is exactly 0,
1/2, 1 or 3/2): the edge's own bin, as scikit-image's arctan2 gives these directions
(checked per ``n`` against numpy's arctan2 when the tables are built; where they would
differ, the kernel takes its exact path for them too).  The one place where rounding makes
scikit-image differ from the exact angle is within about 1e-16 of a multiple of 45 degrees,
e.g. ``arctan2(1e-20, -1)`` rounds to 180 degrees, which ``mod 180`` folds into bin 0, and
``arctan2(-1e-20, 1)`` to 180 exactly, which falls in no bin at all: pixels within 1e-9 of a
multiple of 45 degrees (and not exactly on it) are binned through ``arctan2`` as scikit-image
does, which on real data is practically never.

(Over 600 lines: the compiled kernels and the estimator that binds their parameters belong
together; the pictures of HOG vectors are in ``_glyphs``.)
"""

from __future__ import annotations

import functools
import math
import numbers

import numba
import numpy as np
from sklearn.utils._param_validation import Interval, StrOptions
from sklearn.utils.validation import check_non_negative

from ._base import WindowDescriptor, check_window_shape, feature_rows
from ._glyphs import glyph_images

__all__ = ["HOG"]

_BLOCK_NORMS = ("L1", "L1-sqrt", "L2", "L2-Hys")
_EPS = 1e-5  # scikit-image's block normalisation epsilon
_HYS_CLIP = 0.2  # L2-Hys: the clip between the two L2 normalisations
# A gradient within this relative distance of a multiple of 45 degrees takes the exact
# (arctan2) path of the kernel; anywhere else the direction is binned without arctan2.
_NEAR = 1e-9
_RAD2DEG = 180.0 / math.pi
_MIN_PARALLEL = 8  # smaller batches run in the calling thread (no thread-pool start-up)


# -- the tables of one orientation count ------------------------------------------------


@functools.lru_cache(maxsize=64)
def _bin_tables(orientations):
    """What the kernel needs to bin a gradient direction into ``orientations`` bins.

    Returns ``(starts, edges, ties_up)``:

    * ``starts`` (orientations + 1,) float64: scikit-image's bin edges in degrees,
      ``(180 / n) * i`` as it rounds them; bin ``i`` is ``[starts[i], starts[i + 1])``.
    * ``edges`` (orientations - 1,) float64: the inner edges as pseudo-angles
      (:func:`_pseudo_angle`); a gradient's bin is the number of them at or below its own
      pseudo-angle.  The edges at 45, 90 and 135 degrees are exactly 0.5, 1 and 1.5, the
      pseudo-angles of an exactly diagonal or vertical gradient.
    * ``ties_up`` bool: whether scikit-image, through numpy's arctan2 on this machine,
      puts the exact ties -- gradients along 0, 45, 90 or 135 degrees, in every quadrant --
      into the bin that starts there, as the edge count does (true for every ``n`` on
      IEEE machines we know of; otherwise the kernel bins them through arctan2 too).
    """
    n = int(orientations)
    per = 180.0 / n
    starts = np.array([per * i for i in range(n + 1)], dtype=np.float64)
    edges = np.empty(n - 1, dtype=np.float64)
    for i in range(1, n):
        if (4 * i) % n == 0:
            edges[i - 1] = 0.5 * (4 * i // n)
        else:
            a = math.pi * i / n
            edges[i - 1] = _pseudo_angle(math.cos(a), math.sin(a))
    assert np.all(np.diff(edges) > 0)
    # the eight exact-tie directions (x, y), through numpy's arctan2 as scikit-image does,
    # against the bins the edge count gives them
    y = np.array([0.0, 0.0, 1.0, -1.0, 1.0, -1.0, -1.0, 1.0] * 4)
    x = np.array([1.0, -1.0, 0.0, 0.0, 1.0, -1.0, 1.0, -1.0] * 4)
    o = (np.rad2deg(np.arctan2(y, x)) % 180)[:8]
    skimage_bins = [_skimage_bin(v, starts) for v in o]
    count_bins = [int(np.sum(edges <= _pseudo_angle(xi, yi))) for xi, yi in zip(x[:8], y[:8])]
    ties_up = skimage_bins == count_bins
    starts.setflags(write=False)
    edges.setflags(write=False)
    return starts, edges, ties_up


def _pseudo_angle(x, y):
    """A strictly increasing function of the orientation of ``(x, y)`` modulo 180 degrees,
    computed as the kernel does: ``t = |y| / (|x| + |y|)`` (0 at 0 degrees, 1/2 at 45, 1 at
    90) where x and y have the same sign or one is zero, ``2 - t`` where they have opposite
    signs (orientations in (90, 180))."""
    t = abs(y) / (abs(x) + abs(y))
    return t if x * y >= 0.0 else 2.0 - t


def _skimage_bin(o, starts):
    """The bin of an orientation ``o`` in degrees, [0, 180], as scikit-image's histogram
    assigns it: the ``i`` with ``starts[i] <= o < starts[i + 1]``, or -1 for none."""
    n = len(starts) - 1
    for i in range(n):
        if starts[i] <= o < starts[i + 1]:
            return i
    return -1


# -- the compiled kernel ----------------------------------------------------------------

_NORM_CODES = {"L1": 0, "L1-sqrt": 1, "L2": 2, "L2-Hys": 3}
_EPS2 = _EPS**2  # as scikit-image squares it


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _exact_bin(x, y, starts):
    """scikit-image's bin of the gradient ``(x, y)`` (column, row derivative) through
    arctan2, -1 for none: ``o = degrees(arctan2(y, x)) mod 180``, then the bin edges."""
    o = math.atan2(y, x) * _RAD2DEG
    m = o % 180.0  # Python's and numpy's modulo: the sign of the divisor
    n = starts.shape[0] - 1
    for i in range(n):
        if starts[i] <= m < starts[i + 1]:
            return i
    return -1


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _cell_histograms(img, h, w, n_or, ch, cw, n_cr, n_cc, starts, edges, strict_ties,
                     hist, xs, ys, ps, mags, bins):
    """The orientation histograms of one window's cells, summed (not yet averaged).

    ``img`` (h, w) in the window's dtype; ``hist`` (n_cr * n_cc * n_or,) in the same dtype,
    overwritten, cell ``(i, j)`` at ``(i * n_cc + j) * n_or``.  ``xs, ys, ps`` (w,) float64,
    ``mags`` (w,) of the window's dtype and ``bins`` (w,) int64 (a pixel's index in
    ``hist``) are scratch, one pixel row.
    """
    nr_px = n_cr * ch
    nc_px = n_cc * cw
    n_edges = edges.shape[0]
    hist[:] = 0
    c_hi = min(nc_px, w - 1)
    colbase = np.empty(nc_px, dtype=np.int64)  # offset of column c's cell in a cell row
    for c in range(nc_px):
        colbase[c] = (c // cw) * n_or
    for r in range(nr_px):
        # central differences in the window's dtype (as scikit-image), 0 on the border
        xs[0] = 0.0
        for c in range(1, c_hi):
            xs[c] = img[r, c + 1] - img[r, c - 1]
        if c_hi < nc_px:
            xs[c_hi] = 0.0
        if 0 < r < h - 1:
            for c in range(nc_px):
                ys[c] = img[r + 1, c] - img[r - 1, c]
        else:
            for c in range(nc_px):
                ys[c] = 0.0
        # pseudo-angle and magnitude (vectorised); "near": within 1e-9 of a multiple of
        # 45 degrees without being exactly on it (or exactly on it where the exact ties
        # are not binned by the edge count), binned below through arctan2
        n_near = 0
        for c in range(nc_px):
            x = xs[c]
            y = ys[c]
            ax = abs(x)
            ay = abs(y)
            t = ay / (ax + ay)  # NaN without gradient: in no count, magnitude 0
            p = t if x * y >= 0.0 else 2.0 - t
            near = (((ay <= _NEAR * ax) & ((ay != 0.0) | strict_ties))
                    | ((ax <= _NEAR * ay) & ((ax != 0.0) | strict_ties))
                    | ((abs(ax - ay) <= _NEAR * ax) & ((ax != ay) | strict_ties)))
            ps[c] = p
            n_near += near
            mags[c] = x * x + y * y
        for c in range(nc_px):
            mags[c] = math.sqrt(mags[c])  # in the window's dtype
        # the count of edges at or below p, on top of the pixel's cell's offset in hist
        base = (r // ch) * n_cc * n_or
        for c in range(nc_px):
            bins[c] = base + colbase[c]
        for k in range(n_edges):
            e = edges[k]
            for c in range(nc_px):
                bins[c] += ps[c] >= e
        if n_near:
            for c in range(nc_px):
                x = xs[c]
                y = ys[c]
                ax = abs(x)
                ay = abs(y)
                if (((ay <= _NEAR * ax) & ((ay != 0.0) | strict_ties))
                        | ((ax <= _NEAR * ay) & ((ax != 0.0) | strict_ties))
                        | ((abs(ax - ay) <= _NEAR * ax) & ((ax != ay) | strict_ties))):
                    b = _exact_bin(x, y, starts)
                    if b < 0:
                        mags[c] = 0.0
                        b = 0
                    bins[c] = base + colbase[c] + b
        for c in range(nc_px):
            hist[bins[c]] += mags[c]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _normalise_blocks(hist, n_or, n_cr, n_cc, bh, bw, norm_code, area, energy, blk, out):
    """Average the cells' histograms (in place) and write the normalised blocks to ``out``.

    ``hist`` (n_cr * n_cc * n_or,) summed histograms; ``area`` the cell's pixel count in
    ``hist``'s dtype; ``energy`` (n_cr * n_cc,) and ``blk`` (bh * bw * n_or,) float64
    scratch; ``out`` (n_features,) in the layout (block row, block column, cell row in the
    block, cell column, orientation).
    """
    n_cells = n_cr * n_cc
    for k in range(hist.shape[0]):
        hist[k] = hist[k] / area
    # per cell: sum of |h| (L1) or of h^2 (L2); a block's is the sum of its cells'
    for cell in range(n_cells):
        s = 0.0
        j0 = cell * n_or
        if norm_code <= 1:
            for q in range(n_or):
                s += abs(np.float64(hist[j0 + q]))
        else:
            for q in range(n_or):
                v = np.float64(hist[j0 + q])
                s += v * v
        energy[cell] = s
    run = bw * n_or
    bl = bh * run
    o = 0
    for br in range(n_cr - bh + 1):
        for bc in range(n_cc - bw + 1):
            s = 0.0
            for a in range(bh):
                for b in range(bw):
                    s += energy[(br + a) * n_cc + bc + b]
            if norm_code <= 1:
                inv = 1.0 / (s + _EPS)
            else:
                inv = 1.0 / math.sqrt(s + _EPS2)
            if norm_code == 3:
                for a in range(bh):
                    j0 = ((br + a) * n_cc + bc) * n_or
                    k0 = a * run
                    for k in range(run):
                        blk[k0 + k] = hist[j0 + k]
                s2 = 0.0
                for k in range(bl):
                    v = min(blk[k] * inv, _HYS_CLIP)
                    blk[k] = v
                    s2 += v * v
                inv2 = 1.0 / math.sqrt(s2 + _EPS2)
                for k in range(bl):
                    out[o + k] = blk[k] * inv2
            else:
                for a in range(bh):
                    j0 = ((br + a) * n_cc + bc) * n_or
                    k0 = o + a * run
                    if norm_code == 1:
                        for k in range(run):
                            out[k0 + k] = math.sqrt(np.float64(hist[j0 + k]) * inv)
                    else:
                        for k in range(run):
                            out[k0 + k] = np.float64(hist[j0 + k]) * inv
            o += bl


_NONFINITE = 1  # window flags the kernel sets
_NEGATIVE = 2


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _hog_rows(X, lo, hi, geometry, norm_code, transform_sqrt, starts, edges, strict_ties,
              area, out, flags):
    """HOG of the windows ``X[lo:hi]`` into ``out[lo:hi]``, one after the other.

    ``geometry`` is ``(h, w, orientations, cell rows, cell columns, block rows, block
    columns)``; ``flags[i]`` gets ``_NONFINITE`` where window ``i`` has a NaN or an infinity
    and ``_NEGATIVE`` where ``transform_sqrt`` meets a negative pixel (its features are then
    not defined; the caller raises).
    """
    h, w, n_or, ch, cw, bh, bw = geometry
    n_cr = h // ch
    n_cc = w // cw
    hist = np.empty(n_cr * n_cc * n_or, dtype=X.dtype)
    xs = np.empty(w, dtype=np.float64)
    ys = np.empty(w, dtype=np.float64)
    ps = np.empty(w, dtype=np.float64)
    mags = np.empty(w, dtype=X.dtype)
    bins = np.empty(w, dtype=np.int64)
    energy = np.empty(n_cr * n_cc, dtype=np.float64)
    blk = np.empty(bh * bw * n_or, dtype=np.float64)
    sq = np.empty((h, w), dtype=X.dtype)
    inf = np.inf
    for i in range(lo, hi):
        row = X[i]
        finite = True
        for k in range(row.shape[0]):
            finite &= abs(row[k]) < inf
        if not finite:
            flags[i] |= _NONFINITE
            continue
        img = row.reshape((h, w))
        if transform_sqrt:
            negative = False
            for r in range(h):
                for c in range(w):
                    v = img[r, c]
                    negative |= v < 0
                    sq[r, c] = np.sqrt(v)
            if negative:
                flags[i] |= _NEGATIVE
                continue
            img = sq
        _cell_histograms(img, h, w, n_or, ch, cw, n_cr, n_cc, starts, edges, strict_ties,
                         hist, xs, ys, ps, mags, bins)
        _normalise_blocks(hist, n_or, n_cr, n_cc, bh, bw, norm_code, area, energy, blk,
                          out[i])


@numba.njit(cache=True, nogil=True, parallel=True, error_model="numpy")
def _hog_batch(X, n_chunks, geometry, norm_code, transform_sqrt, starts, edges, strict_ties,
               area, out, flags):
    """:func:`_hog_rows` on all of ``X`` in ``n_chunks`` chunks of consecutive windows, the
    chunks in parallel (as many threads as ``numba.set_num_threads`` allows)."""
    n = X.shape[0]
    for t in numba.prange(n_chunks):
        _hog_rows(X, t * n // n_chunks, (t + 1) * n // n_chunks, geometry, norm_code,
                  transform_sqrt, starts, edges, strict_ties, area, out, flags)


# -- the estimator ----------------------------------------------------------------------


def _check_pair(value, name, what):
    ok = (not isinstance(value, (str, bytes)) and hasattr(value, "__len__") and len(value) == 2
          and all(isinstance(v, numbers.Integral) and not isinstance(v, bool) and v >= 1
                  for v in value))
    if not ok:
        raise ValueError(f"HOG {name}={value!r} should be {what}, two positive integers.")
    return int(value[0]), int(value[1])


def _n_features(geometry, orientations):
    h, w, ch, cw, bh, bw, n_cr, n_cc = geometry
    return (n_cr - bh + 1) * (n_cc - bw + 1) * bh * bw * orientations


class HOG(WindowDescriptor):
    """Histograms of oriented gradients of every window, as :func:`skimage.feature.hog`.

    A grey window is divided into cells of ``pixels_per_cell`` pixels; each cell gets a
    histogram of the orientations of its pixels' intensity gradients, weighted by their
    magnitudes; overlapping blocks of ``cells_per_block`` cells are contrast-normalised
    and concatenated.  Compiled (numba): about 50 times scikit-image's speed on one core,
    and windows run in parallel on all of them (``benchmarks/bench_features.py``).

    Parameters
    ----------
    orientations : int, default 9
        Number of orientation bins over [0, 180) degrees (unsigned gradients).
    pixels_per_cell : (int, int), default (8, 8)
        Cell size, (rows, columns) in pixels.  Cells tile the window from its top-left
        corner; the pixels of a last partial cell row or column are left out (as in
        scikit-image), though they still enter their neighbours' gradients.
    cells_per_block : (int, int), default (2, 2)
        Block size, (rows, columns) in cells.  Blocks overlap: one per position of a
        ``cells_per_block`` window over the grid of cells, step one cell.  (scikit-image's
        default is (3, 3); (2, 2) is Dalal & Triggs'.)
    block_norm : {"L1", "L1-sqrt", "L2", "L2-Hys"}, default "L2-Hys"
        Block normalisation of the block vector ``v`` with ``eps = 1e-5``: ``v / (|v|_1 +
        eps)``; its square root; ``v / sqrt(|v|_2^2 + eps^2)``; or that, clipped at 0.2 and
        normalised again by L2 (Lowe's "hysteresis").
    transform_sqrt : bool, default False
        Take the square root of every grey value first (power-law compression, which evens
        out illumination).  The windows must then be non-negative.
    window_shape : (int, int), default (59, 81)
        ``(height, width)`` of the windows, which arrive flattened row by row as rows of
        ``X``; the paper's window is 81 wide x 59 high.
    power : float in (0, 1], default 1.0
        Beyond scikit-image: every feature raised to this power after the block
        normalisation.  ``0.5``, the square root, is a Hellinger-style normalisation (the
        Euclidean distance of square-rooted histograms is the Hellinger distance of the
        histograms): it damps the few dominant orientations of strong edges against the
        many weak ones, and was worth 1-2 points to the VPL on most of this project's test
        beds (docs/benchmarks.md, "Descriptors"); ``1.0`` is scikit-image's HOG.

    Attributes
    ----------
    n_features_in_ : int
        Window length, ``height * width``.
    n_features_out_ : int
        Length of one descriptor, ``n_blocks_row * n_blocks_col * cells_per_block[0] *
        cells_per_block[1] * orientations`` with ``n_blocks_row = height //
        pixels_per_cell[0] - cells_per_block[0] + 1`` (1944 for the defaults).

    See Also
    --------
    skimage.feature.hog : The reference: ``HOG(...).fit_transform(X)[i]`` equals
        ``hog(X[i].reshape(window_shape), orientations, pixels_per_cell, cells_per_block,
        block_norm, transform_sqrt=transform_sqrt, feature_vector=True)``.

    Notes
    -----
    Per window, as scikit-image does it:

    1. (``transform_sqrt``) ``I = sqrt(I)``.
    2. Gradients by central differences in the window's dtype, ``g_col[r, c] = I[r, c + 1] -
       I[r, c - 1]`` and ``g_row[r, c] = I[r + 1, c] - I[r - 1, c]``, 0 on the window's
       border (first and last column for ``g_col``, first and last row for ``g_row``).
    3. Magnitude ``sqrt(g_col^2 + g_row^2)``; orientation ``degrees(arctan2(g_row,
       g_col)) mod 180`` in [0, 180), the pixel's whole magnitude going to the one bin
       ``floor(orientation / (180 / orientations))`` (no interpolation between bins or
       cells, no Gaussian window: scikit-image's simplifications of Dalal & Triggs).
    4. Each cell's histogram is the sum over its pixels divided by the cell's pixel count.
    5. Every block of ``cells_per_block`` cells is flattened (cell row, cell column,
       orientation) and normalised by ``block_norm``; the descriptor is the blocks in
       row-major order, i.e. scikit-image's array of shape ``(n_blocks_row, n_blocks_col,
       cells_per_block[0], cells_per_block[1], orientations)`` raveled.

    The orientation bin is found without arctan2 (see the module notes: a pseudo-angle and
    the bin edges, exact ties as scikit-image's arctan2 gives them).  Precision: for
    float32 windows the gradients, magnitudes and cell sums are float32 (as
    scikit-image's histogram sums, which are single precision for any input) and the
    block normalisation float64, rounded to float32 once; the features agree with
    scikit-image's to float32 rounding (measured: at most 1.2e-7 absolute on real
    windows).  For float64 windows everything is float64, so they differ from
    scikit-image's by its single-precision cell sums, about 1e-7 relative (measured: at
    most 1.6e-7 absolute).

    ``transform`` raises ValueError for a window with a NaN or an infinity (where
    scikit-image would return NaN features) and, with ``transform_sqrt``, for a negative
    grey value.  The windows run in parallel chunks on as many threads as
    ``numba.set_num_threads`` allows; batches of fewer than 8 windows run in the calling
    thread.

    References
    ----------
    .. [1] N. Dalal and B. Triggs, "Histograms of Oriented Gradients for Human Detection",
       CVPR 2005, :doi:`10.1109/CVPR.2005.177`.
    .. [2] scikit-image, ``skimage.feature.hog``,
       https://scikit-image.org/docs/stable/api/skimage.feature.html#skimage.feature.hog

    Examples
    --------
    >>> import numpy as np
    >>> from vplnet.features import HOG
    >>> X = np.zeros((2, 59 * 81), dtype=np.float32)
    >>> X[1].reshape(59, 81)[:, 40:] = 1.0   # a vertical edge: the gradient along x
    >>> F = HOG().fit_transform(X)
    >>> F.shape, F.dtype
    ((2, 1944), dtype('float32'))
    >>> float(abs(F[0]).max())                # a constant window has no gradient
    0.0
    >>> np.flatnonzero(F[1].reshape(-1, 9).any(axis=0))   # orientation 0: bin 0 only
    array([0])
    """

    _parameter_constraints: dict = {
        "orientations": [Interval(numbers.Integral, 1, None, closed="left")],
        "pixels_per_cell": [tuple, list],
        "cells_per_block": [tuple, list],
        "block_norm": [StrOptions(set(_BLOCK_NORMS))],
        "transform_sqrt": ["boolean"],
        "window_shape": [tuple, list],
        "power": [Interval(numbers.Real, 0, 1, closed="right")],
    }

    def __init__(self, orientations=9, pixels_per_cell=(8, 8), cells_per_block=(2, 2),
                 block_norm="L2-Hys", transform_sqrt=False, window_shape=(59, 81),
                 power=1.0):
        self.orientations = orientations
        self.pixels_per_cell = pixels_per_cell
        self.cells_per_block = cells_per_block
        self.block_norm = block_norm
        self.transform_sqrt = transform_sqrt
        self.window_shape = window_shape
        self.power = power

    def _geometry(self):
        h, w = check_window_shape(self.window_shape)
        ch, cw = _check_pair(self.pixels_per_cell, "pixels_per_cell", "(rows, columns)")
        bh, bw = _check_pair(self.cells_per_block, "cells_per_block", "(rows, columns)")
        if ch > h or cw > w:
            raise ValueError(
                f"HOG pixels_per_cell={tuple(self.pixels_per_cell)!r} is larger than the window "
                f"(window_shape={(h, w)!r}, height x width): a cell should fit in the window.")
        n_cr, n_cc = h // ch, w // cw
        if bh > n_cr or bw > n_cc:
            raise ValueError(
                f"HOG cells_per_block={tuple(self.cells_per_block)!r} with pixels_per_cell="
                f"{(ch, cw)!r} needs windows of at least {bh * ch} x {bw * cw} pixels (rows x "
                f"columns), but window_shape={(h, w)!r} has {h} x {w}.")
        return h, w, ch, cw, bh, bw, n_cr, n_cc

    def _validate_params(self):
        # sklearn's constraints, then the geometry (also when a model file is read)
        super()._validate_params()
        self._geometry()

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.positive_only = bool(self.transform_sqrt)
        return tags

    def _check_windows(self, X):
        # fit: with transform_sqrt, the windows must be non-negative
        if self.transform_sqrt:
            check_non_negative(X, "HOG(transform_sqrt=True)")

    def _n_features_out(self, n_features_in):
        return _n_features(self._geometry(), int(self.orientations))

    def _describe(self, X):
        geometry = self._geometry()
        h, w, ch, cw, bh, bw, n_cr, n_cc = geometry
        n_or = int(self.orientations)
        starts, edges, ties_up = _bin_tables(n_or)
        out = np.empty((X.shape[0], _n_features(geometry, n_or)), dtype=X.dtype)
        flags = np.zeros(X.shape[0], dtype=np.uint8)
        args = ((h, w, n_or, ch, cw, bh, bw), _NORM_CODES[self.block_norm],
                bool(self.transform_sqrt), starts, edges, not ties_up, X.dtype.type(ch * cw),
                out, flags)
        n_chunks = min(len(X), 4 * numba.get_num_threads())
        if n_chunks <= 1 or len(X) < _MIN_PARALLEL:
            _hog_rows(X, 0, len(X), *args)
        else:
            _hog_batch(X, n_chunks, *args)
        if flags.any():
            i = int(np.flatnonzero(flags)[0])
            if flags[i] & _NONFINITE:
                raise ValueError(f"Input X contains NaN or infinity (window {i} of {len(X)}); "
                                 "HOG needs finite grey values.")
            raise ValueError(
                f"Negative values in data passed to HOG(transform_sqrt=True): window {i} of "
                f"{len(X)} has the grey value {float(X[i].min())!r}; the square root needs "
                "non-negative windows (set transform_sqrt=False, or shift the windows).")
        if self.power == 0.5:  # the features are >= 0
            np.sqrt(out, out=out)
        elif self.power != 1:
            np.power(out, out.dtype.type(self.power), out=out)
        return out

    # -- pictures ----------------------------------------------------------------------
    @property
    def feature_image_text(self):
        """One sentence on what :meth:`feature_image` draws, with this HOG's parameters."""
        ch, cw = _check_pair(self.pixels_per_cell, "pixels_per_cell", "(rows, columns)")
        bh, bw = _check_pair(self.cells_per_block, "cells_per_block", "(rows, columns)")
        power = "" if self.power == 1 else f", raised to the power {self.power:g},"
        return (f"HOG orientation glyphs: in every {ch} x {cw} cell, one line per "
                f"orientation bin ({self.orientations}) along the edges of that gradient "
                "direction, its brightness the bin's value -- block-normalised "
                f"({self.block_norm}){power} and averaged over the (up to {bh * bw}) "
                f"{bh} x {bw} blocks that hold the cell")

    def feature_image(self, features, *, window_shape=None, scale=4):
        """HOG vectors drawn as orientation glyphs on the window.

        In every cell, one line segment through the cell's centre per orientation bin,
        perpendicular to the bin's mid-direction (along the edges whose gradients fall in
        the bin), as :func:`skimage.feature.hog` draws with ``visualize=True``, each line
        its bin's value times an antialiased stencil; where a cell's lines cross, the one
        of largest magnitude shows.  Values keep their sign: a signed vector (a principal
        component) gives negative lines where its bins are negative.

        The vector holds every cell once per block that contains it, each time
        normalised by that block; the block norms are not in it, so the cells' raw
        histograms cannot be recovered.  A cell's glyphs show its block-normalised bins
        (raised to ``power``, as the vector holds them) averaged over the blocks that hold
        it.

        Parameters
        ----------
        features : array-like of shape (n_features_out_,) or (n, n_features_out_)
            Vectors of the HOG space, in its layout (they may be negative).
        window_shape : (int, int), optional
            If given, it must be this HOG's ``window_shape``.
        scale : int, default=4
            Drawn pixels per window pixel (lines need more than a cell's 8 pixels).

        Returns
        -------
        image : ndarray of shape (height * scale, width * scale) or (n, ...)
            float64; the pixels outside every cell (a last partial cell row or column)
            are 0.

        Raises
        ------
        ValueError
            Bad parameters, another ``window_shape``, or vectors of another length.

        Examples
        --------
        >>> import numpy as np
        >>> from vplnet.features import HOG
        >>> hog = HOG()
        >>> f = np.zeros(1944)
        >>> f[4] = 1.0              # block (0, 0), its top-left cell, bin 4 (80-100 deg)
        >>> image = hog.feature_image(f)
        >>> image.shape             # the 59 x 81 window, 4 drawn pixels per pixel
        (236, 324)
        >>> rows, cols = np.nonzero(image)
        >>> int(cols.max() - cols.min()), int(rows.max() - rows.min())   # a horizontal line
        (27, 5)
        """

        self._validate_params()
        geometry = self._geometry()
        h, w = geometry[:2]
        if window_shape is not None and check_window_shape(window_shape) != (h, w):
            raise ValueError(f"HOG.feature_image: window_shape={tuple(window_shape)!r}, but "
                             f"this HOG describes windows of window_shape={(h, w)!r}.")
        if not isinstance(scale, numbers.Integral) or isinstance(scale, bool) or scale < 1:
            raise ValueError(f"HOG.feature_image: scale={scale!r} should be a positive int.")
        n_or = int(self.orientations)
        F = feature_rows(features, _n_features(geometry, n_or), "HOG")
        images = glyph_images(F, geometry, n_or, int(scale))
        return images[0] if np.ndim(features) == 1 else images
