"""``vplnet train`` / ``evaluate`` / ``predict`` on a small real image set written as PNG
files: a model file that loads and recognises, the paper's figures, per-image lines and a
CSV; bad paths and options are exit 1 or 2 with one line, never a traceback."""

import csv
import re

import numpy as np
import pytest
from PIL import Image

from vplnet.cli import main
from vplnet.data import Window, load_image_set, make_hand_camera_set
from vplnet.evaluation import PROTOCOLS, task_report
from vplnet.io import load_model, model_info


@pytest.fixture(scope="module")
def image_set(tmp_path_factory):
    """66 PNG files (36 gestures, 30 grasps) plus labels.csv; the folder."""
    root = tmp_path_factory.mktemp("set")
    data = make_hand_camera_set(36, 30, random_state=0)
    (root / "img").mkdir()
    with open(root / "labels.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["file", "gesture", "object", "stability"])
        for i, (image, row) in enumerate(zip(data.images, data.targets)):
            name = f"img/{i:03d}.png"
            Image.fromarray(np.round(image * 255).astype(np.uint8), mode="L").save(root / name)
            w.writerow([name, *row])
    return root


@pytest.fixture(scope="module")
def model_path(image_set, tmp_path_factory):
    path = tmp_path_factory.mktemp("model") / "m.npz"
    assert main(["train", str(image_set), "--out", str(path), "--n-vq", "6"]) == 0
    return path


def _no_traceback(captured):
    assert "Traceback" not in captured.out + captured.err


def test_train_writes_a_model_that_recognises_its_training_windows(image_set, tmp_path,
                                                                   capsys):
    path = tmp_path / "m.npz"
    assert main(["train", str(image_set), "--out", str(path), "--n-vq", "6"]) == 0
    out = capsys.readouterr().out
    assert "66 windows" in out and "36 gestures (6 classes)" in out
    assert "30 objects (5 classes, 3 stability classes)" in out
    assert re.search(r"\d+ cells; training took \d+\.\d\d s, [\d,]+ windows/s; model written",
                     out) and str(path) in out
    model = load_model(path)
    info = model_info(path)
    assert info["params"]["n_vq"] == 6 and info["data_checksum"]
    window = Window.from_dict(info["window"])
    assert window == Window()
    s = load_image_set(image_set)
    r = task_report(s.targets, model.predict(s.windows(window)))
    assert r.scene >= 0.95  # measured 1.0 (seed 0); the training windows themselves


def test_train_options_reach_the_model(image_set, tmp_path, capsys):
    path = tmp_path / "p.npz"
    assert main(["train", str(image_set), "--out", str(path), "--n-vq", "3", "--n-pca", "4",
                 "--n-llm", "5", "--solvers", "paper", "--seed", "7"]) == 0
    params = model_info(path)["params"]
    assert (params["n_vq"], params["n_pca"], params["n_llm"]) == (3, 4, 5)
    assert params["pca_solver"] == "gha" and params["llm_solver"] == "online"
    assert params["random_state"] == 7


def test_train_with_named_columns(image_set, tmp_path, capsys):
    # the same images under another folder, listed by a CSV with other column names
    (tmp_path / "pics").symlink_to(image_set / "img", target_is_directory=True)
    with open(image_set / "labels.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    rows = [["path", "class_name", "object", "stability"]] + [
        [r[0].replace("img/", "pics/"), *r[1:]] for r in rows[1:]]
    with open(tmp_path / "labels.csv", "w", newline="") as fh:
        csv.writer(fh).writerows(rows)
    assert main(["train", str(tmp_path), "--out", str(tmp_path / "c.npz"), "--n-vq", "3",
                 "--columns", "file=path,gesture=class_name"]) == 0
    assert "36 gestures (6 classes)" in capsys.readouterr().out


def test_evaluate_stratified_prints_both_figures_and_the_error_split(image_set, capsys):
    assert main(["evaluate", str(image_set), "--protocol", "stratified", "--n-splits", "3",
                 "--n-vq", "6", "--n-jobs", "1"]) == 0
    out = capsys.readouterr().out
    scene = re.search(r"gesture\+object: (\d+\.\d) % \(paper: 91 %\)", out)
    stab = re.search(r"stability: (\d+\.\d) % on \d+ recognised object windows "
                     r"\(paper: 84 %\)", out)
    assert scene and stab
    assert 50.0 <= float(scene.group(1)) <= 100.0
    assert re.search(r"errors: \d+ of 66 windows: \d+ gestures? \(\d+ taken for an object\), "
                     r"\d+ objects? \(\d+ taken for a gesture\)", out)
    assert "stratified, 3 folds" in out


def test_predict_prints_one_line_per_image_and_writes_a_csv(image_set, model_path, tmp_path,
                                                           capsys):
    out_csv = tmp_path / "pred.csv"
    assert main(["predict", str(model_path), str(image_set / "img"), "--csv",
                 str(out_csv)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 66
    assert all(re.search(r"\.png: (gesture|object) \S+.* \(margin -?\d+\.\d{3}\)$", line)
               for line in lines)
    with open(out_csv, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 66 and set(rows[0]) == {"file", "kind", "label", "stability",
                                                "margin"}
    assert not list(tmp_path.glob(".pred.csv.*"))  # no temporary file left
    # the CLI's windows are the library's: the same decisions as the model on the set
    s = load_image_set(image_set)
    table = load_model(model_path).predict(s.windows(Window()))
    for row, want in zip(rows, table):
        assert row["label"] == (want[0] or want[1]) and row["stability"] == want[2]
        assert float(row["margin"]) >= 0.0


def test_predict_one_file(image_set, model_path, capsys):
    assert main(["predict", str(model_path), str(image_set / "img" / "040.png")]) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 1 and out[0].startswith(str(image_set / "img" / "040.png") + ": ")


def test_evaluate_protocol_choices_match_the_library():
    from vplnet.cli import _common

    assert _common.PROTOCOLS == PROTOCOLS


@pytest.mark.parametrize(
    "argv, code, message",
    [
        (["train", "{missing}", "--out", "{tmp}/m.npz"], 2, "DATASET {missing} does not exist"),
        (["train", "{set}"], 2, "the following arguments are required: --out"),
        (["train", "{set}", "--out", "{tmp}/m.npz", "--columns", "gesture"], 2,
         "argument --columns: 'gesture' is not OURS=CSV_COLUMN"),
        (["train", "{set}", "--out", "{tmp}/m.npz", "--columns", "colour=c"], 2,
         "argument --columns: 'colour' is not one of"),
        (["train", "{set}", "--out", "{tmp}/m.npz", "--columns", "gesture=nope"], 1,
         "no column(s) ['nope']"),
        (["train", "{set}", "--out", "{tmp}/m.npz", "--n-vq", "0"], 2,
         "argument --n-vq: 0 should be a positive integer"),
        (["train", "{set}", "--out", "{tmp}/no/such/m.npz"], 2, "cannot write there"),
        (["train", "{set}", "--out", "{tmp}/m.npz", "--stream", "--quiet", "--n-vq", "100"], 1,
         "cannot fit {set}: its 66 windows are fewer than n_vq=100"),
        (["evaluate", "{set}", "--protocol", "kfold"], 2,
         "argument --protocol: invalid choice: 'kfold'"),
        (["evaluate", "{set}", "--protocol", "group"], 2, "has no group column"),
        (["evaluate", "{missing}"], 2, "DATASET {missing} does not exist"),
        (["predict", "{tmp}/none.npz", "{set}/img"], 2, "MODEL {tmp}/none.npz does not exist"),
        (["predict", "{set}/labels.csv", "{set}/img"], 1, "{set}/labels.csv"),
        (["predict", "{model}", "{missing}"], 2, "IMAGE_OR_FOLDER {missing} does not exist"),
        (["predict", "{model}", "{set}/labels.csv"], 1,
         "{set}/labels.csv: not an image Pillow can read"),
        (["predict", "{model}", "{tmp}"], 1, "holds no image files"),
        (["predict", "{model}", "{set}/img", "--csv", "{tmp}/no/out.csv"], 2,
         "--csv {tmp}/no/out.csv: the folder"),
    ],
)
def test_bad_paths_and_options_are_one_line_without_traceback(
        image_set, model_path, tmp_path, capsys, monkeypatch, argv, code, message):
    monkeypatch.delenv("VPLNET_TRACEBACK", raising=False)
    subs = {"set": str(image_set), "tmp": str(tmp_path), "model": str(model_path),
            "missing": str(tmp_path / "missing")}
    argv = [a.format(**subs) for a in argv]
    assert main(argv) == code
    captured = capsys.readouterr()
    assert message.format(**subs) in captured.err
    assert f"vplnet {argv[0]}: error: " in captured.err
    if code == 1:
        assert len(captured.err.strip().splitlines()) == 1
    _no_traceback(captured)


def test_a_mislabelled_set_is_exit_1_naming_the_line(tmp_path, capsys):
    Image.fromarray(np.zeros((59, 81), np.uint8)).save(tmp_path / "a.png")
    (tmp_path / "labels.csv").write_text("file,gesture,object,stability\na.png,left,cube,\n")
    assert main(["train", str(tmp_path), "--out", str(tmp_path / "m.npz")]) == 1
    captured = capsys.readouterr()
    assert "labels.csv line 2" in captured.err
    _no_traceback(captured)


def test_train_stream_equals_partial_fit_and_keeps_the_checksum(image_set, model_path,
                                                                 tmp_path, capsys):
    from vplnet import make_classifier

    path = tmp_path / "streamed.npz"
    assert main(["train", str(image_set), "--out", str(path), "--n-vq", "6", "--stream",
                 "--batch-size", "16", "--buffer", "40"]) == 0
    captured = capsys.readouterr()
    assert re.search(r"training took \d+\.\d\d s, [\d,]+ windows/s \(streamed in batches of "
                     r"16, warm start 40\)", captured.out)
    # a progress bar over the windows (tqdm) on stderr, with the rate (which tqdm pads:
    # "[00:07<00:00,  8.44 windows/s]" below 10 a second, as on a cold numba cache)
    assert re.search(r"vplnet train: 100%\|.*\| 66/66 windows \[.*,\s+\d+\.\d\d windows/s\]",
                     captured.err)
    assert "Traceback" not in captured.err
    info = model_info(path)
    # the checksum of the streamed blocks is that of the whole set
    assert info["data_checksum"] == model_info(model_path)["data_checksum"]
    s = load_image_set(image_set)
    ref = make_classifier("recommended", n_vq=6, partial_fit_buffer=40, random_state=0)
    classes = {t: sorted(set(s.targets[:, k]) - {""})
               for k, t in enumerate(("gesture", "object", "stability"))}
    for Xb, Yb in s.iter_batches(Window(), batch_size=16):
        ref.partial_fit(Xb, Yb, classes=classes)
    X = s.windows(Window())
    np.testing.assert_array_equal(load_model(path).channel_outputs(X), ref.channel_outputs(X))
    # a warm start holding the whole set is the plain fit
    whole = tmp_path / "whole.npz"
    assert main(["train", str(image_set), "--out", str(whole), "--n-vq", "6", "--stream",
                 "--batch-size", "16"]) == 0
    np.testing.assert_array_equal(load_model(whole).channel_outputs(X),
                                  load_model(model_path).channel_outputs(X))


def test_train_stream_quiet_has_no_progress_bar(image_set, tmp_path, capsys):
    path = tmp_path / "quiet.npz"
    assert main(["train", str(image_set), "--out", str(path), "--n-vq", "6", "--stream",
                 "--batch-size", "16", "--buffer", "40", "--quiet"]) == 0
    captured = capsys.readouterr()
    assert captured.err == _warning(image_set)  # no bar: only the background warning
    assert "windows/s (streamed in batches of 16" in captured.out and path.exists()


def _warning(image_set):
    return (f"vplnet train: warning: {image_set} has no background class gesture:none (the "
            "empty table or scene, nothing shown): a model without it takes an empty view "
            "for one of its classes, and the robot may move while nothing is shown; collect "
            f"one with 'vplnet collect --source ... --out {image_set} --classes "
            "gesture:none,...' while nothing is shown (collect offers it unless "
            "--no-background)\n")


def test_train_warns_about_a_set_without_the_background_class(image_set, tmp_path, capsys):
    """One line on stderr (issue 21): a set without gesture:none; none with it, which
    trains as a class like any other."""
    assert main(["train", str(image_set), "--out", str(tmp_path / "a.npz"), "--n-vq",
                 "6"]) == 0
    assert capsys.readouterr().err == _warning(image_set)
    # the same set with its 'left' rows relabelled 'none': no warning, a class like any other
    other = tmp_path / "with-none"
    other.mkdir()
    (other / "img").symlink_to(image_set / "img")
    text = (image_set / "labels.csv").read_text()
    (other / "labels.csv").write_text(text.replace(",left,", ",none,"))
    assert ",none," in (other / "labels.csv").read_text()
    assert main(["train", str(other), "--out", str(tmp_path / "b.npz"), "--n-vq", "6"]) == 0
    captured = capsys.readouterr()
    assert captured.err == "" and "36 gestures (6 classes)" in captured.out
    assert "none" in load_model(tmp_path / "b.npz").gesture_classes_


def test_train_verbose_sets_the_classifiers_verbose(image_set, tmp_path, capsys,
                                                   monkeypatch):
    from vplnet import HandCameraClassifier

    if "verbose" not in HandCameraClassifier().get_params():
        pytest.skip("HandCameraClassifier has no verbose parameter yet (issue 13, item 4: "
                    "the API part)")
    seen, fit = [], HandCameraClassifier.fit

    def spy(self, X, y):
        seen.append(self.verbose)
        return fit(self, X, y)

    monkeypatch.setattr(HandCameraClassifier, "fit", spy)
    for flag in ("-v", "--verbose", None):
        argv = ["train", str(image_set), "--out", str(tmp_path / "v.npz"), "--n-vq", "6"]
        assert main(argv + ([flag] if flag else [])) == 0
    assert seen[:2] == [1, 1] and not seen[2]
    _no_traceback(capsys.readouterr())
    # with --stream the classifier's lines (stdout) come whole, beside the bar (stderr)
    assert main(["train", str(image_set), "--out", str(tmp_path / "s.npz"), "--n-vq", "6",
                 "--stream", "--batch-size", "16", "--buffer", "40", "-v"]) == 0
    captured = capsys.readouterr()
    assert captured.out.endswith("\n") and captured.out.splitlines()[-1].startswith("trained ")
    assert "66/66 windows" in captured.err
    _no_traceback(captured)


def test_evaluate_view_protocol_on_coil100_angles(coil_six, capsys):
    from vplnet import make_classifier
    from vplnet.evaluation import cross_validate_predict, task_report

    # COIL-100 objects 2..7 at their 72 angles (tests/conftest.py), compared with the library
    argv = ["evaluate", str(coil_six), "--columns", "object=object,pose=angle_deg",
            "--protocol", "view", "--every", "6", "--n-vq", "4", "--n-pca", "4",
            "--n-llm", "4"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    s = load_image_set(coil_six, columns={"object": "object", "pose": "angle_deg"})
    Y_pred, test = cross_validate_predict(
        make_classifier("recommended", n_vq=4, n_pca=4, n_llm=4, random_state=0),
        s.windows(Window()), s.targets,
        protocol="view", poses=s.pose_indices(), every=6)
    r = task_report(s.targets[test], Y_pred)
    assert len(test) == int((s.pose_indices() % 6 != 0).sum())
    assert f"tested on {len(test)} windows" in out
    assert f"gesture+object: {100 * r.scene:.1f} %" in out


def test_evaluate_view_needs_every_two(image_set, capsys):
    assert main(["evaluate", str(image_set), "--protocol", "view", "--every", "1"]) == 2
    assert "--every 1" in capsys.readouterr().err
