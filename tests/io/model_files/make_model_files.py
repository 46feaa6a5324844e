"""Write the model files of ``tests/io/model_files`` (the format-identity fixtures).

The stored files were written by this script with the vplnet of commit 93a7af2, before the
nets owned their saved state; ``tests/io/test_model_format.py`` checks that today's
``save_model`` writes them again, member for member (only ``created`` may differ), from
what ``load_model`` reads.  Run ``python tests/io/model_files/make_model_files.py OUT``
with another vplnet on ``PYTHONPATH`` to compare two versions on one machine
(``--large`` adds a fit of more than 2^20 values, the float32 / randomized-PCA path).
"""

import argparse
import io
import json
import zipfile
from pathlib import Path

import numpy as np

from vplnet import HandCameraClassifier, VPLClassifier
from vplnet.data import Window
from vplnet.features import HOG
from vplnet.io import load_model, save_model

try:
    from vplnet.data import data_checksum
except ImportError:  # the vplnet before the checksum moved to vplnet.data
    from vplnet.io import data_checksum

TABLE = [["left", "", ""], ["right", "", ""], ["", "cube", "stable"],
         ["", "cube", "unstable"], ["", "bolt", "semi-stable"], ["", "bolt", "stable"]]


def blobs(seed, n_classes=3, per_class=15, d=12, dtype=np.float64):
    rng = np.random.default_rng(seed)
    centres = rng.normal(0, 4, (n_classes, d))
    X = np.vstack([c + rng.normal(0, 1, (per_class, d)) for c in centres]).astype(dtype)
    return X, np.repeat(np.arange(n_classes), per_class)


def table_data(seed, per_row=6, d=20):
    rng = np.random.default_rng(seed)
    centres = rng.normal(0, 4, (len(TABLE), d))
    X = np.vstack([c + rng.normal(0, 0.3, (per_row, d)) for c in centres])
    return X, np.array([row for row in TABLE for _ in range(per_row)], dtype=object)


def models(large=False):
    """``(name, fitted model, save_model keywords)`` of every fixture."""
    X, y = blobs(1)
    yield "vpl_default", VPLClassifier(4, 3, 4, random_state=1).fit(X, y), {}
    X32, _ = blobs(2, dtype=np.float32)
    yield "vpl_float32_wta_gha_online_soft", VPLClassifier(
        4, 3, 4, vq_algorithm="wta", pca_solver="gha", llm_solver="online", llm_mode="soft",
        random_state=2).fit(X32, y), {}
    names = np.array(["a", "b", "c"])[y]
    yield "vpl_str_fscl_reconstruction", VPLClassifier(
        4, 3, 4, vq_algorithm="fscl", cell_assignment="reconstruction",
        random_state=3).fit(X, names), {}
    yield "vpl_object_soft_cells", VPLClassifier(
        3, 2, 3, cell_assignment="soft", random_state=4).fit(X, names.astype(object)), {}
    Xs, ys = blobs(5, n_classes=2, per_class=12)
    yield "vpl_bool_one_window_cells", VPLClassifier(
        24, 3, 2, random_state=5).fit(Xs, np.array([True, False])[ys]), {}
    yield "vpl_float_labels_plain_pca", VPLClassifier(1, 3, 3, random_state=6).fit(
        X, np.array([1.0, 3.0, 7.0])[y]), {}
    Xt, Yt = table_data(7)
    yield "hc_window_checksum", HandCameraClassifier(6, 3, 3, random_state=7).fit(Xt, Yt), {
        "window": Window(size=(5, 4), rect=(0.1, 0.1, 0.8, 0.8), normalize="zscore"),
        "data_checksum": data_checksum(Xt, Yt)}
    rng = np.random.default_rng(8)
    Xh = rng.uniform(0, 1, (60, 256))
    Xh[30:, :128] += 1.0
    yield "hc_hog", HandCameraClassifier(
        3, 2, 3, descriptor=HOG(window_shape=(16, 16), pixels_per_cell=(4, 4)),
        random_state=8).fit(Xh, Yt[np.arange(60) % 36]), {}
    hc = HandCameraClassifier(4, 2, 3, partial_fit_buffer=20, random_state=9)
    for start in range(0, 36, 8):
        hc.partial_fit(Xt[start:start + 8], Yt[start:start + 8],
                       classes={"gesture": ["left", "right"], "object": ["bolt", "cube"],
                                "stability": ["stable", "semi-stable", "unstable"]})
    yield "hc_streamed", hc, {}
    if large:
        rng = np.random.default_rng(10)
        Xl = (rng.normal(0, 1, (1000, 1100)) + np.repeat(rng.normal(0, 3, (4, 1100)), 250,
                                                          axis=0)).astype(np.float32)
        yield "vpl_large_float32", VPLClassifier(4, 8, 6, random_state=10).fit(
            Xl, np.repeat(np.arange(4), 250)), {}


def as_format_1(path, out):
    """``path`` rewritten as the first format (no descriptor fields) by the oldest writer
    (no cell temperature or component order in the state; the PCA nets' solver is their
    parameter, not a fitted value)."""
    with zipfile.ZipFile(path) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    meta = json.loads(members["metadata.json"])
    meta["format_version"] = 1
    del meta["descriptor"], meta["n_descriptor_features"], meta["params"]["descriptor"]
    del meta["state"]["cell_tau"]
    for p in meta["state"]["pca"]:
        if p is not None:
            p["params"]["solver"] = p.pop("solver")
            del p["components_order"]
    members["metadata.json"] = json.dumps(meta, indent=1).encode()
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for n, b in members.items():
            zf.writestr(n, b)
    Path(out).write_bytes(buf.getvalue())


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--large", action="store_true")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for name, model, kwargs in models(args.large):
        save_model(model, args.out / f"{name}.npz", **kwargs)
    as_format_1(args.out / "hc_window_checksum.npz", args.out / "format1_hc.npz")
    save_model(load_model(args.out / "format1_hc.npz"), args.out / "format1_hc_resaved.npz")


if __name__ == "__main__":
    main()
