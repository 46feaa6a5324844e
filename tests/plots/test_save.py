"""``Display.save(path)``: every Display writes its figure as PNG, SVG or PDF by the path's
suffix, atomically (an old file survives a failed save, no temporary file is left), and
refuses another suffix or a Display that has not been plotted."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from vplnet.data import make_hand_camera_set  # noqa: E402
from vplnet.plots import (  # noqa: E402
    CodebookDisplay,
    CodebookUseDisplay,
    ErrorExamplesDisplay,
    LocalComponentsDisplay,
    SweepDisplay,
    TaskConfusionDisplay,
)

MAGIC = {".png": b"\x89PNG\r\n\x1a\n", ".pdf": b"%PDF", ".svg": b"<?xml"}


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _sweep():
    curves = {"N_PCA=4": ([1, 2, 3], [0.7, 0.75, 0.8]), "N_PCA=8": ([1, 2, 3], [0.72, 0.85, 0.83])}
    return SweepDisplay(curves, {"raw-pixel 1-NN": 0.78}, title="test").plot()


def test_every_display_has_save():
    for cls in (CodebookDisplay, CodebookUseDisplay, ErrorExamplesDisplay,
                LocalComponentsDisplay, SweepDisplay, TaskConfusionDisplay):
        assert callable(getattr(cls, "save", None)), cls.__name__


@pytest.mark.parametrize("suffix", [".png", ".svg", ".pdf", ".PNG"])
def test_the_suffix_gives_the_file_type(tmp_path, suffix):
    disp = _sweep()
    path = tmp_path / f"fig{suffix}"
    assert disp.save(path) == path
    assert path.read_bytes().startswith(MAGIC[suffix.lower()])
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]  # no temporary left
    assert plt.fignum_exists(disp.figure_.number)  # open unless close=True


def test_dpi_and_tight_reach_the_png(tmp_path):
    from PIL import Image

    disp = _sweep()
    disp.save(tmp_path / "a.png", dpi=50)
    disp.save(tmp_path / "b.png", dpi=100)
    disp.save(tmp_path / "c.png", dpi=100, tight=True)
    with Image.open(tmp_path / "a.png") as a, Image.open(tmp_path / "b.png") as b, \
            Image.open(tmp_path / "c.png") as c:
        assert b.size == (2 * a.size[0], 2 * a.size[1])
        assert c.size != b.size  # cropped to what is drawn


def test_close_closes_the_figure(tmp_path):
    disp = _sweep()
    disp.save(tmp_path / "f.svg", close=True)
    assert not plt.fignum_exists(disp.figure_.number)


def test_a_predictions_display_saves_too(tmp_path):
    Y = make_hand_camera_set(12, 10, random_state=0).targets
    disp = TaskConfusionDisplay.from_predictions(Y, Y)
    disp.save(tmp_path / "confusion.pdf")
    assert (tmp_path / "confusion.pdf").read_bytes().startswith(MAGIC[".pdf"])


@pytest.mark.parametrize("name", ["fig.jpg", "fig", "fig.png.txt"])
def test_another_suffix_is_refused_naming_the_path(tmp_path, name):
    path = tmp_path / name
    with pytest.raises(ValueError, match=r"expected a file name ending in \.png, \.svg, \.pdf") \
            as exc:
        _sweep().save(path)
    assert str(path) in str(exc.value)
    assert list(tmp_path.iterdir()) == []


def test_a_display_not_plotted_is_refused(tmp_path):
    disp = SweepDisplay({"N_PCA=4": (np.array([1, 2]), np.array([0.5, 0.6]))})
    with pytest.raises(ValueError, match=r"SweepDisplay has no figure to save; call plot"):
        disp.save(tmp_path / "f.png")
    assert list(tmp_path.iterdir()) == []


def test_a_failed_save_leaves_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / "f.png"
    path.write_bytes(b"old")
    disp = _sweep()

    def broken(*args, **kwargs):
        raise RuntimeError("renderer failed")

    monkeypatch.setattr(disp.figure_, "savefig", broken)
    with pytest.raises(RuntimeError, match="renderer failed"):
        disp.save(path)
    assert path.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["f.png"]


def test_a_missing_folder_is_an_os_error(tmp_path):
    with pytest.raises(OSError):
        _sweep().save(tmp_path / "missing" / "f.png")
