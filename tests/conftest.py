"""Shared fixtures: the real image data in ../shared/data, and a per-run seed.

Tests that need the data skip when the folder is absent, and fail instead when
``VPLNET_REQUIRE_DATA=1`` (as CI sets it).  The gold and SVD tests, whose checks do not
depend on the windows being real images, take ``coil20_like`` instead of ``coil20``: they
run once on COIL-20 (under the same rule) and once, always, on ``synthetic`` windows built
in code (``tests/_windows.py``), so they run without the data too.  The seed is printed in
the test header; reproduce a run with ``VPLNET_SEED=<seed> pytest``.

BLAS (OpenBLAS, numpy's and scipy's) runs one thread in the tests, and in the processes
they start, unless ``OPENBLAS_NUM_THREADS`` is set: the suite runs on two cores beside its
own workers, servers and browsers, and OpenBLAS's second thread, spinning while a core is
taken, made a 1500 x 1024 SVD 10 times slower (1.5 s -> 16 s).  The library's own thread
limits are tested inside a wider limit (tests/evaluation/test_paper_table.py).
"""

import csv
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy is imported

from pathlib import Path

import numpy as np
import pytest

import _windows

DATA_DIR = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"
# drawn once, by the first process that reads this (pytest's main one): the environment
# carries it to the worker processes of pytest-xdist, so every test sees the header's seed
_SEED = int(os.environ.setdefault("VPLNET_SEED",
                                  str(np.random.SeedSequence().entropy % 10_000)))


def pytest_report_header(config):
    return f"vplnet: random seed {_SEED} (reproduce with VPLNET_SEED={_SEED}); data {DATA_DIR}"


@pytest.fixture
def seed():
    """A seed for this run; tests must pass for any seed."""
    return _SEED


def _require(path):
    if not path.exists():
        message = f"real image data not found at {path} (see ../shared/data/README.md)"
        if os.environ.get("VPLNET_REQUIRE_DATA") == "1":
            pytest.fail(message + " and VPLNET_REQUIRE_DATA=1")
        pytest.skip(message)
    return path


@pytest.fixture(scope="session")
def coil20():
    """COIL-20 at 32x32: images (1440, 32, 32) float32 in [0, 1], object 1..20, pose 0..71."""
    path = _require(DATA_DIR / "coil20" / "coil20_32x32.npz")
    with np.load(path) as d:
        images = d["images"].astype(np.float32) / 255.0
        return {"images": images, "X": images.reshape(len(images), -1),
                "object": d["object"].astype(int), "pose": d["pose"].astype(int)}


@pytest.fixture(scope="session", params=["coil20", "synthetic"])
def coil20_like(request):
    """COIL-20 (the ``coil20`` fixture, skipped without the data) or, for the ``synthetic``
    parameter, the same layout built in code: 20 objects x 72 poses at 32x32, k / 255."""
    if request.param == "synthetic":
        return _windows.object_views()
    return request.getfixturevalue("coil20")


@pytest.fixture(scope="session")
def lsa16_dir():
    """The LSA16 handshape folder (images/ + labels.csv: file, class, class_name, subject, ...)."""
    return _require(DATA_DIR / "lsa16" / "labels.csv").parent


@pytest.fixture(scope="session")
def coil100_a_dir():
    """The COIL-100 objects 2-50 folder (images/ + labels.csv: file, object, angle_deg)."""
    return _require(DATA_DIR / "coil100_a" / "labels.csv").parent


@pytest.fixture(scope="session")
def coil_six(coil100_a_dir, tmp_path_factory):
    """COIL-100 objects 2..7 at all 72 angles (432 windows): a labels.csv of those rows
    next to a link to the shared images folder (nothing copied).  The command-line tests
    of the view protocol run on it: the same code as on all 49 objects, an eighth of the
    images to decode."""
    root = tmp_path_factory.mktemp("coil6")
    with open(coil100_a_dir / "labels.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    keep = [rows[0]] + [r for r in rows[1:] if r[1] in {"2", "3", "4", "5", "6", "7"}]
    with open(root / "labels.csv", "w", newline="") as fh:
        csv.writer(fh).writerows(keep)
    (root / "images").symlink_to(coil100_a_dir / "images", target_is_directory=True)
    return root
