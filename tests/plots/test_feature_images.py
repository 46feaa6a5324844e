"""Pictures of descriptor spaces (``WindowDescriptor.feature_image``): HOG vectors as
orientation glyphs, checked against hand-made vectors (one bin of one cell -> one line, at
the bin's angle, in that cell; the sign of a value -> the sign of its line), against real
edges (the line runs along the edge), and for the block averaging; Raw reshapes."""

import math

import numpy as np
import pytest

from vplnet.features import HOG, Raw, WindowDescriptor
from vplnet.features._glyphs import cell_histograms, glyph_stencils

SCALE = 4
N_OR = 9
# the default HOG on the 59 x 81 window: 7 x 10 cells of 8 x 8, 6 x 9 blocks of 2 x 2
N_CR, N_CC, N_BR, N_BC = 7, 10, 6, 9


def index(block, cell_in_block, o, n_bc=N_BC, n_or=N_OR):
    """Position of bin ``o`` of a block's cell in scikit-image's layout."""
    (br, bc), (a, b) = block, cell_in_block
    return (((br * n_bc + bc) * 2 + a) * 2 + b) * n_or + o


def axis_angle(image):
    """Direction of the principal axis of the image's mass, in degrees [0, 180)
    counter-clockwise from the +column axis on the screen (rows point down), with its
    centre of mass (row, column)."""
    r, c = np.nonzero(image)
    w = np.abs(image[r, c])
    r0, c0 = np.average(r, weights=w), np.average(c, weights=w)
    cov = np.cov(np.vstack([r - r0, c - c0]), aweights=w)
    vals, vecs = np.linalg.eigh(cov)
    dr, dc = vecs[:, np.argmax(vals)]
    return math.degrees(math.atan2(-dr, dc)) % 180.0, (r0, c0)


def angle_gap(a, b):
    d = abs(a - b) % 180.0
    return min(d, 180.0 - d)


@pytest.mark.parametrize("o", range(N_OR))
def test_one_bin_of_one_cell_is_one_line_at_the_bins_angle_in_that_cell(o):
    hog = HOG()
    f = np.zeros(1944)
    f[index((2, 3), (1, 0), o)] = 1.0  # block (2, 3), its lower-left cell: cell (3, 3)
    image = hog.feature_image(f)
    assert image.shape == (59 * SCALE, 81 * SCALE)
    r, c = np.nonzero(image)
    side = 8 * SCALE
    assert r.min() >= 3 * side and r.max() < 4 * side  # inside cell (3, 3) only
    assert c.min() >= 3 * side and c.max() < 4 * side
    # cell (3, 3) is in 4 blocks, of which one holds the value: the average is 1 / 4
    assert image.max() == pytest.approx(0.25 * glyph_stencils((8, 8), N_OR, SCALE)[o].max())
    assert image.min() == 0.0
    # the bin's gradients have the mid-direction theta = 20 o + 10 degrees (arctan2 of
    # (g_row, g_col), rows down: clockwise on the screen); the edges they belong to, and
    # the line, are perpendicular: at -theta + 90 degrees counter-clockwise
    theta = 180.0 * (o + 0.5) / N_OR
    angle, (r0, c0) = axis_angle(image)
    assert angle_gap(angle, 90.0 - theta) < 1.0
    # centred on the cell's centre
    assert (r0, c0) == (pytest.approx(3.5 * side, abs=0.6), pytest.approx(3.5 * side, abs=0.6))


def test_bin_zero_is_a_vertical_line_and_the_middle_bin_a_horizontal_one():
    """Bin 0 holds gradients along +x (0-20 degrees): vertical edges, a vertical line;
    bin 4 (80-100 degrees) holds vertical gradients: horizontal edges, a horizontal line."""
    hog = HOG()
    for o, long_axis in ((0, 0), (4, 1)):
        f = np.zeros(1944)
        f[index((0, 0), (0, 0), o)] = 1.0  # cell (0, 0): in one block only
        r, c = np.nonzero(hog.feature_image(f))
        extent = (r.max() - r.min(), c.max() - c.min())
        assert extent[long_axis] > 2.5 * extent[1 - long_axis]  # 10 degrees off the axis
        assert max(extent) >= 0.8 * 8 * SCALE  # nearly the whole cell
        assert r.max() < 8 * SCALE and c.max() < 8 * SCALE  # cell (0, 0)


def test_the_sign_of_a_value_is_the_sign_of_its_line():
    """A principal component's negative bins give negative lines (blue in the plots):
    minus the vector is minus the picture, and one positive and one negative bin in two
    cells give a positive and a negative line, each in its cell."""
    hog = HOG()
    rng = np.random.default_rng(0)
    v = rng.normal(size=1944)
    np.testing.assert_array_equal(hog.feature_image(-v), -hog.feature_image(v))
    np.testing.assert_allclose(hog.feature_image(2 * v), 2 * hog.feature_image(v))
    f = np.zeros(1944)
    f[index((0, 0), (0, 0), 2)] = 0.5   # cell (0, 0): positive
    f[index((5, 8), (1, 1), 6)] = -0.3  # cell (6, 9), the last: negative
    image = hog.feature_image(f)
    side = 8 * SCALE
    first, last = image[:side, :side], image[6 * side:7 * side, 9 * side:10 * side]
    assert first.min() == 0.0 and first.max() == pytest.approx(
        0.5 * glyph_stencils((8, 8), N_OR, SCALE)[2].max())
    assert last.max() == 0.0 and last.min() == pytest.approx(
        -0.3 * glyph_stencils((8, 8), N_OR, SCALE)[6].max())
    rest = image.copy()
    rest[:side, :side] = 0
    rest[6 * side:7 * side, 9 * side:10 * side] = 0
    assert not rest.any()


def test_crossing_lines_show_the_largest_and_the_uncovered_border_stays_empty():
    hog = HOG()
    f = np.zeros(1944)
    f[index((0, 0), (0, 0), 0)] = 1.0
    f[index((0, 0), (0, 0), 4)] = -3.0
    image = hog.feature_image(f)
    K = glyph_stencils((8, 8), N_OR, SCALE)
    expected = np.where(np.abs(-3.0 * K[4]) > np.abs(K[0]), -3.0 * K[4], K[0])
    np.testing.assert_array_equal(image[:32, :32], expected)
    # 59 = 7 * 8 + 3 rows and 81 = 10 * 8 + 1 columns: the rest is in no cell
    ones = hog.feature_image(np.ones(1944))
    assert not ones[56 * SCALE:].any() and not ones[:, 80 * SCALE:].any()
    # every cell's histogram averages to 1: every cell draws the same glyph
    cells = ones[:56 * SCALE, :80 * SCALE].reshape(7, 32, 10, 32).transpose(0, 2, 1, 3)
    assert np.all(cells == cells[0, 0])


def test_cells_are_averaged_over_the_blocks_that_hold_them(lsa16_dir):
    """On a real window: a corner cell is in one block, an edge cell in two, an inner
    cell in four; its histogram is the mean of its normalised copies."""
    from vplnet.data import Window, load_image_set

    X = load_image_set(lsa16_dir, columns={"gesture": "class_name"}).windows(Window())[:2]
    hog = HOG().fit(X)
    F = hog.transform(X).astype(np.float64)
    H = cell_histograms(F, hog._geometry(), N_OR)
    assert H.shape == (2, N_CR, N_CC, N_OR)
    o = slice(None)
    np.testing.assert_allclose(H[:, 0, 0], F[:, index((0, 0), (0, 0), 0) + np.arange(9)])
    edge = (F[:, index((0, 3), (0, 1), 0) + np.arange(9)]
            + F[:, index((0, 4), (0, 0), 0) + np.arange(9)]) / 2  # cell (0, 4)
    np.testing.assert_allclose(H[:, 0, 4, o], edge)
    inner = sum(F[:, index((3 - a, 5 - b), (a, b), 0) + np.arange(9)]
                for a in (0, 1) for b in (0, 1)) / 4  # cell (3, 5)
    np.testing.assert_allclose(H[:, 3, 5], inner)
    # a batch is the vectors one by one
    both = hog.feature_image(F)
    assert both.shape == (2, 59 * SCALE, 81 * SCALE)
    np.testing.assert_array_equal(both[1], hog.feature_image(F[1]))


@pytest.mark.parametrize("degrees", [0.0, 20.0, 35.0, 60.0, 90.0, 100.0, 140.0, 171.0])
def test_the_lines_run_along_the_edges_of_a_real_window(degrees):
    """A grey ramp whose iso-lines (edges) run at ``degrees`` (counter-clockwise on the
    screen): its gradient has one direction everywhere, so every inner cell's HOG has one
    bin, and its glyph is one line parallel to the edges, to within half a bin (10
    degrees)."""
    h, w = 59, 81
    a = math.radians(degrees)
    e = np.array([-math.sin(a), math.cos(a)])  # the edges' direction (row, column)
    n = np.array([-e[1], e[0]])               # the gradient's
    rr, cc = np.mgrid[0:h, 0:w]
    X = (0.5 + 0.004 * ((rr - 29) * n[0] + (cc - 40) * n[1])).reshape(1, -1)
    hog = HOG().fit(X)
    f = hog.transform(X)[0]
    H = cell_histograms(f[None], hog._geometry(), N_OR)[0]
    o = int(np.argmax(H[3, 5]))
    assert np.count_nonzero(H[1:-1, 1:-1] > 1e-9) == (N_CR - 2) * (N_CC - 2)  # one bin
    assert np.all(np.argmax(H[1:-1, 1:-1], axis=2) == o)
    side = 8 * SCALE
    image = hog.feature_image(f)
    for i, j in ((3, 5), (1, 1), (5, 8)):
        cell = image[i * side:(i + 1) * side, j * side:(j + 1) * side]
        angle, _ = axis_angle(cell)
        assert angle_gap(angle, degrees) <= 10.5, (i, j)
        assert angle_gap(angle, 90.0 - 180.0 * (o + 0.5) / N_OR) < 0.5  # the bin's line


def test_raw_reshapes_and_errors_name_the_problem():
    v = np.arange(12.0)
    np.testing.assert_array_equal(Raw().feature_image(v, window_shape=(3, 4)),
                                  v.reshape(3, 4))
    np.testing.assert_array_equal(Raw().feature_image(np.stack([v, -v]), window_shape=(3, 4)),
                                  np.stack([v.reshape(3, 4), -v.reshape(3, 4)]))
    with pytest.raises(ValueError, match="needs window_shape"):
        Raw().feature_image(v)
    with pytest.raises(ValueError, match=r"shape \(12,\); expected \(20,\)"):
        Raw().feature_image(v, window_shape=(4, 5))
    hog = HOG()
    with pytest.raises(ValueError, match=r"HOG.feature_image: features of shape \(100,\); "
                                         r"expected \(1944,\)"):
        hog.feature_image(np.zeros(100))
    with pytest.raises(ValueError, match="NaN or infinity"):
        hog.feature_image(np.full(1944, np.nan))
    with pytest.raises(ValueError, match=r"window_shape=\(32, 32\), but this HOG describes "
                                         r"windows of window_shape=\(59, 81\)"):
        hog.feature_image(np.zeros(1944), window_shape=(32, 32))
    with pytest.raises(ValueError, match="scale=0 should be a positive int"):
        hog.feature_image(np.zeros(1944), scale=0)
    assert hog.feature_image(np.zeros(1944), window_shape=(59, 81), scale=1).shape == (59, 81)
    # another geometry: 32 x 32 windows, 6 x 6 cells, 3 x 3 blocks, 12 bins
    other = HOG(orientations=12, pixels_per_cell=(6, 6), cells_per_block=(3, 3),
                window_shape=(32, 32))
    n = other.fitted_for(32 * 32).n_features_out_
    assert other.feature_image(np.ones(n), scale=2).shape == (64, 64)
    assert "every 6 x 6 cell" in other.feature_image_text and "(12)" in other.feature_image_text


def test_a_descriptor_without_a_picture_says_so():
    class Mean(WindowDescriptor):
        def _n_features_out(self, n_features_in):
            return 1

        def _describe(self, X):
            return X.mean(axis=1, keepdims=True)

    with pytest.raises(NotImplementedError, match="Mean has no picture of its feature "
                                                  "vectors"):
        Mean().feature_image(np.zeros(1))
    assert Mean.feature_image_text is None
