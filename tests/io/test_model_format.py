"""The model-file format does not change: files written before the nets owned their saved
state (``tests/io/model_files``, by ``make_model_files.py`` at commit 93a7af2) load, and
``save_model`` writes them again member for member -- the same members in the same order,
every ``.npy`` byte for byte, ``metadata.json`` character for character but ``created``."""

import json
import re
import zipfile
from pathlib import Path

import numpy as np
import pytest

from vplnet import HandCameraClassifier, VPLClassifier
from vplnet.data import Window
from vplnet.io import load_model, save_model
from vplnet.io._reader import expected_shapes

FILES = Path(__file__).parent / "model_files"
STORED = sorted(p.name for p in FILES.glob("*.npz") if not p.name.startswith("format1"))
_CREATED = re.compile(r'"created": "[^"]*"')


def members(path):
    """``[(name, bytes)]`` of the archive, ``created`` blanked in the metadata."""
    with zipfile.ZipFile(path) as zf:
        out = [(i.filename, zf.read(i)) for i in zf.infolist()]
    return [(n, _CREATED.sub('"created": ""', b.decode()).encode() if n == "metadata.json"
             else b) for n, b in out]


def assert_same_file(written, stored):
    got, want = members(written), members(stored)
    assert [n for n, _ in got] == [n for n, _ in want]
    for (name, a), (_, b) in zip(got, want):
        assert a == b, f"member {name} differs from the stored file's"


@pytest.mark.parametrize("name", STORED)
def test_a_stored_file_is_written_again_identically(tmp_path, name):
    stored = FILES / name
    info = json.loads(dict(members(stored))["metadata.json"])
    window = info["window"]
    again = save_model(load_model(stored), tmp_path / name,
                       window=None if window is None else Window.from_dict(window),
                       data_checksum=info["data_checksum"])
    assert_same_file(again, stored)


def test_a_format_1_file_loads_as_it_did(tmp_path):
    """The oldest writer's file (no descriptor fields, no cell temperature or component
    order, the PCA solver a parameter) loads to the model the older code loaded: saved, it
    is the file the older code wrote from it."""
    again = save_model(load_model(FILES / "format1_hc.npz"), tmp_path / "again.npz")
    assert_same_file(again, FILES / "format1_hc_resaved.npz")
    a, b = load_model(FILES / "format1_hc.npz"), load_model(FILES / "hc_window_checksum.npz")
    X = np.random.default_rng(0).normal(0, 4, (30, a.n_features_in_))
    np.testing.assert_array_equal(a.channel_outputs(X), b.channel_outputs(X))


def _fits(seed):
    rng = np.random.default_rng(seed)
    X = np.r_[rng.normal(0, 1, (30, 10)), rng.normal(3, 1, (30, 10))]
    y = np.repeat([0, 1], 30)
    Y = np.array([["left", "", ""], ["", "cube", "stable"]], dtype=object)[y]
    yield VPLClassifier(4, 3, 4, random_state=seed).fit(X, y)
    yield VPLClassifier(3, 2, 3, cell_assignment="soft", llm_mode="soft",
                        random_state=seed).fit(X.astype(np.float32), y)
    yield VPLClassifier(30, 2, 2, random_state=seed).fit(X, y)  # cells without a PCA net
    yield HandCameraClassifier(4, 3, 3, random_state=seed).fit(X, Y)
    hc = HandCameraClassifier(3, 2, 3, partial_fit_buffer=20, random_state=seed)
    for start in range(0, 60, 16):
        hc.partial_fit(X[start:start + 16], Y[start:start + 16],
                       classes={"gesture": ["left"], "object": ["cube"],
                                "stability": ["stable"]})
    yield hc


def test_a_fitted_model_writes_the_file_its_loaded_copy_writes(tmp_path, seed):
    """What a fit hands over and what the file restores are the same state."""
    for i, model in enumerate(_fits(seed)):
        first = save_model(model, tmp_path / f"{i}.npz")
        again = save_model(load_model(first), tmp_path / f"{i}-again.npz")
        assert_same_file(again, first)


def test_the_arrays_a_net_hands_over_are_the_ones_the_reader_bounds(seed):
    """Every array of a fitted net's state has the name, kind and shape that the reader
    checks before it reads any array data (none escapes the bounds)."""
    for model in _fits(seed):
        arrays, values = model._get_state()
        meta = {"estimator": type(model).__name__, **values}
        shapes = expected_shapes(meta, "model.npz")
        assert list(arrays) == list(shapes)
        n_nodes = int(arrays["llm/n_nodes"].sum())
        for name, (kind, shape) in shapes.items():
            a = arrays[name]
            assert a.shape == tuple(n_nodes if v is None else v for v in shape), name
            if kind is not None:
                assert a.dtype.kind in (kind + "u" if kind == "i" else kind), name
