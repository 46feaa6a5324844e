"""Draw the example pictures in this folder from real images.

The paper-like mixed domain of ``../shared/data/README.md``: 6 LSA16 handshapes as the
gestures and 5 COIL-100 objects as the objects in the grip, 20 images of each class (seed
0), every image letterboxed into the 81 x 59 window.  The paper's configuration (raw
windows, N_VQ = 12, N_PCA = 8, N_LLM = 20) draws ``codebook.png``, ``local_components.png``,
``codebook_use.png``, ``confusion.png`` and ``errors.png``; the recommended one (HOG
features, the default of the command line) draws ``codebook_hog.png`` and
``local_components_hog.png``: its reference vectors, cell means and principal components
are HOG vectors, drawn as orientation glyphs beside the mean of each cell's windows.  Run
from the repository root::

    python docs/figures/make_figures.py [DATA_DIR]   # default ../shared/data
"""

import io
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from PIL import Image  # noqa: E402

from vplnet import HandCameraClassifier, make_classifier  # noqa: E402
from vplnet.data import Window, load_image_set, mix_image_sets  # noqa: E402
from vplnet.evaluation import cross_validate_predict  # noqa: E402
from vplnet.plots import (  # noqa: E402
    CodebookDisplay,
    CodebookUseDisplay,
    ErrorExamplesDisplay,
    LocalComponentsDisplay,
    TaskConfusionDisplay,
)

OUT = Path(__file__).resolve().parent


def save(fig, name, dpi=80):
    """PNG with a 256-colour palette (small files)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    buf.seek(0)
    Image.open(buf).convert("RGB").quantize(256).save(OUT / name, optimize=True)
    print(f"wrote {OUT / name} ({(OUT / name).stat().st_size // 1024} KiB)")


def main(data_dir):
    data_dir = Path(data_dir)
    g = load_image_set(data_dir / "lsa16", columns={"gesture": "class_name", "group": "subject"})
    o = load_image_set(data_dir / "coil100_a", columns={"file": "file", "object": "object"})
    g = g.select(np.isin(g.targets[:, 0], ["five", "fist", "index", "L", "thumb", "V"]))
    o = o.select(np.isin(o.targets[:, 1], ["2", "7", "12", "17", "22"]))
    s = mix_image_sets([g, o], per_class=20, random_state=0)
    X, Y = s.windows(Window()), s.targets
    est = HandCameraClassifier(12, 8, 20, random_state=0)
    model = est.fit(X, Y)
    Y_cv = cross_validate_predict(est, X, Y, protocol="stratified", n_splits=5, random_state=0)
    save(CodebookDisplay.from_estimator(model, X, Y).figure_, "codebook.png")
    save(LocalComponentsDisplay.from_estimator(model, X, cells=[0, 1, 5, 8]).figure_,
         "local_components.png")
    save(CodebookUseDisplay.from_estimator(model, X, Y).figure_, "codebook_use.png")
    save(TaskConfusionDisplay.from_predictions(Y, Y_cv).figure_, "confusion.png", dpi=70)
    save(ErrorExamplesDisplay.from_predictions(X, Y, Y_cv, max_examples=16).figure_,
         "errors.png")
    hog = make_classifier("recommended", random_state=0).fit(X, Y)
    save(CodebookDisplay.from_estimator(hog, X, Y).figure_, "codebook_hog.png")
    save(LocalComponentsDisplay.from_estimator(hog, X, cells=[0, 2, 5, 7],
                                               n_components=6).figure_,
         "local_components_hog.png", dpi=72)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "../shared/data")
