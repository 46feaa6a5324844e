"""The Display objects of vplnet.plots, drawn from models fitted on real images (LSA16 hands
+ COIL-100 objects in the 81 x 59 window; COIL-20 at 32 x 32) and on the synthetic set (the
only one with stability labels): every image is the model's array, reshaped, exactly; the
bars, matrices and error examples equal independent computations."""

import sys
from collections import Counter

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from sklearn.metrics import confusion_matrix  # noqa: E402

from vplnet import HandCameraClassifier, VPLClassifier  # noqa: E402
from vplnet.data import Window, load_image_set, make_hand_camera_set, mix_image_sets  # noqa: E402
from vplnet.evaluation import scene_labels  # noqa: E402
from vplnet.io import save_model  # noqa: E402
from vplnet.plots import (  # noqa: E402
    CodebookDisplay,
    CodebookUseDisplay,
    ErrorExamplesDisplay,
    LocalComponentsDisplay,
    TaskConfusionDisplay,
)

SHAPE = (59, 81)


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


@pytest.fixture(scope="module")
def mixed(lsa16_dir, coil100_a_dir):
    """6 LSA16 handshapes + 5 COIL-100 objects, 12 images each, as 81 x 59 windows."""
    # verify=False: only the 132 images mixed are decoded (by windows()), not all 4298
    g = load_image_set(lsa16_dir, columns={"gesture": "class_name", "group": "subject"},
                       verify=False)
    o = load_image_set(coil100_a_dir, columns={"file": "file", "object": "object"},
                       verify=False)
    g = g.select(np.isin(g.targets[:, 0], ["five", "fist", "index", "L", "thumb", "V"]))
    o = o.select(np.isin(o.targets[:, 1], ["2", "7", "12", "17", "22"]))
    s = mix_image_sets([g, o], per_class=12, random_state=0)
    return s.windows(Window()), s.targets


@pytest.fixture(scope="module")
def fitted(mixed):
    X, Y = mixed
    return HandCameraClassifier(n_vq=6, n_pca=4, n_llm=5, random_state=0).fit(X, Y)


@pytest.fixture(scope="module")
def split_predictions(mixed):
    """A model trained on the even rows, its predictions and margins on the odd rows."""
    X, Y = mixed
    clf = HandCameraClassifier(n_vq=4, n_pca=3, n_llm=3, random_state=0).fit(X[::2], Y[::2])
    r = clf.recognise(X[1::2])
    return clf, X[1::2], Y[1::2], r.table(), r.margin


def test_codebook_images_are_the_reference_vectors(mixed, fitted):
    X, Y = mixed
    d = CodebookDisplay.from_estimator(fitted, X, Y)
    assert len(d.images_) == fitted.n_cells_ == 6
    cells = fitted.features(X)[0]
    scene = scene_labels(Y)
    for c, im in enumerate(d.images_):
        a = im.get_array()
        assert a.shape == SHAPE
        np.testing.assert_array_equal(a, fitted.reference_vectors_[c].reshape(SHAPE))
        count = Counter(scene[cells == c])
        n_top = max(count.values())
        top = min(k for k, n in count.items() if n == n_top)  # a tie: the first in order
        assert d.majority[c] == top
        assert d.majority_share[c] == pytest.approx(n_top / np.sum(cells == c))
        assert d.axes_[c].get_title().startswith(f"cell {c}: {np.sum(cells == c)} won\n")
    np.testing.assert_array_equal(d.counts, np.bincount(cells, minlength=6))
    # one grey scale for all cells
    assert {im.norm.vmin for im in d.images_} == {float(fitted.reference_vectors_.min())}


def test_codebook_without_windows_shows_the_training_counts(fitted):
    d = CodebookDisplay.from_estimator(fitted)
    np.testing.assert_array_equal(d.counts, fitted.cell_sizes_)
    assert d.majority is None
    assert d.axes_[0].get_title() == f"cell 0: {fitted.cell_sizes_[0]} won"


def test_local_components_are_each_cells_pcs_in_a_signed_map(mixed, fitted):
    X, _ = mixed
    d = LocalComponentsDisplay.from_estimator(fitted, X)
    cells = fitted.features(X)[0]
    assert len(d.mean_images_) == fitted.n_cells_
    n_images = 0
    for c in range(fitted.n_cells_):
        pca = fitted.pca_nets_[c]
        np.testing.assert_array_equal(d.mean_images_[c].get_array(), pca.mean_.reshape(SHAPE))
        assert len(d.component_images_[c]) == pca.n_components_ == 4
        Xc = X[cells == c].astype(np.float64)
        total = Xc.var(axis=0, ddof=1).sum()
        for k, im in enumerate(d.component_images_[c]):
            assert im.get_array().shape == SHAPE
            np.testing.assert_array_equal(im.get_array(), pca.components_[k].reshape(SHAPE))
            assert im.norm.vmin == -im.norm.vmax == -np.abs(pca.components_[k]).max()
            share = 100 * pca.explained_variance_[k] / total
            assert d.axes_[c, 1 + k].get_title() == f"PC{k + 1}: {share:.1f} %"
        n_images += 1 + pca.n_components_
    assert sum(len(a.get_images()) for a in d.figure_.axes) == n_images


def test_local_components_subset_and_limit(fitted):
    d = LocalComponentsDisplay.from_estimator(fitted, cells=[2, 0], n_components=2)
    assert d.cells == [2, 0] and d.axes_.shape == (2, 3)
    np.testing.assert_array_equal(d.component_images_[0][1].get_array(),
                                  fitted.pca_nets_[2].components_[1].reshape(SHAPE))
    assert d.axes_[0, 1].get_title().startswith("PC1: var ")  # no windows: the variance
    with pytest.raises(ValueError, match=r"cells=\[9\] are not cells of the model"):
        LocalComponentsDisplay.from_estimator(fitted, cells=[9])


def test_codebook_use_bars_are_the_win_frequencies(mixed, fitted):
    X, Y = mixed
    d = CodebookUseDisplay.from_estimator(fitted, X, Y)
    cells = fitted.features(X)[0]
    scene = scene_labels(Y)
    classes = sorted(set(scene))
    assert len(d.bars_) == len(classes) == 11
    heights = np.array([[b.get_height() for b in bars] for bars in d.bars_])
    for bars_h, k in zip(heights, classes):
        np.testing.assert_allclose(bars_h, np.bincount(cells[scene == k], minlength=6) / len(X))
    np.testing.assert_allclose(heights.sum(axis=0), np.bincount(cells, minlength=6) / len(X))
    assert heights.sum() == pytest.approx(1.0)
    # the uniform 1/N line AEV aims at
    assert [tuple(line.get_ydata()) for line in d.ax_.get_lines()] == [(1 / 6, 1 / 6)]
    plain = CodebookUseDisplay.from_estimator(fitted)
    np.testing.assert_allclose([b.get_height() for b in plain.bars_[0]],
                               fitted.cell_sizes_ / fitted.cell_sizes_.sum())


def test_confusion_matrices_equal_sklearn(split_predictions):
    clf, X, Y, P, _ = split_predictions
    d = TaskConfusionDisplay.from_estimator(clf, X, Y)
    t, p = scene_labels(Y), scene_labels(P)
    labels = sorted(set(t) | set(p))  # gesture:... sorts before object:...
    np.testing.assert_array_equal(d.displays_["scene"].confusion_matrix,
                                  confusion_matrix(t, p, labels=labels))
    assert d.labels["scene"] == labels
    for task, col in (("gesture", 0), ("object", 1)):
        keep = (Y[:, col] != "") & (P[:, col] != "")
        classes = sorted(set(Y[Y[:, col] != "", col]) | set(P[P[:, col] != "", col]))
        np.testing.assert_array_equal(
            d.displays_[task].confusion_matrix,
            confusion_matrix(Y[keep, col].astype(str), P[keep, col].astype(str),
                             labels=classes))
    assert d.matrices["scene"].sum() == len(Y)
    assert "stability" not in d.displays_  # the real set has no stability labels
    assert set(d.axes_) == {"scene", "gesture", "object", "stability"}
    # the drawn numbers are the matrix
    texts = d.displays_["scene"].text_
    assert [int(tx.get_text()) for tx in texts.ravel()] == d.matrices["scene"].ravel().tolist()


def test_stability_confusion_on_the_synthetic_set():
    data = make_hand_camera_set(36, 30, random_state=1)
    X, Y = data.X, data.targets
    clf = HandCameraClassifier(n_vq=4, n_pca=4, n_llm=4, random_state=0).fit(X[::2], Y[::2])
    P = clf.predict(X[1::2])
    d = TaskConfusionDisplay.from_predictions(Y[1::2], P)
    det = (Y[1::2, 1] != "") & (P[:, 1] != "")
    order = ["stable", "semi-stable", "unstable"]
    np.testing.assert_array_equal(
        d.displays_["stability"].confusion_matrix,
        confusion_matrix(Y[1::2][det, 2].astype(str), P[det, 2].astype(str), labels=order))
    assert list(d.displays_["stability"].display_labels) == order


def test_error_examples_are_exactly_the_misclassified_windows(split_predictions):
    clf, X, Y, P, margin = split_predictions
    wrong = np.flatnonzero(scene_labels(Y) != scene_labels(P))  # no stability labels here
    assert len(wrong) >= 3, "the small model should make a few errors on held-out windows"
    d = ErrorExamplesDisplay.from_estimator(clf, X, Y, max_examples=100)
    np.testing.assert_array_equal(d.indices, wrong)
    np.testing.assert_array_equal(d.shown_, wrong)
    for k, i in enumerate(wrong):
        np.testing.assert_array_equal(d.images_[k].get_array(), X[i].reshape(SHAPE))
        assert d.margins[k] == margin[i]
        true = Y[i, 0] or Y[i, 1]
        pred = P[i, 0] or P[i, 1]
        assert d.axes_[k].get_title() == f"#{i}: {true}\n-> {pred} (m {margin[i]:.2f})"


def test_error_examples_spread_over_the_true_classes(split_predictions):
    _, X, Y, P, _ = split_predictions
    truth = scene_labels(Y)
    wrong = np.flatnonzero(truth != scene_labels(P))
    classes = sorted(set(truth[wrong]))
    k = len(classes)
    d = ErrorExamplesDisplay.from_predictions(X, Y, P, max_examples=k)
    np.testing.assert_array_equal(d.indices, wrong)  # all errors listed
    assert len(d.images_) == k
    assert sorted(set(truth[d.shown_])) == classes  # one of every class that has errors
    assert np.all(np.diff(d.shown_) > 0)


def test_stability_errors_count_and_no_errors_panel():
    Y = np.array([["left", "", ""], ["", "cube", "stable"], ["", "cube", "stable"]],
                 dtype=object)
    P = np.array([["left", "", ""], ["", "cube", "unstable"], ["", "cube", "stable"]],
                 dtype=object)
    X = np.random.default_rng(0).random((3, 59 * 81))
    d = ErrorExamplesDisplay.from_predictions(X, Y, P)
    assert d.indices.tolist() == [1]
    assert d.axes_[0].get_title() == "#1: cube/stable\n-> cube/unstable"
    none = ErrorExamplesDisplay.from_predictions(X, Y, Y)
    assert none.indices.tolist() == [] and none.images_ == []


def test_model_file_window_gives_the_shape_and_coil20_with_image_shape(coil20, tmp_path):
    X = coil20["X"][::6]
    y = coil20["object"][::6]
    clf = VPLClassifier(n_vq=5, n_pca=3, n_llm=3, random_state=0).fit(X, y)
    with pytest.raises(ValueError, match="1024 features.*image_shape"):
        CodebookDisplay.from_estimator(clf)
    with pytest.raises(ValueError, match=r"image_shape=\(59, 81\) holds 4779 pixels.*1024"):
        CodebookDisplay.from_estimator(clf, image_shape=(59, 81))
    d = CodebookDisplay.from_estimator(clf, X, y, image_shape=(32, 32))
    np.testing.assert_array_equal(d.images_[3].get_array(),
                                  clf.reference_vectors_[3].reshape(32, 32))
    # upright: the npz is upright, so the image of a window is the window itself
    np.testing.assert_array_equal(
        ErrorExamplesDisplay.from_predictions(X[:1], [1], [2], image_shape=(32, 32))
        .images_[0].get_array(), coil20["images"][0])
    # a model file saved with a 32 x 32 window needs no image_shape
    path = tmp_path / "coil.npz"
    save_model(clf, path, window=Window(size=(32, 32)))
    d = LocalComponentsDisplay.from_estimator(path)
    np.testing.assert_array_equal(d.component_images_[1][2].get_array(),
                                  clf.pca_nets_[1].components_[2].reshape(32, 32))
    e = ErrorExamplesDisplay.from_estimator(str(path), X, y)
    wrong = np.flatnonzero(clf.predict(X) != y)
    np.testing.assert_array_equal(e.indices, wrong)


def test_unfitted_and_bad_arguments():
    from sklearn.exceptions import NotFittedError

    with pytest.raises(NotFittedError):
        CodebookDisplay.from_estimator(HandCameraClassifier())
    with pytest.raises(TypeError, match="expected a fitted VPLClassifier"):
        CodebookUseDisplay.from_estimator(object())
    with pytest.raises(ValueError, match="X, y_true and y_pred have 2, 2 and 1 rows"):
        ErrorExamplesDisplay.from_predictions(np.zeros((2, 4779)), ["a", "b"], ["a"])


def test_missing_matplotlib_names_the_extra(monkeypatch):
    from vplnet.plots._common import pyplot

    monkeypatch.setitem(sys.modules, "matplotlib.pyplot", None)
    with pytest.raises(ImportError, match=r'pip install "vplnet\[plot\]"'):
        pyplot()


def test_labels_with_dollars_are_drawn_as_text_and_axes_can_be_given():
    """A class named like mathtext is escaped (drawing it would fail otherwise); each
    Display draws into Axes it is given."""
    import io

    rng = np.random.default_rng(0)
    X = np.r_[rng.normal(0.2, 0.05, (12, 4779)), rng.normal(0.7, 0.05, (12, 4779))]
    Y = np.array([["$x^$", "", ""]] * 6 + [["b", "", ""]] * 6 + [["", "c$1$", "s$"]] * 6
                 + [["", "c$1$", "t"]] * 6, dtype=object)
    clf = HandCameraClassifier(n_vq=2, n_pca=2, n_llm=2, random_state=0).fit(X, Y)
    P = Y[::-1]
    conf = TaskConfusionDisplay.from_predictions(Y, P)
    assert list(conf.displays_["scene"].display_labels) == [r"gesture:\$x^\$", "gesture:b",
                                                             r"object:c\$1\$"]
    err = ErrorExamplesDisplay.from_predictions(X, Y, P)
    assert err.axes_[0].get_title() == "#0: \\$x^\\$\n-> c\\$1\\$/t"
    fig, axes = plt.subplots(1, 3)
    use = CodebookUseDisplay.from_estimator(clf, X, Y, ax=axes[0])
    book = CodebookDisplay.from_estimator(clf, X, Y, ax=axes[1:])
    assert use.ax_ is axes[0] and list(book.axes_) == list(axes[1:])
    assert use.figure_ is book.figure_ is fig
    for f in (conf.figure_, err.figure_, fig):
        f.savefig(io.BytesIO(), format="png")  # mathtext would raise here
    with pytest.raises(ValueError, match="ax has 1 Axes but 2 panels"):
        CodebookDisplay.from_estimator(clf, ax=axes[:1])
    with pytest.raises(ValueError, match=r"ax lacks Axes for \['gesture', 'object'"):
        TaskConfusionDisplay.from_predictions(Y, P, ax={"scene": axes[0]})


# -- models with a descriptor: the pictures are of its space -----------------------------


@pytest.fixture(scope="module")
def fitted_hog(mixed):
    from vplnet.features import HOG

    X, Y = mixed
    return HandCameraClassifier(n_vq=4, n_pca=5, n_llm=3, descriptor=HOG(),
                                random_state=0).fit(X, Y)


def _cell_means(X, cells, n):
    return [X[cells == c].astype(np.float64).mean(axis=0) for c in range(n)]


def test_codebook_of_a_hog_model_is_its_glyphs_above_the_windows_means(mixed, fitted_hog):
    X, Y = mixed
    model = fitted_hog
    refs = model.reference_vectors_
    assert refs.shape == (4, 1944)  # the reference vectors are HOG vectors, not windows
    d = CodebookDisplay.from_estimator(model, X, Y)
    cells = model.features(X)[0]
    pictures = [model.descriptor_.feature_image(r) for r in refs]
    assert len(d.images_) == len(d.window_images_) == 4
    for c in range(4):
        np.testing.assert_array_equal(d.images_[c].get_array(), pictures[c])
        assert d.images_[c].get_array().shape == (59 * 4, 81 * 4)
        np.testing.assert_allclose(d.window_images_[c].get_array(),
                                   _cell_means(X, cells, 4)[c].reshape(SHAPE), rtol=1e-12)
        assert d.axes_[c].get_title().startswith(f"cell {c}: {np.sum(cells == c)} won\n")
        assert d.axes_[4 + c].get_title() == "its windows' mean"
    # one scale for the glyphs, one for the windows
    assert {im.norm.vmin for im in d.images_} == {min(float(p.min()) for p in pictures)}
    assert {im.norm.vmax for im in d.images_} == {max(float(p.max()) for p in pictures)}
    title = d.figure_._suptitle.get_text()
    assert title.startswith("VQ reference vectors in the HOG space (4 cells), each above the "
                            "mean of the windows it wins\nHOG orientation glyphs: in every 8 x 8 "
                            "cell")
    # without windows: the glyphs alone, captioned with the training counts
    alone = CodebookDisplay.from_estimator(model)
    assert alone.window_images_ is None and len(alone.images_) == 4
    assert alone.axes_[0].get_title() == f"cell 0: {model.cell_sizes_[0]} won"
    none = CodebookDisplay.from_estimator(model, X, Y, window_means=False)
    assert none.window_images_ is None
    with pytest.raises(ValueError, match="window_means=True needs the windows X"):
        CodebookDisplay.from_estimator(model, window_means=True)


def test_local_components_of_a_hog_model_are_glyphs_with_shares_of_hog_variance(
        mixed, fitted_hog, tmp_path):
    X, _ = mixed
    model = fitted_hog
    d = LocalComponentsDisplay.from_estimator(model, X)
    cells = model.features(X)[0]
    F = model.describe(X).astype(np.float64)
    draw = model.descriptor_.feature_image
    assert d.axes_.shape == (4, 2 + 5)  # the windows' mean, the cell's mean, 5 PCs
    shares_differ = False
    for c in range(4):
        pca = model.pca_nets_[c]
        np.testing.assert_array_equal(d.mean_images_[c].get_array(), draw(pca.mean_))
        np.testing.assert_allclose(d.window_images_[c].get_array(),
                                   _cell_means(X, cells, 4)[c].reshape(SHAPE), rtol=1e-12)
        assert d.axes_[c, 0].get_title() == f"cell {c}: its windows"
        assert d.axes_[c, 1].get_title() == "mean (HOG)"
        total = F[cells == c].var(axis=0, ddof=1).sum()  # in the HOG space
        pixel_total = X[cells == c].astype(np.float64).var(axis=0, ddof=1).sum()
        for k, im in enumerate(d.component_images_[c]):
            picture = draw(pca.components_[k])
            np.testing.assert_array_equal(im.get_array(), picture)
            assert picture.min() < 0 < picture.max()  # signed: red and blue
            assert im.norm.vmin == -im.norm.vmax == -np.abs(picture).max()
            assert im.get_cmap().name == "RdBu_r"
            share = 100 * pca.explained_variance_[k] / total
            assert d.axes_[c, 2 + k].get_title() == f"PC{k + 1}: {share:.1f} %"
            pixel_share = 100 * pca.explained_variance_[k] / pixel_total
            shares_differ |= f"{share:.1f}" != f"{pixel_share:.1f}"
    assert shares_differ
    assert "in the HOG space" in d.figure_._suptitle.get_text()
    # from a model file: the stored descriptor draws the same pictures
    path = tmp_path / "hog.npz"
    save_model(model, path, window=Window())
    f = LocalComponentsDisplay.from_estimator(path, cells=[1], n_components=2)
    np.testing.assert_array_equal(f.component_images_[0][1].get_array(),
                                  draw(model.pca_nets_[1].components_[1]))
    assert f.window_images_ is None  # no windows given


def test_a_descriptor_without_a_picture_is_stated_and_its_windows_shown(mixed):
    from sklearn.preprocessing import StandardScaler

    from vplnet.features import Raw, WindowDescriptor

    X, Y = mixed

    class Halves(WindowDescriptor):  # the means of the window's two halves
        def _n_features_out(self, n_features_in):
            return 2

        def _describe(self, X):
            h = X.shape[1] // 2
            return np.stack([X[:, :h].mean(axis=1), X[:, h:].mean(axis=1)], axis=1)

    for descriptor, why in (
            (StandardScaler(), "the model's feature vectors (4779 numbers each) live in the "
                               "output space of its descriptor StandardScaler, which has no "
                               "feature_image method to draw them"),
            (Halves(), "the model's feature vectors (2 numbers each) live in the output "
                       "space of its descriptor Halves, which cannot draw them (Halves has "
                       "no picture of its feature vectors")):
        model = HandCameraClassifier(n_vq=3, n_pca=1, n_llm=2, descriptor=descriptor,
                                     random_state=0).fit(X, Y)
        cells = model.features(X)[0]
        d = CodebookDisplay.from_estimator(model, X, Y)
        assert d.images_ == [] and len(d.window_images_) == 3
        for c in range(3):
            np.testing.assert_allclose(d.window_images_[c].get_array(),
                                       _cell_means(X, cells, 3)[c].reshape(SHAPE),
                                       rtol=1e-12)
            assert d.axes_[c].get_title().startswith(f"cell {c}: {np.sum(cells == c)} won")
        text = " ".join(d.figure_._suptitle.get_text().split())
        assert text.startswith(f"VQ reference vectors in the {type(descriptor).__name__} "
                               f"space (3 cells): not drawn, because {why}")
        assert text.endswith("; shown: the mean of the windows each cell wins")
        # nothing to draw without windows: the figure is the statement
        s = CodebookDisplay.from_estimator(model)
        assert s.images_ == [] and s.window_images_ is None
        (label,) = s.axes_[0].texts
        assert why in " ".join(label.get_text().split())
        lc = LocalComponentsDisplay.from_estimator(model, X)
        assert lc.mean_images_ == [] and lc.axes_.shape == (3, 1)
        assert "not drawn, because" in lc.figure_._suptitle.get_text()
        assert why in " ".join(LocalComponentsDisplay.from_estimator(model).axes_[0, 0]
                               .texts[0].get_text().split())
    # Raw is the windows: pictured as a model without a descriptor, no window means
    raw = HandCameraClassifier(n_vq=3, n_pca=2, n_llm=2, descriptor=Raw(),
                               random_state=0).fit(X, Y)
    d = CodebookDisplay.from_estimator(raw, X, Y)
    assert d.window_images_ is None and d.space is None
    np.testing.assert_array_equal(d.images_[2].get_array(),
                                  raw.reference_vectors_[2].reshape(SHAPE))
