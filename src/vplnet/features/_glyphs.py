"""Pictures of HOG feature vectors: orientation glyphs on the window.

A HOG vector (:class:`vplnet.features.HOG`'s layout: blocks in row-major order, each
``(cell row, cell column, orientation)``) is drawn as the window it describes: in every
cell, one line segment through the cell's centre per orientation bin, along the edges
whose gradients fall in the bin (perpendicular to the bin's mid-direction, as
:func:`skimage.feature.hog` draws with ``visualize=True``), its brightness the bin's value.

Blocks overlap, so a cell's histogram occurs once in every block that holds it, each time
normalised by that block's energy; the cell's raw histogram cannot be recovered from the
vector (the block norms are not stored).  The glyphs show the block-normalised values
averaged over the blocks that hold the cell.

Each bin's line is its stencil (:func:`glyph_stencils`, 1 on the line) times the bin's
value; where the lines of a cell cross (at its centre) a pixel shows the line of largest
magnitude, not their sum, so the crossing does not outshine the lines.  Values keep their
sign: any vector of the space can be drawn -- a reference vector, a cell mean, or a
signed principal component, whose negative bins come out as negative lines.  For one bin
alone the picture is linear (twice the value, twice the line; minus the value, minus the
line).
"""

from __future__ import annotations

import functools
import math

import numpy as np

__all__ = ["cell_histograms", "glyph_images", "glyph_stencils"]


def cell_histograms(F, geometry, orientations):
    """Every cell's histogram, averaged over the blocks that hold the cell.

    Parameters
    ----------
    F : ndarray of shape (n, n_features)
        HOG vectors, in the layout ``(block row, block column, cell row in the block,
        cell column, orientation)`` raveled.
    geometry : tuple
        ``(h, w, ch, cw, bh, bw, n_cr, n_cc)``: window, cell and block sizes and the
        number of cell rows and columns (``HOG._geometry()``).
    orientations : int

    Returns
    -------
    H : ndarray of shape (n, n_cr, n_cc, orientations), float64
        ``H[k, i, j, o]``: the mean over the blocks containing cell ``(i, j)`` of bin
        ``o`` of that cell in the block.
    """
    h, w, ch, cw, bh, bw, n_cr, n_cc = geometry
    n_br, n_bc = n_cr - bh + 1, n_cc - bw + 1
    B = np.asarray(F, dtype=np.float64).reshape(len(F), n_br, n_bc, bh, bw, orientations)
    total = np.zeros((len(F), n_cr, n_cc, orientations))
    count = np.zeros((n_cr, n_cc))
    for a in range(bh):
        for b in range(bw):
            total[:, a:a + n_br, b:b + n_bc] += B[:, :, :, a, b]
            count[a:a + n_br, b:b + n_bc] += 1
    return total / count[None, :, :, None]  # every cell is in at least one block


@functools.lru_cache(maxsize=16)
def glyph_stencils(cell_shape, orientations, scale):
    """The line of every orientation bin in one cell, drawn at ``scale`` times the
    cell's pixel size.

    Bin ``o`` spans gradient directions ``[180 o / n, 180 (o + 1) / n)`` degrees
    (``arctan2(g_row, g_col)``, rows pointing down); its line runs through the cell's
    centre perpendicular to the bin's mid-direction ``theta = pi (o + 1/2) / n``, i.e.
    along ``(cos theta, -sin theta)`` in (row, column) -- along the edges of that
    gradient.  It is antialiased with a tent profile of half-width ``max(1, 0.08 *
    side)`` drawn pixels (``side``: the shorter cell side, drawn), and reaches ``0.45 *
    side`` from the centre, tent included, so the lines of neighbouring cells never
    touch.

    Parameters
    ----------
    cell_shape : (int, int)
        Cell (rows, columns) in window pixels.
    orientations : int
    scale : int
        Drawn pixels per window pixel.

    Returns
    -------
    K : ndarray of shape (orientations, rows * scale, columns * scale), float64
        Read-only; values in [0, 1], 1 on the line.
    """
    ch, cw = cell_shape
    P, Q = ch * scale, cw * scale
    side = min(P, Q)
    half_width = max(1.0, 0.08 * side)
    half_length = max(0.45 * side - half_width, 0.0)  # the line ends 0.05 side off the edge
    r = np.arange(P)[:, None] + 0.5 - P / 2.0  # pixel centres about the cell's centre
    c = np.arange(Q)[None, :] + 0.5 - Q / 2.0
    K = np.empty((orientations, P, Q))
    for o in range(orientations):
        theta = math.pi * (o + 0.5) / orientations
        ur, uc = math.cos(theta), -math.sin(theta)
        t = np.clip(r * ur + c * uc, -half_length, half_length)
        d = np.hypot(r - t * ur, c - t * uc)
        K[o] = np.clip(1.0 - d / half_width, 0.0, 1.0)
    K.setflags(write=False)
    return K


def glyph_images(F, geometry, orientations, scale):
    """The glyph pictures of HOG vectors ``F`` (see the module notes).

    Parameters
    ----------
    F : ndarray of shape (n, n_features)
    geometry : tuple
        ``(h, w, ch, cw, bh, bw, n_cr, n_cc)`` as :func:`cell_histograms` takes it.
    orientations : int
    scale : int
        Drawn pixels per window pixel.

    Returns
    -------
    images : ndarray of shape (n, h * scale, w * scale), float64
        Cell ``(i, j)`` is drawn in rows ``[i ch, (i + 1) ch) * scale`` and columns
        ``[j cw, (j + 1) cw) * scale``, each pixel the bin line of largest magnitude
        there (its value times the stencil); the pixels of a last partial cell row or
        column, which no cell covers, stay 0.
    """
    h, w, ch, cw, bh, bw, n_cr, n_cc = geometry
    H = cell_histograms(F, geometry, orientations)
    K = glyph_stencils((ch, cw), orientations, scale)
    P, Q = K.shape[1:]
    cells = np.zeros((len(F), n_cr, n_cc, P, Q))  # per pixel: the line of largest |value|
    for o in range(orientations):
        line = H[:, :, :, o, None, None] * K[o]
        np.copyto(cells, line, where=np.abs(line) > np.abs(cells))
    out = np.zeros((len(F), h * scale, w * scale))
    out[:, :n_cr * P, :n_cc * Q] = cells.transpose(0, 1, 3, 2, 4).reshape(
        len(F), n_cr * P, n_cc * Q)
    return out
