"""The processing rectangle on the command line: ``--rect X,Y,W,H`` (pixels or fractions),
``--fit`` and ``--normalize`` for train, evaluate, sweep, report and predict; every bad value
with its message; the round trip train -> model file -> predict cutting the same windows as
the library's ``Window(rect=...)``; a set's ``window.json``; the report's picture of the
rectangle on the frames."""

import csv
import html
import io
import json
import re

import numpy as np
import pytest
from PIL import Image

from vplnet.cli import main
from vplnet.cli._types import rect
from vplnet.data import Window, make_hand_camera_set, read_grey_image
from vplnet.io import load_model, model_info
from vplnet.report import build_report

# the scene sits at x 20..101, y 10..69 of a 140 x 90 frame
FRAME_W, FRAME_H, LEFT, TOP = 140, 90, 20, 10
SCENE = (LEFT, TOP, 81, 59)
SMALL = ["--preset", "paper", "--n-vq", "3", "--n-pca", "4", "--n-llm", "2"]


@pytest.fixture(scope="module")
def framed_set(tmp_path_factory):
    """36 gestures and 30 grasps of the synthetic scene, each pasted into a larger frame
    of noise (140 x 90 PNG files) at SCENE, plus labels.csv; the folder."""
    root = tmp_path_factory.mktemp("framed")
    data = make_hand_camera_set(36, 30, random_state=0)
    rng = np.random.default_rng(0)
    (root / "img").mkdir()
    with open(root / "labels.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["file", "gesture", "object", "stability"])
        for i, (image, row) in enumerate(zip(data.images, data.targets)):
            frame = rng.integers(0, 256, size=(FRAME_H, FRAME_W)).astype(np.uint8)
            frame[TOP:TOP + 59, LEFT:LEFT + 81] = np.round(image * 255).astype(np.uint8)
            name = f"img/{i:03d}.png"
            Image.fromarray(frame, mode="L").save(root / name)
            w.writerow([name, *row])
    return root


@pytest.fixture(scope="module")
def rect_model(framed_set, tmp_path_factory):
    path = tmp_path_factory.mktemp("model") / "m.npz"
    assert main(["train", str(framed_set), "--out", str(path), "--rect", "20,10,81,59",
                 *SMALL]) == 0
    return path


def _err(capsys):
    captured = capsys.readouterr()
    assert "Traceback" not in captured.out + captured.err
    return captured.err.strip()


# -- the rule of --rect ---------------------------------------------------------------------

def test_rect_reads_pixels_and_fractions_as_window_takes_them():
    assert rect("20,10,81,59") == (20, 10, 81, 59)
    assert all(isinstance(v, int) for v in rect(" 20, 10 ,81,59"))
    assert rect("0.125,0.1,0.75,0.8") == (0.125, 0.1, 0.75, 0.8)
    assert rect("0.,0.,1.,1.") == (0.0, 0.0, 1.0, 1.0)
    assert Window(rect=rect("0.0,0.0,1.0,1.0")).rect == (0.0, 0.0, 1.0, 1.0)  # whole frame
    assert Window(rect=rect("0,0,1,1")).rect == (0, 0, 1, 1)  # one pixel
    for text in ("20,10,81,59", "0.125,0.1,0.75,0.8", "0.5,0.5,0.5,0.5"):
        assert Window(rect=rect(text)).rect == rect(text)


FORM = ("X,Y,W,H: four whole pixels (e.g. 80,40,480,400) or four fractions of the frame, "
        "each written with a dot (e.g. 0.125,0.1,0.75,0.8)")


@pytest.mark.parametrize("value, message", [
    ("1,2,3", f"'1,2,3' is not {FORM}"),
    ("1,2,3,4,5", f"'1,2,3,4,5' is not {FORM}"),
    ("1,,3,4", f"'1,,3,4' is not {FORM}"),
    ("0,0.1,0.8,0.8", "'0,0.1,0.8,0.8' mixes pixels and fractions; write all four values "
                      "with a dot for fractions of the frame (e.g. 0.0,0.1,0.8,0.9) or all "
                      "four as whole pixels (e.g. 0,48,512,384)"),
    ("1.5,0.0,0.5,0.5", "'1.5,0.0,0.5,0.5': '1.5' is not a fraction in [0, 1]; fractions of "
                        "the frame are in [0, 1] (whole pixels are written without a dot)"),
    ("nan.,0.0,0.5,0.5", "'nan.,0.0,0.5,0.5': 'nan.' is not a fraction in [0, 1]"),
    ("0.5,0.5,0.6,0.1", "'0.5,0.5,0.6,0.1' reaches outside the frame (x + w = 1.1, y + h = "
                        "0.6); fractions need x + w <= 1 and y + h <= 1"),
    ("0.1,0.1,0.0,0.5", "'0.1,0.1,0.0,0.5': the width and height should be > 0"),
    ("a,b,c,d", f"'a,b,c,d': 'a' is not a whole number of pixels; expected {FORM}"),
    ("1e2,0,5,5", "'1e2,0,5,5': '1e2' is not a whole number of pixels"),
    ("=-1,0,5,5", "'-1,0,5,5': x and y should be >= 0 (pixels from the frame's left and top "
                  "edges)"),
    ("0,0,0,5", "'0,0,0,5': the width and height should be at least 1 pixel"),
])
@pytest.mark.parametrize("command", ["train", "evaluate", "predict", "report", "sweep"])
def test_every_bad_rect_is_bad_usage_naming_the_flag(framed_set, tmp_path, capsys, command,
                                                     value, message):
    flag = f"--rect{value}" if value.startswith("=") else None
    argv = {"train": ["train", str(framed_set), "--out", str(tmp_path / "m.npz")],
            "evaluate": ["evaluate", str(framed_set)],
            "predict": ["predict", str(tmp_path / "m.npz"), str(framed_set)],
            "report": ["report", str(framed_set), "--out", str(tmp_path / "r.html")],
            "sweep": ["sweep", str(framed_set), "--out", str(tmp_path / "s.csv")]}[command]
    assert main([*argv, *([flag] if flag else ["--rect", value])]) == 2
    err = _err(capsys)
    assert f"vplnet {command}: error: argument --rect: {message}" in err
    assert not (tmp_path / "m.npz").exists()


@pytest.mark.parametrize("flag, value, choices", [
    ("--fit", "crop", "'letterbox', 'stretch'"),
    ("--normalize", "l2", "'zscore', 'minmax', 'none'"),
])
def test_fit_and_normalize_name_their_choices(framed_set, tmp_path, capsys, flag, value,
                                              choices):
    assert main(["train", str(framed_set), "--out", str(tmp_path / "m.npz"), flag,
                 value]) == 2
    assert f"argument {flag}: invalid choice: '{value}' (choose from {choices})" \
        in _err(capsys)


def test_a_pixel_rect_outside_the_images_names_the_file_and_the_flag(framed_set, tmp_path,
                                                                    capsys):
    assert main(["train", str(framed_set), "--out", str(tmp_path / "m.npz"), "--rect",
                 "100,10,81,59"]) == 1
    err = _err(capsys)
    assert "img/000.png" in err
    assert "--rect (100, 10, 81, 59) (pixels) reaches outside the image of 140 x 90 pixels" \
        in err and "Window rect=" not in err


def test_the_synthetic_set_takes_no_window_options(tmp_path, capsys):
    assert main(["report", "--synthetic", "--quick", "--out", str(tmp_path / "r.html"),
                 "--rect", "0,0,40,30"]) == 2
    assert _err(capsys) == ("vplnet report: error: --rect, --fit and --normalize apply to a "
                            "DATASET's images, not to the synthetic set (its windows are "
                            "made as they are)")
    assert main(["sweep", "--out", str(tmp_path / "s.csv"), "--fit", "stretch"]) == 2
    assert "--rect, --fit and --normalize apply to a DATASET's images" in _err(capsys)


# -- train -> model file -> predict ---------------------------------------------------------

def test_train_stores_the_rect_and_predict_cuts_the_same_windows(framed_set, rect_model,
                                                                 tmp_path, capsys):
    want = Window(rect=SCENE)
    assert Window.from_dict(model_info(rect_model)["window"]) == want
    files = sorted((framed_set / "img").iterdir())
    assert main(["predict", str(rect_model), str(framed_set / "img"), "--csv",
                 str(tmp_path / "p.csv")]) == 0
    capsys.readouterr()
    with open(tmp_path / "p.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    # the library's own Window(rect=...) on the same files, through the same model
    X = want.apply_many(read_grey_image(f) for f in files)
    r = load_model(rect_model).recognise(X)
    assert [row["label"] for row in rows] == [str(v) for v in r.label]
    np.testing.assert_allclose([float(row["margin"]) for row in rows], r.margin, rtol=1e-5)
    # and the windows are the scene itself: the crop is exactly SCENE's pixels
    exact = Window(rect=SCENE, size=(81, 59)).apply(read_grey_image(files[0]))
    np.testing.assert_array_equal(
        exact, np.asarray(read_grey_image(files[0]), dtype=np.float32)[TOP:TOP + 59,
                                                                       LEFT:LEFT + 81] / 255)


def test_predict_with_the_model_s_own_window_passes_and_another_is_refused(
        framed_set, rect_model, capsys):
    image = str(framed_set / "img" / "000.png")
    assert main(["predict", str(rect_model), image, "--rect", "20,10,81,59", "--fit",
                 "letterbox", "--normalize", "none"]) == 0
    capsys.readouterr()
    assert main(["predict", str(rect_model), image, "--rect", "0,0,81,59"]) == 2
    assert _err(capsys) == (
        f"vplnet predict: error: --rect 0,0,81,59: the model {rect_model} was trained on "
        "windows of 81 x 59 from rect (20, 10, 81, 59) (pixels), letterbox; predict cuts "
        "frames as the model was trained (leave these options out, or train a model with "
        "them)")
    assert main(["predict", str(rect_model), image, "--fit", "stretch", "--normalize",
                 "zscore"]) == 2
    assert _err(capsys).startswith("vplnet predict: error: --fit stretch --normalize zscore: "
                                   f"the model {rect_model} was trained on windows of ")


def test_predict_names_an_image_the_model_s_rect_does_not_fit(rect_model, tmp_path, capsys):
    small = tmp_path / "small.png"
    Image.fromarray(np.zeros((40, 60), dtype=np.uint8), mode="L").save(small)
    assert main(["predict", str(rect_model), str(small)]) == 1
    assert _err(capsys) == (
        f"vplnet predict: error: {small}: the model's window does not fit this image: "
        "rect=(20, 10, 81, 59) (pixels) reaches outside the image of 60 x 40 pixels (width "
        "x height).")


def test_fractions_round_trip_through_the_model_file(framed_set, tmp_path, capsys):
    model = tmp_path / "f.npz"
    assert main(["train", str(framed_set), "--out", str(model), "--rect",
                 "0.1,0.1,0.8,0.8", "--fit", "stretch", "--normalize", "zscore",
                 *SMALL]) == 0
    assert "(cut as 81 x 59 from rect (0.1, 0.1, 0.8, 0.8) (fractions of the frame), " \
           "stretch, normalize zscore)" in capsys.readouterr().out
    assert Window.from_dict(model_info(model)["window"]) == \
        Window(rect=(0.1, 0.1, 0.8, 0.8), fit="stretch", normalize="zscore")
    assert main(["predict", str(model), str(framed_set / "img" / "001.png"), "--rect",
                 "0.1,0.1,0.8,0.8"]) == 0


def test_train_without_the_options_is_unchanged(framed_set, tmp_path, capsys):
    model = tmp_path / "d.npz"
    assert main(["train", str(framed_set), "--out", str(model), *SMALL]) == 0
    assert "cut as" not in capsys.readouterr().out
    assert Window.from_dict(model_info(model)["window"]) == Window()


# -- a set's window.json --------------------------------------------------------------------

def test_a_set_s_window_json_is_used_and_the_flags_override_it(framed_set, tmp_path,
                                                               capsys):
    (tmp_path / "set").mkdir()
    for name in ("labels.csv",):
        (tmp_path / "set" / name).write_text((framed_set / name).read_text())
    (tmp_path / "set" / "img").symlink_to(framed_set / "img", target_is_directory=True)
    (tmp_path / "set" / "window.json").write_text(json.dumps(Window(rect=SCENE).to_dict()))
    assert main(["evaluate", str(tmp_path / "set"), "--protocol", "stratified",
                 "--n-splits", "2", "--n-jobs", "1", *SMALL]) == 0
    assert "window: 81 x 59 from rect (20, 10, 81, 59) (pixels), letterbox" \
        in capsys.readouterr().out
    assert main(["train", str(tmp_path / "set"), "--out", str(tmp_path / "m.npz"),
                 "--normalize", "minmax", *SMALL]) == 0
    assert Window.from_dict(model_info(tmp_path / "m.npz")["window"]) == \
        Window(rect=SCENE, normalize="minmax")


@pytest.mark.parametrize("content, message", [
    ("{", "not a window file (Expecting property name enclosed in double quotes"),
    ('{"rect": [1, 2]}', "not a window file (Window rect=(1, 2) is not (x, y, w, h)"),
    ('{"colour": 1}', "not a window file (Window.from_dict: unknown field(s) ['colour']"),
    ("[1, 2]", "not a window file (Window.from_dict needs a dict; got list."),
])
def test_a_bad_window_json_is_a_failed_run_naming_the_file(framed_set, tmp_path, capsys,
                                                           content, message):
    (tmp_path / "set").mkdir()
    (tmp_path / "set" / "labels.csv").write_text((framed_set / "labels.csv").read_text())
    (tmp_path / "set" / "window.json").write_text(content)
    assert main(["train", str(tmp_path / "set"), "--out", str(tmp_path / "m.npz")]) == 1
    err = _err(capsys)
    assert err.startswith(f"vplnet train: error: {tmp_path / 'set' / 'window.json'}: ")
    assert message in err


# -- sweep and report -----------------------------------------------------------------------

def test_sweep_cuts_with_the_rect_and_takes_it_from_a_config(framed_set, tmp_path, capsys):
    config = tmp_path / "c.toml"
    config.write_text('rect = "20,10,81,59"\nfit = "stretch"\n')
    assert main(["sweep", str(framed_set), "--out", str(tmp_path / "s.csv"), "--n-vq", "2",
                 "--n-pca", "3", "--n-llm", "2", "--no-baselines", "--protocol",
                 "stratified", "--n-splits", "2", "--n-jobs", "1", "--preset", "paper",
                 "--config", str(config)]) == 0
    assert "vplnet sweep: window: 81 x 59 from rect (20, 10, 81, 59) (pixels), stretch" \
        in capsys.readouterr().err
    config.write_text('rect = "1,2"\n')
    assert main(["sweep", str(framed_set), "--out", str(tmp_path / "t.csv"), "--config",
                 str(config)]) == 2
    assert f"--config {config}: argument --rect: '1,2' is not X,Y,W,H" in _err(capsys)


def _captions(text):
    return {html.unescape(t): html.unescape(c) for t, c in re.findall(
        r"<figcaption><b>(.*?)\.</b> (.*?)</figcaption>", text)}


def test_report_draws_the_rectangle_on_six_frames(framed_set, tmp_path, capsys):
    out = tmp_path / "report.html"
    assert main(["report", str(framed_set), "--out", str(out), "--rect", "20,10,81,59",
                 "--protocol", "stratified", "--n-splits", "2", "--n-jobs", "1",
                 "--no-baselines", *SMALL]) == 0
    assert f"wrote {out} (html, 6 pictures" in capsys.readouterr().out
    text = out.read_text()
    captions = _captions(text)
    caption = captions["The processing rectangle"]
    assert caption.startswith("6 source frames of the set, evenly spaced, with the "
                              "processing rectangle outlined in red (the rectangle x, y, w, "
                              "h = 20, 10, 81, 59 pixels); under each, the 81 x 59 window")
    assert "Window: 81 x 59 pixels cut from the rectangle x, y, w, h = 20, 10, 81, 59 " \
           "pixels, letterbox." in html.unescape(text)
    # the first picture of the report, in its first section
    assert text.index("The processing rectangle") < text.index("Recognition rates")
    md = tmp_path / "md"
    assert main(["report", str(framed_set), "--out", str(md), "--format", "md",
                 "--rect", "0.1,0.1,0.8,0.8", "--protocol", "stratified", "--n-splits", "2",
                 "--n-jobs", "1", "--no-baselines", *SMALL]) == 0
    capsys.readouterr()
    assert (md / "frames.png").is_file()
    assert "![The processing rectangle](frames.png)" in (md / "report.md").read_text()


def test_report_without_the_options_has_no_frames_picture(framed_set, tmp_path, capsys):
    out = tmp_path / "report.html"
    assert main(["report", str(framed_set), "--out", str(out), "--protocol", "stratified",
                 "--n-splits", "2", "--n-jobs", "1", "--no-baselines", *SMALL]) == 0
    assert f"wrote {out} (html, 5 pictures" in capsys.readouterr().out
    assert "The processing rectangle" not in out.read_text()


@pytest.mark.filterwarnings("ignore:stratified fold")
def test_the_frames_picture_outlines_the_box_the_window_cuts(framed_set):
    image = read_grey_image(framed_set / "img" / "000.png")
    for r in (SCENE, (0.1, 0.2, 0.5, 0.6)):
        window = Window(rect=r)
        x0, y0, x1, y1 = window.crop_box(*image.shape)
        same = Window(rect=r, size=(x1 - x0, y1 - y0), fit="stretch").apply(image)
        np.testing.assert_array_equal(same, image[y0:y1, x0:x1].astype(np.float32) / 255)
    data = make_hand_camera_set(12, 12, random_state=0)
    frames = [(image, Window(rect=SCENE).crop_box(*image.shape))] * 3
    report = build_report(data.X, data.targets, protocol="stratified", n_splits=2,
                          baselines=False, frames=frames, window=Window(rect=SCENE),
                          frame_titles=["a", "b", "c"])
    (fig,) = [f for f in report.figures if f.name == "frames.png"]
    with Image.open(io.BytesIO(fig.png)) as im:
        assert im.format == "PNG" and im.size[0] > im.size[1]
    assert report.meta["window"] == Window(rect=SCENE).to_dict()


@pytest.mark.parametrize("kwargs, message", [
    ({"frames": [(np.zeros((4, 4)), (0, 0, 2, 2))]},
     "frames were given without window=; expected the Window that cut them"),
    ({"frames": [(np.zeros((4, 4)), (0, 0, 5, 2))], "window": Window()},
     "frames[0]: box (0, 0, 5, 2) is not inside the 4 x 4 frame"),
    ({"frames": [(np.zeros((4, 4)), (0, 0, 2, 2))] * 7, "window": Window()},
     "frames holds 7 frames; expected at most 6"),
    ({"frames": [np.zeros((4, 4))], "window": Window()},
     "frames[0] is not (image, (x0, y0, x1, y1))"),
    ({"frames": [(np.zeros((4, 4)), (0, 0, 2, 2))], "window": Window(),
      "frame_titles": ["a", "b"]},
     "frame_titles has 2 titles for 1 frames; expected one per frame"),
])
def test_build_report_refuses_bad_frames(kwargs, message):
    data = make_hand_camera_set(6, 6, random_state=0)
    with pytest.raises(ValueError, match=re.escape(message)):
        build_report(data.X, data.targets, protocol="stratified", n_splits=2, **kwargs)
