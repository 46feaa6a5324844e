"""The fits' decisions do not depend on which LAPACK kernel the CPU gets (issue 20, item 2).

OpenBLAS picks its kernels by CPU, so on another machine ``eigh`` and ``svd`` return the
same eigen- and singular vectors up to their sign (arbitrary), their last bits, and -- for
a space of no variance -- any orthonormal basis of it.  Where one of those became a
decision (a random jump drawn in eigenvector coordinates, a cell's null directions, which
choose soft cells) the whole fit went another way: the demo's table differed between an
AVX-512 Xeon and an AVX2 EPYC.  These tests play "another LAPACK" without touching any
BLAS setting: ``scipy.linalg.eigh`` and ``scipy.linalg.svd`` are wrapped to flip signs at
random, add relative noise of a few ulps and rotate null spaces, and every decision of the
fit -- the codebook's winners, the cells, the predictions -- must stay the same.
(benchmarks/bench_blas.py runs the demo under every OpenBLAS kernel of the machine.)
"""

import numpy as np
import pytest
import scipy.linalg

from vplnet import AEVQuantizer, HandCameraClassifier, SangerPCA, make_classifier
from vplnet.data import make_hand_camera_set
from vplnet.nets._common import orient_rows, span_coordinates

_real_eigh = scipy.linalg.eigh
_real_svd = scipy.linalg.svd


def _noise(rng, shape, ulps=4):
    return 1.0 + ulps * np.finfo(np.float64).eps * rng.standard_normal(shape)


def _other_lapack(monkeypatch, seed):
    """Make ``scipy.linalg.eigh`` / ``svd`` answer as another (valid) LAPACK kernel could."""
    rng = np.random.default_rng(seed)

    def eigh(a, *args, **kwargs):
        w, U = _real_eigh(a, *args, **kwargs)
        signs = rng.choice([-1.0, 1.0], size=U.shape[1])
        return w * _noise(rng, w.shape), U * signs * _noise(rng, U.shape)

    def svd(a, full_matrices=True, *args, **kwargs):
        U, S, Vt = _real_svd(a, full_matrices, *args, **kwargs)
        k = len(S)
        signs = rng.choice([-1.0, 1.0], size=k)
        U = U.copy()
        Vt = Vt.copy()
        U[:, :k] *= signs
        Vt[:k] *= signs[:, None]
        # any orthonormal basis of the null space is as valid: rotate it
        rank = int((S > S.max(initial=0.0) * 1e-12).sum())
        if len(Vt) - rank > 1:
            Q, _ = np.linalg.qr(rng.standard_normal((len(Vt) - rank,) * 2))
            Vt[rank:] = Q @ Vt[rank:]
        return U * _noise(rng, U.shape), S * _noise(rng, S.shape), Vt * _noise(rng, Vt.shape)

    monkeypatch.setattr(scipy.linalg, "eigh", eigh)
    monkeypatch.setattr(scipy.linalg, "svd", svd)


@pytest.fixture(scope="module")
def demo_like():
    data = make_hand_camera_set(60, 30, random_state=3)
    return data.X.astype(np.float64), data.targets


def test_orient_rows_fixes_every_sign_and_ignores_a_last_bit_race():
    rng = np.random.default_rng(0)
    W = rng.standard_normal((6, 40))
    assert np.array_equal(orient_rows(W), orient_rows(W * rng.choice([-1.0, 1.0], (6, 1))))
    # two entries of one magnitude and opposite signs, one of them an ulp larger on one
    # machine and an ulp smaller on the other: the first of them decides on both
    W[:, 3], W[:, 7] = 9.0, -9.0
    up, down = W.copy(), W.copy()
    up[:, 7] = np.nextafter(-9.0, -np.inf)
    down[:, 3] = np.nextafter(9.0, np.inf)
    assert np.array_equal(np.sign(orient_rows(up)[:, 3]), np.ones(6))
    assert np.array_equal(np.sign(orient_rows(down)[:, 3]), np.ones(6))
    assert orient_rows(np.zeros((0, 3))).shape == (0, 3)


def test_span_coordinates_have_one_orientation(monkeypatch, demo_like):
    X, _ = demo_like
    Z, B = span_coordinates(X)
    _other_lapack(monkeypatch, 1)
    Z2, B2 = span_coordinates(X)
    # the directions with eigenvalues far from any other: same sign, same values
    assert Z.shape == Z2.shape
    np.testing.assert_allclose(Z2[:, :20], Z[:, :20], atol=1e-8 * np.abs(Z).max())
    np.testing.assert_allclose(B2[:20], B[:20], atol=1e-8)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_aev_codebook_does_not_depend_on_the_lapack_kernel(monkeypatch, demo_like, seed):
    X, _ = demo_like
    ref = AEVQuantizer(12, random_state=seed).fit(X)
    _other_lapack(monkeypatch, 10 + seed)
    other = AEVQuantizer(12, random_state=seed).fit(X)
    assert np.array_equal(other.labels_, ref.labels_)
    np.testing.assert_allclose(other.cluster_centers_, ref.cluster_centers_, atol=1e-10)


def test_exact_pca_completes_a_null_space_the_same_way(monkeypatch):
    # 20 samples on a 4-D plane, 10 components: 4 directions of variance, 6 of none
    rng = np.random.default_rng(4)
    X = rng.standard_normal((20, 4)) @ rng.standard_normal((4, 50)) + rng.standard_normal(50)
    ref = SangerPCA(10, solver="exact").fit(X)
    probe = np.random.default_rng(5).standard_normal((20, 50))
    _other_lapack(monkeypatch, 6)
    other = SangerPCA(10, solver="exact").fit(X)
    np.testing.assert_allclose(other.components_, ref.components_, atol=1e-10)
    # the reconstruction error of new data, which chooses soft cells, is the same
    def residual(m):
        return ((probe - m.mean_) ** 2).sum(1) - (m.transform(probe) ** 2).sum(1)

    np.testing.assert_allclose(residual(other), residual(ref), rtol=1e-10)


@pytest.mark.parametrize("preset", ["paper", "recommended"])
def test_classifier_decisions_do_not_depend_on_the_lapack_kernel(monkeypatch, demo_like,
                                                                 preset):
    X, Y = demo_like
    train, test = np.arange(len(X)) % 4 != 0, np.arange(len(X)) % 4 == 0
    ref = make_classifier(preset, random_state=0).fit(X[train], Y[train])
    _other_lapack(monkeypatch, 7)
    other = make_classifier(preset, random_state=0).fit(X[train], Y[train])
    assert isinstance(other, HandCameraClassifier)
    assert np.array_equal(other.predict(X[test]), ref.predict(X[test]))
    np.testing.assert_allclose(other.channel_outputs(X[test]),
                               ref.channel_outputs(X[test]), atol=1e-8)
