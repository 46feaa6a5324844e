"""HOG: the gold test against scikit-image, edge cases, and the transformer contract.

The reference is ``skimage.feature.hog`` (a test-only dependency) on real windows from
``../shared/data`` -- COIL-20, LSA16 handshapes, COIL-100 objects -- and, always, on
windows built in code in their place (``tests/_windows.py``, the ``synthetic`` parameter),
for every block norm, with and without ``transform_sqrt``, several orientation counts, cell
and block sizes and window shapes, float32 and float64; and on hand-made windows whose
gradients lie exactly on bin edges.  "Equal" means to float32 rounding
(``_assert_matches``): a pixel put into another bin than scikit-image's shifts a feature by
about 1e-2, far outside it.
"""

import json

import numba
import numpy as np
import pytest
from sklearn.base import clone
from sklearn.pipeline import Pipeline
from sklearn.utils import estimator_checks

from vplnet import VPLClassifier
from vplnet.data import Window, load_image_set
from vplnet.features import HOG, descriptor_from_dict

import _windows

skimage_feature = pytest.importorskip("skimage.feature")

BLOCK_NORMS = ["L1", "L1-sqrt", "L2", "L2-Hys"]
# float32 rounding of features of order 1 (a few ulp), and of the relative error of
# scikit-image's single-precision cell sums
ATOL, RTOL = 1e-6, 1e-5


def _reference(X, hog):
    """scikit-image's descriptor of every row of ``X`` with ``hog``'s parameters."""
    return np.stack([
        skimage_feature.hog(x.reshape(hog.window_shape), orientations=hog.orientations,
                            pixels_per_cell=hog.pixels_per_cell,
                            cells_per_block=hog.cells_per_block, block_norm=hog.block_norm,
                            transform_sqrt=hog.transform_sqrt, feature_vector=True)
        for x in X])


def _assert_matches(hog, X):
    """``hog``'s features of ``X`` equal scikit-image's to float32 rounding; returns the
    maximum absolute difference."""
    F = clone(hog).fit_transform(X)
    G = _reference(X, hog)
    assert F.dtype == X.dtype
    assert F.shape == G.shape
    np.testing.assert_allclose(F, G, rtol=RTOL, atol=ATOL)
    return float(np.max(np.abs(F.astype(np.float64) - G), initial=0.0))


# -- real windows, or windows built in code -----------------------------------------------


@pytest.fixture(scope="module", params=["real", "synthetic"])
def source(request):
    """The windows of the gold tests: the real data (under conftest's skip/fail rule), or
    windows of the same shapes built in code, which run without the data."""
    return request.param


@pytest.fixture(scope="module")
def lsa16_windows(source, request):
    """20 LSA16 handshapes (every 40th image), as windows of three shapes and z-scored."""
    if source == "synthetic":
        return {"default": _windows.windows(20, (59, 81), seed=1),
                "48x64": _windows.windows(20, (48, 64), seed=2),
                "81x59": _windows.windows(20, (81, 59), seed=3),
                "zscore": _windows.windows(20, (59, 81), seed=1, normalize="zscore")}
    lsa16_dir = request.getfixturevalue("lsa16_dir")
    data = load_image_set(lsa16_dir, columns={"gesture": "class_name", "group": "subject"})
    data = data.select(np.arange(0, len(data), 40))
    return {"default": data.windows(Window()),                       # 59 x 81
            "48x64": data.windows(Window(size=(64, 48))),            # height 48, width 64
            "81x59": data.windows(Window(size=(59, 81), fit="stretch")),
            "zscore": data.windows(Window(normalize="zscore"))}      # negative values


@pytest.fixture(scope="module")
def coil100_windows(source, request):
    """20 COIL-100 object views (every 50th image) as 59 x 81 windows."""
    if source == "synthetic":
        return _windows.windows(20, (59, 81), seed=4)
    coil100_a_dir = request.getfixturevalue("coil100_a_dir")
    data = load_image_set(coil100_a_dir, columns={"object": "object", "pose": "angle_deg"},
                          verify=False)  # the 70 chosen are decoded by windows()
    return data.select(np.arange(0, len(data), 50)).windows(Window())


@pytest.fixture(scope="module")
def coil20_raw(source, request):
    """24 COIL-20 images at their own 32 x 32: grey values k / 255, so many gradients are
    exactly equal or zero (exact ties on the 45-degree edges)."""
    if source == "synthetic":
        return np.ascontiguousarray(_windows.object_views()["X"][::60])
    return np.ascontiguousarray(request.getfixturevalue("coil20")["X"][::60])


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("transform_sqrt", [False, True])
@pytest.mark.parametrize("block_norm", BLOCK_NORMS)
def test_gold_every_block_norm(lsa16_windows, coil100_windows, block_norm, transform_sqrt,
                               dtype):
    hog = HOG(block_norm=block_norm, transform_sqrt=transform_sqrt)
    X = np.concatenate([lsa16_windows["default"], coil100_windows]).astype(dtype)
    assert _assert_matches(hog, X) < 1e-6


GEOMETRIES = [
    # orientations, pixels_per_cell, cells_per_block, window set
    (9, (8, 8), (3, 3), "default"),      # scikit-image's default blocks
    (4, (8, 8), (2, 2), "default"),      # edges at 45, 90, 135 degrees
    (8, (6, 6), (2, 2), "48x64"),
    (12, (4, 4), (1, 1), "coil20"),
    (6, (7, 5), (3, 2), "81x59"),        # rectangular cells and blocks, partial cells
    (1, (8, 8), (1, 1), "default"),      # one bin
    (2, (3, 3), (2, 2), "coil20"),
    (18, (16, 16), (2, 2), "default"),
    (39, (9, 11), (2, 3), "48x64"),      # scikit-image's last edge is 179.99999999999997
    (7, (59, 81), (1, 1), "default"),    # one cell: the whole window
    (9, (8, 8), (2, 2), "zscore"),       # negative grey values
]


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("block_norm", ["L1-sqrt", "L2-Hys"])
@pytest.mark.parametrize("geometry", GEOMETRIES, ids=lambda g: f"{g[0]}-{g[1]}-{g[2]}-{g[3]}")
def test_gold_geometries(lsa16_windows, coil20_raw, geometry, block_norm, dtype):
    orientations, cell, block, which = geometry
    X = coil20_raw if which == "coil20" else lsa16_windows[which]
    shape = {"default": (59, 81), "48x64": (48, 64), "81x59": (81, 59), "coil20": (32, 32),
             "zscore": (59, 81)}[which]
    hog = HOG(orientations=orientations, pixels_per_cell=cell, cells_per_block=block,
              block_norm=block_norm, window_shape=shape)
    _assert_matches(hog, X.astype(dtype))


@pytest.mark.parametrize("orientations", [4, 8, 12])
def test_gold_exact_ties_on_quantised_images(coil20_raw, orientations):
    # k / 255 grey values: of the 15,827 non-zero gradients, 1151 lie exactly along 0
    # degrees, 135 along 45, 1121 along 90 and 152 along 135
    x, y = _gradients(coil20_raw.reshape(-1, 32, 32))
    for on_edge in (y == 0, x == y, x == 0, x == -y):
        assert np.sum(on_edge & ((x != 0) | (y != 0))) > 100
    for transform_sqrt in (False, True):
        hog = HOG(orientations=orientations, pixels_per_cell=(4, 4), cells_per_block=(2, 2),
                  transform_sqrt=transform_sqrt, window_shape=(32, 32))
        _assert_matches(hog, coil20_raw)


def _gradients(images):
    x = np.zeros_like(images)
    y = np.zeros_like(images)
    x[:, :, 1:-1] = images[:, :, 2:] - images[:, :, :-2]
    y[:, 1:-1, :] = images[:, 2:, :] - images[:, :-2, :]
    return x, y


# -- hand-made windows ------------------------------------------------------------------


def _window(f, shape=(59, 81), dtype=np.float32):
    r, c = np.mgrid[0:shape[0], 0:shape[1]].astype(np.float64)
    return np.ascontiguousarray(f(r, c).reshape(1, -1), dtype=dtype)


def _bin_energy(F, orientations):
    """Sum of the features per orientation bin."""
    return F.reshape(-1, orientations).sum(axis=0)


@pytest.mark.parametrize("block_norm", BLOCK_NORMS)
@pytest.mark.parametrize("value", [0.0, 0.5, 1.0])
def test_constant_window_has_zero_features(block_norm, value):
    X = np.full((3, 59 * 81), value, dtype=np.float32)
    hog = HOG(block_norm=block_norm)
    F = hog.fit_transform(X)
    assert F.shape == (3, 1944)
    assert not F.any()
    _assert_matches(hog, X)


@pytest.mark.parametrize("orientations", [1, 2, 4, 6, 8, 9])
@pytest.mark.parametrize("edge, degrees, pure", [
    (lambda r, c: (c >= 40) * 1.0, 0, True),       # vertical edge: gradient along +x
    (lambda r, c: (c < 40) * 1.0, 0, True),        # along -x: arctan2 gives 180 -> 0
    (lambda r, c: (r >= 30) * 1.0, 90, True),      # horizontal edge: along +y
    (lambda r, c: (r < 30) * 1.0, 90, True),       # along -y: -90 -> 90
    (lambda r, c: (r + c) / 140.0, 45, False),     # ramps: x == y exactly inside
    (lambda r, c: 1 - (r + c) / 140.0, 45, False),
    (lambda r, c: (r - c) / 140.0 + 0.6, 135, False),  # x == -y exactly inside
    (lambda r, c: (c - r) / 140.0 + 0.4, 135, False),
    (lambda r, c: (r + c >= 70) * 1.0, 45, False),     # a diagonal step edge
    (lambda r, c: (c - r >= 10) * 1.0, 135, False),
])
def test_edges_exactly_on_bin_edges(edge, degrees, pure, orientations):
    # the gradients inside the window point exactly along ``degrees`` (on the border, where
    # one derivative is 0, along 0 or 90), on a bin edge wherever orientations * degrees /
    # 180 is an integer: they go to the bin that starts there, as in scikit-image
    X = _window(edge)
    hog = HOG(orientations=orientations, block_norm="L1")
    F = hog.fit_transform(X)
    energy = _bin_energy(F, orientations)
    expected_bin = int(np.floor(degrees * orientations / 180 + 1e-9)) % orientations
    assert np.argmax(energy) == expected_bin
    if pure:
        assert np.flatnonzero(energy).tolist() == [expected_bin]
    _assert_matches(hog, X)
    _assert_matches(hog, X.astype(np.float64))


# gradients (x, y) = (column, row derivative) a hair off a multiple of 45 degrees, or on it
HAIR = 2.0**-52
OFF_AXIS = [
    (1.0, 1e-20), (-1.0, 1e-20), (1.0, -1e-20), (-1.0, -1e-20),      # around 0 / 180
    (1.0, 1e-300), (-1.0, 1e-300), (1.0, -1e-300), (-1.0, -1e-300),
    (1.0, 1e-15), (-1.0, 1e-15), (1.0, -1e-15), (-1.0, -1e-15),
    (1e-20, 1.0), (-1e-20, 1.0), (1e-20, -1.0), (-1e-20, -1.0),      # around 90
    (1.0, 1.0 + HAIR), (1.0 + HAIR, 1.0), (-1.0, -1.0 - HAIR),       # around 45
    (-1.0 - HAIR, -1.0), (1.0, 1.0 + 1e-12), (1.0 + 1e-12, 1.0),
    (1.0, -1.0 - HAIR), (-1.0 - HAIR, 1.0), (1.0 + HAIR, -1.0),      # around 135
    (-1.0, 1.0 + HAIR), (0.5, -0.5), (-0.5, 0.5), (0.5, 0.5),
    (1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0),                # exactly on them
    (1e-30, 1e-30), (3.0, 3.0), (-3.0, -3.0), (3.0, -3.0), (-3.0, 3.0),
]


def _stencils(pairs, shape=(59, 81), cell=8):
    """A window with one gradient ``(x, y)`` per cell: at the cell's centre pixel
    ``(r, c)``, ``I[r, c + 1] = x`` and ``I[r + 1, c] = y`` on a zero background (its
    neighbours see ``-x``, ``-y`` and ``(-y, -x)``-like gradients, all kept)."""
    img = np.zeros(shape)
    n_cc = shape[1] // cell
    for k, (x, y) in enumerate(pairs):
        r, c = (k // n_cc) * cell + cell // 2 - 1, (k % n_cc) * cell + cell // 2 - 1
        img[r, c + 1] = x
        img[r + 1, c] = y
    return img.reshape(1, -1)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("orientations", [1, 2, 4, 8, 9, 12, 39])
def test_within_rounding_of_45_degree_multiples(orientations, dtype):
    # where scikit-image's arctan2 rounds onto a multiple of 45 degrees (or onto 180, which
    # mod 180 folds to 0 or leaves in no bin), the kernel's exact path does the same
    X = np.concatenate([_stencils(OFF_AXIS), _stencils(OFF_AXIS[::-1])]).astype(dtype)
    for block_norm in ("L1", "L2-Hys"):
        hog = HOG(orientations=orientations, cells_per_block=(1, 1), block_norm=block_norm)
        _assert_matches(hog, X)


def test_orientation_180_falls_in_no_bin():
    # arctan2(-1e-20, 1) is -1e-20 rad: in degrees mod 180, 180.0, past the last bin
    assert np.rad2deg(np.arctan2(-1e-20, 1.0)) % 180 == 180.0
    # and arctan2(1e-20, -1) rounds to pi: 180 degrees, mod 180 bin 0
    assert np.rad2deg(np.arctan2(1e-20, -1.0)) % 180 == 0.0
    lone = np.zeros((59, 81))
    lone[10, 11] = 1.0    # pixel (10, 10): x = 1 ...
    lone[9, 10] = 1e-20   # ... y = -1e-20: in no bin
    hog = HOG(orientations=9, cells_per_block=(1, 1), block_norm="L1")
    F = hog.fit_transform(lone.reshape(1, -1)).reshape(7, 10, 9)
    G = _reference(lone.reshape(1, -1), hog).reshape(7, 10, 9)
    np.testing.assert_allclose(F, G, atol=ATOL, rtol=RTOL)
    # cell (1, 1) sees the lost pixel (10, 10), pixel (10, 12) (x = -1: bin 0) and the
    # pixels around (9, 10) / (10, 11) with gradients of 1e-20 or along 90 degrees
    assert F[1, 1, 0] > 0


@pytest.mark.parametrize("shape, cell, block", [
    ((20, 30), (7, 8), (2, 2)),     # 6 rows and 6 columns left out of the cells
    ((59, 81), (8, 8), (2, 2)),     # the paper's window: 3 rows and 1 column left out
    ((17, 13), (5, 4), (3, 3)),
    ((6, 7), (1, 1), (2, 3)),       # one-pixel cells
    ((1, 10), (1, 2), (1, 2)),      # one pixel row: no vertical gradient
    ((10, 1), (3, 1), (2, 1)),
])
def test_windows_not_divisible_by_the_cell(shape, cell, block, seed):
    rng = np.random.default_rng(seed)
    X = rng.uniform(0, 1, (5, shape[0] * shape[1])).astype(np.float32)
    hog = HOG(pixels_per_cell=cell, cells_per_block=block, window_shape=shape)
    _assert_matches(hog, X)
    # pixels two or more rows / columns beyond the last cell do not matter; the one right
    # after it does (it is a neighbour of the last cell's border pixels)
    h_used, w_used = shape[0] // cell[0] * cell[0], shape[1] // cell[1] * cell[1]
    F = hog.fit_transform(X)
    Y = X.reshape(-1, *shape).copy()
    Y[:, h_used + 1:, :] = 0.5
    Y[:, :, w_used + 1:] = 0.5
    np.testing.assert_array_equal(hog.transform(Y.reshape(len(X), -1)), F)


@pytest.mark.parametrize("kind", ["uniform", "quantised", "normal"])
def test_random_windows(kind, seed):
    rng = np.random.default_rng(seed)
    if kind == "uniform":
        X = rng.uniform(0, 1, (20, 59 * 81))
    elif kind == "quantised":  # few grey levels: many exact ties, many zero gradients
        X = rng.integers(0, 4, (20, 59 * 81)) / 3.0
    else:
        X = rng.normal(0, 1, (20, 59 * 81))
    for dtype in (np.float32, np.float64):
        for orientations in (4, 9):
            _assert_matches(HOG(orientations=orientations), X.astype(dtype))


# -- what the transformer promises ------------------------------------------------------


def test_feature_count_and_names():
    for kwargs, n in [({}, 6 * 9 * 2 * 2 * 9), ({"cells_per_block": (3, 3)}, 5 * 8 * 81),
                      ({"orientations": 4, "pixels_per_cell": (16, 16),
                        "window_shape": (48, 64)}, 2 * 3 * 4 * 4)]:
        hog = HOG(**kwargs).fit(np.zeros((1, np.prod(HOG(**kwargs).window_shape))))
        assert hog.n_features_out_ == n
        assert hog.n_features_in_ == np.prod(hog.window_shape)
        names = hog.get_feature_names_out()
        assert len(names) == n and names[0] == "hog0" and names[-1] == f"hog{n - 1}"


def test_dtypes(lsa16_windows):
    X = lsa16_windows["default"][:3]
    hog = HOG().fit(X)
    assert hog.transform(X).dtype == np.float32
    assert hog.transform(X.astype(np.float64)).dtype == np.float64
    F_int = hog.transform((X * 255).astype(np.uint8))  # as floats 0..255, like scikit-image
    assert F_int.dtype == np.float64
    np.testing.assert_allclose(F_int, _reference((X * 255).astype(np.uint8), hog), atol=ATOL,
                               rtol=RTOL)
    # F-ordered and non-contiguous input: the same features
    F = hog.transform(X)
    np.testing.assert_array_equal(hog.transform(np.asfortranarray(X)), F)
    np.testing.assert_array_equal(hog.transform(np.repeat(X, 2, axis=0)[::2]), F)


def test_batch_equals_window_by_window_on_any_thread_count(lsa16_windows):
    X = np.concatenate([lsa16_windows["default"]] * 3)  # 60: the parallel path
    hog = HOG().fit(X)
    F = hog.transform(X)
    one_by_one = np.concatenate([hog.transform(X[i:i + 1]) for i in range(len(X))])
    np.testing.assert_array_equal(F, one_by_one)
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        np.testing.assert_array_equal(hog.transform(X), F)
    finally:
        numba.set_num_threads(before)
    assert hog.transform(X[:0]).shape == (0, hog.n_features_out_)


def test_json_round_trip(lsa16_windows):
    hog = HOG(orientations=6, pixels_per_cell=(6, 7), cells_per_block=(3, 2),
              block_norm="L1-sqrt", transform_sqrt=True, window_shape=(48, 64), power=0.5)
    d = json.loads(json.dumps(hog.to_dict()))
    assert d == {"name": "HOG", "params": {
        "block_norm": "L1-sqrt", "cells_per_block": [3, 2], "orientations": 6,
        "pixels_per_cell": [6, 7], "power": 0.5, "transform_sqrt": True,
        "window_shape": [48, 64]}}
    back = descriptor_from_dict(d)
    assert type(back) is HOG
    assert back.get_params() == hog.get_params()  # tuples again
    X = lsa16_windows["48x64"][:4]
    np.testing.assert_array_equal(back.fit_transform(X), hog.fit_transform(X))


@pytest.mark.parametrize("params, name", [
    ({"orientations": 0}, "orientations"),
    ({"orientations": 2.5}, "orientations"),
    ({"orientations": "9"}, "orientations"),
    ({"pixels_per_cell": (0, 8)}, "pixels_per_cell"),
    ({"pixels_per_cell": (8,)}, "pixels_per_cell"),
    ({"pixels_per_cell": (8.0, 8.0)}, "pixels_per_cell"),
    ({"pixels_per_cell": 8}, "pixels_per_cell"),
    ({"cells_per_block": (2, -1)}, "cells_per_block"),
    ({"cells_per_block": (True, 2)}, "cells_per_block"),
    ({"block_norm": "L3"}, "block_norm"),
    ({"block_norm": "l2-hys"}, "block_norm"),
    ({"transform_sqrt": "yes"}, "transform_sqrt"),
    ({"window_shape": (59,)}, "window_shape"),
    ({"window_shape": (59, 0)}, "window_shape"),
    # a cell larger than the window; fewer cells than one block
    ({"pixels_per_cell": (8, 100)}, "pixels_per_cell"),
    ({"pixels_per_cell": (60, 8)}, "pixels_per_cell"),
    ({"cells_per_block": (8, 2)}, "cells_per_block"),
    ({"cells_per_block": (2, 11)}, "cells_per_block"),
])
def test_bad_parameters_name_themselves(params, name):
    hog = HOG(**params)
    X = np.zeros((2, 59 * 81), dtype=np.float32)
    with pytest.raises(ValueError, match=name) as e:
        hog.fit(X)
    assert repr(params[name])[:3] in str(e.value) or str(params[name]) in str(e.value)
    # and where a model file is read
    with pytest.raises(ValueError, match=name):
        descriptor_from_dict(json.loads(json.dumps(
            {"name": "HOG", "params": {k: list(v) if isinstance(v, tuple) else v
                                       for k, v in params.items()}})))


def test_too_small_window_message():
    with pytest.raises(ValueError, match=r"cells_per_block=\(8, 2\).*at least 64 x 16 pixels"):
        HOG(cells_per_block=(8, 2)).fit(np.zeros((1, 59 * 81)))
    with pytest.raises(ValueError, match=r"pixels_per_cell=\(8, 100\) is larger than the window"):
        HOG(pixels_per_cell=(8, 100)).fit(np.zeros((1, 59 * 81)))


def test_window_length_must_match_window_shape():
    with pytest.raises(ValueError, match=r"window_shape=\(59, 81\).*4779.*X has 100"):
        HOG().fit(np.zeros((2, 100)))
    hog = HOG().fit(np.zeros((2, 59 * 81)))
    with pytest.raises(ValueError, match="4779"):
        hog.transform(np.zeros((2, 100)))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_nan_and_inf_raise(bad, dtype):
    X = np.full((10, 59 * 81), 0.5, dtype=dtype)
    X[7, 100] = bad
    with pytest.raises(ValueError, match="NaN|infinity"):
        HOG().fit(X)
    hog = HOG().fit(X[:2])
    for batch in (X, X[7:8]):  # the parallel and the serial path
        with pytest.raises(ValueError, match=r"NaN or infinity \(window \d+"):
            hog.transform(batch)
    # a NaN in the pixels no cell covers (row 58) is refused too
    Y = np.full((1, 59 * 81), 0.5, dtype=dtype)
    Y[0, -1] = bad
    with pytest.raises(ValueError, match="NaN or infinity"):
        hog.transform(Y)


def test_transform_sqrt_needs_non_negative_windows():
    X = np.full((3, 59 * 81), 0.5, dtype=np.float32)
    X[1, 5] = -0.25
    with pytest.raises(ValueError, match=r"Negative values in data passed to HOG\(transform_sqrt"):
        HOG(transform_sqrt=True).fit(X)
    hog = HOG(transform_sqrt=True).fit(X[[0]])
    with pytest.raises(ValueError, match=r"transform_sqrt=True\): window 1 of 3 has the grey "
                                         r"value -0.25"):
        hog.transform(X)
    HOG(transform_sqrt=False).fit_transform(X)  # fine without the square root


def test_pipeline_with_vpl(coil20):
    # 6 COIL-20 objects, every 4th pose to train, the poses in between to test
    images, obj, pose = coil20["images"], coil20["object"], coil20["pose"]
    X = Window().apply_many(images[obj <= 6])
    y, p = obj[obj <= 6], pose[obj <= 6]
    train, test = p % 4 == 0, p % 4 == 2
    pipe = Pipeline([("hog", HOG()),
                     ("clf", VPLClassifier(n_vq=3, n_pca=6, n_llm=6, random_state=0))])
    pipe.fit(X[train], y[train])
    pred = pipe.predict(X[test])
    assert pred.shape == (test.sum(),) and set(pred) <= set(y)
    assert np.mean(pred == y[test]) > 0.6  # chance 1/6; 0.81 measured (0.81-0.84 by seed)
    assert pipe.named_steps["hog"].n_features_out_ == 1944


def test_as_the_classifiers_descriptor(coil20_like):
    images, obj, pose = coil20_like["images"], coil20_like["object"], coil20_like["pose"]
    keep = (obj <= 4) & (pose % 6 == 0)
    X, y = Window().apply_many(images[keep]), obj[keep]
    clf = VPLClassifier(n_vq=2, n_pca=4, n_llm=4, descriptor=HOG(), random_state=0).fit(X, y)
    pipe = Pipeline([("hog", HOG()),
                     ("clf", VPLClassifier(n_vq=2, n_pca=4, n_llm=4, random_state=0))]).fit(X, y)
    np.testing.assert_array_equal(clf.predict(X), pipe.predict(X))


# scikit-learn's estimator checks that feed windows of another length than the 3 pixels
# the instances in tests/test_sklearn_compat.py describe, each run here with a HOG for its
# length (1 x n windows of one-pixel cells); the lengths are those of scikit-learn 1.6-1.9
OTHER_LENGTH_CHECKS = {
    "check_estimators_overwrite_params": 2,
    "check_estimators_fit_returns_self": 2,
    "check_readonly_memmap_input": 2,
    "check_fit_idempotent": 2,
    "check_fit_check_is_fitted": 2,
    "check_n_features_in": 2,
    "check_n_features_in_after_fitting": 4,
    "check_positive_only_tag_during_fit": 4,
    "check_estimators_dtypes": 5,
    "check_dtype_object": 10,
    "check_fit2d_1sample": 10,
    "check_fit2d_1feature": 1,
}


@pytest.mark.parametrize("transform_sqrt", [False, True])
@pytest.mark.parametrize("check_name, n_features", OTHER_LENGTH_CHECKS.items())
def test_estimator_checks_of_other_lengths(check_name, n_features, transform_sqrt):
    check = getattr(estimator_checks, check_name)
    check("HOG", HOG(pixels_per_cell=(1, 1), cells_per_block=(1, 1),
                     transform_sqrt=transform_sqrt, window_shape=(1, n_features)))


# -- fuzzing against scikit-image -------------------------------------------------------

hypothesis = pytest.importorskip("hypothesis")
st = pytest.importorskip("hypothesis.strategies")
hnp = pytest.importorskip("hypothesis.extra.numpy")

# grey values that make exact ties, hair-off ties, tiny and signed gradients -- in the
# array's own dtype: hypothesis refuses (since 6.17x) an element the dtype cannot hold
# exactly, and a float64 1e-300 or 1 + 2**-52 would not test float32 arithmetic anyway
def _values(dtype):
    info = np.finfo(dtype)
    values = [0.0, 1.0, -1.0, 0.5, 0.25, 3.0, 1e-20, -1e-20, float(info.smallest_subnormal),
              1.0 + float(info.eps), 1.0 - float(info.epsneg), 2.0, 1e-7]
    return sorted({float(dtype(v)) for v in values})


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_fuzz_values_are_held_exactly_by_their_dtype(dtype):
    values = _values(dtype)
    # hypothesis itself accepts every value for an array of this dtype (6.17x refuses one
    # the dtype cannot hold: the break this guards against)
    draw = hypothesis.find(hnp.arrays(dtype, len(values), elements=st.sampled_from(values),
                                      unique=True), lambda a: True)
    assert sorted(draw.tolist()) == values
    # the cast kept what the values are for: hair-off ties on both sides of 1, a tiny
    # value that is not 0, and both signs of a tiny gradient
    info = np.finfo(dtype)
    assert {1.0 + float(info.eps), 1.0 - float(info.epsneg), 1.0} <= set(values)
    assert float(info.smallest_subnormal) in values and float(info.smallest_subnormal) > 0
    assert float(dtype(1e-20)) in values and -float(dtype(1e-20)) in values


@st.composite
def _hog_cases(draw):
    h, w = draw(st.integers(1, 12)), draw(st.integers(1, 12))
    ch, cw = draw(st.integers(1, h)), draw(st.integers(1, w))
    bh, bw = draw(st.integers(1, h // ch)), draw(st.integers(1, w // cw))
    dtype = draw(st.sampled_from([np.float32, np.float64]))
    values = st.one_of(st.sampled_from(_values(dtype)),
                       st.floats(-2, 2, allow_nan=False, width=32 if dtype is np.float32
                                 else 64))
    X = draw(hnp.arrays(dtype, (draw(st.integers(1, 3)), h * w), elements=values))
    hog = HOG(orientations=draw(st.sampled_from([1, 2, 3, 4, 6, 8, 9, 12, 39])),
              pixels_per_cell=(ch, cw), cells_per_block=(bh, bw),
              block_norm=draw(st.sampled_from(BLOCK_NORMS)), window_shape=(h, w))
    return hog, X


@hypothesis.settings(max_examples=300, deadline=None, derandomize=True, database=None)
@hypothesis.given(_hog_cases())
def test_fuzz_against_skimage(case):
    hog, X = case
    _assert_matches(hog, X)
