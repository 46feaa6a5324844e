"""The rough edges a new user hit (issue 20, item 4): a Markdown report in the current folder,
``data mix`` of several sets, a set that yields one class, argparse's errors in one line and
one rule for the exit codes, a model file given as DATASET, the paper's columns of
``evaluate --baselines`` and the plurals, and the Fig. 8 plot's baseline lines."""

import csv
import itertools
import json
import re

import matplotlib
import numpy as np
import pytest
from PIL import Image

matplotlib.use("Agg")

from vplnet import HandCameraClassifier
from vplnet.cli import _common, main
from vplnet.data import Window, load_image_set, make_hand_camera_set
from vplnet.evaluation import ResultRow, SweepResult, baselines
from vplnet.io import save_model

SMALL = ["--n-vq", "3", "--n-pca", "2", "--n-llm", "2"]
FOLDS = ["--protocol", "stratified", "--n-splits", "2", "--n-jobs", "1"]


def _write_set(root, rows, images=None, window=None):
    """A set folder: ``img/NNN.png`` and labels.csv of ``rows`` (gesture, object, stability);
    the images the synthetic scene's (or ``images``), cycled."""
    root.mkdir(parents=True)
    (root / "img").mkdir()
    if images is None:
        images = make_hand_camera_set(6, 5, random_state=0).images
    with open(root / "labels.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["file", "gesture", "object", "stability"])
        for i, row in enumerate(rows):
            name = f"img/{i:03d}.png"
            image = images[i % len(images)]
            Image.fromarray(np.round(image * 255).astype(np.uint8), mode="L").save(root / name)
            w.writerow([name, *row])
    if window is not None:
        (root / "window.json").write_text(json.dumps(window.to_dict()))
    return root


@pytest.fixture(scope="module")
def image_set(tmp_path_factory):
    """66 PNG files (36 gestures, 30 grasps) in img/, plus labels.csv; the folder."""
    data = make_hand_camera_set(36, 30, random_state=0)
    return _write_set(tmp_path_factory.mktemp("s") / "set", data.targets, data.images)


@pytest.fixture(scope="module")
def model_file(image_set, tmp_path_factory):
    s = load_image_set(image_set)
    model = HandCameraClassifier(2, 2, 2, random_state=0).fit(s.windows(Window()), s.targets)
    path = tmp_path_factory.mktemp("m") / "model.npz"
    save_model(model, path, window=Window())
    return path


def _one_line(captured):
    err = captured.err.strip()
    assert "Traceback" not in captured.out + captured.err
    assert len(err.splitlines()) == 1, err
    return err


# -- 1: report --format md --out a folder in the current folder --------------------------

def test_a_markdown_report_may_go_to_a_folder_in_the_current_folder(tmp_path, monkeypatch,
                                                                     capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["report", "--synthetic", "--quick", "--format", "md", "--out", "rep_md",
                 "--no-baselines", *FOLDS, *SMALL]) == 0
    assert "vplnet report: wrote rep_md/report.md (md, " in capsys.readouterr().out
    assert (tmp_path / "rep_md" / "report.md").is_file()


def test_a_markdown_report_still_refuses_the_current_folder_and_the_dataset(
        image_set, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    for out, relation in ((".", "is"), ("..", "contains")):
        assert main(["report", "--synthetic", "--quick", "--format", "md", "--out", out,
                     "--overwrite"]) == 2
        err = _one_line(capsys.readouterr())
        assert err.startswith(f"vplnet report: error: --out {out} {relation} the current "
                              f"folder {tmp_path}; a Markdown report is a folder")
    monkeypatch.chdir(image_set)  # a folder in the current folder, inside the DATASET
    assert main(["report", str(image_set), "--format", "md", "--out", "rep_md"]) == 2
    assert f"--out rep_md lies inside DATASET {image_set}" in _one_line(capsys.readouterr())
    assert not (image_set / "rep_md").exists()


# -- 2: data mix of several --gestures and --objects -------------------------------------

@pytest.fixture
def bag_like_sets(tmp_path):
    """One set per gesture and per object, as 'vplnet data from-bag --label' makes them,
    all storing the same window."""
    window = Window(rect=(0.1, 0.0, 0.8, 1.0))
    sets = {}
    for name, row in (("left", ("left", "", "")), ("right", ("right", "", "")),
                      ("cube", ("", "cube", "stable")), ("mug", ("", "mug", "unstable"))):
        sets[name] = _write_set(tmp_path / f"{name}_set", [row] * 3, window=window)
    return sets, window


def test_data_mix_takes_several_gesture_and_object_sets(bag_like_sets, tmp_path, capsys):
    sets, window = bag_like_sets
    out = tmp_path / "mix"
    assert main(["data", "mix", "--gestures", str(sets["left"]), "--gestures",
                 str(sets["right"]), "--objects", str(sets["cube"]), "--objects",
                 str(sets["mug"]), "--out", str(out)]) == 0
    assert ("12 windows: 6 gestures (2 classes), 6 objects (2 classes, 2 stability "
            "classes)") in capsys.readouterr().out
    mixed = load_image_set(out)
    assert mixed.class_counts() == {"gesture": {"left": 3, "right": 3},
                                    "object": {"cube": 3, "mug": 3},
                                    "stability": {"stable": 3, "unstable": 3}}
    assert Window.from_dict(json.loads((out / "window.json").read_text())) == window
    # the classes of a kind are looked for across its sets; each set keeps its own
    assert main(["data", "mix", "--gestures", str(sets["left"]), "--gestures",
                 str(sets["right"]), "--gesture-classes", "left,right", "--objects",
                 str(sets["cube"]), "--per-class", "2", "--out", str(tmp_path / "m2")]) == 0
    assert load_image_set(tmp_path / "m2").class_counts()["gesture"] == {"left": 2,
                                                                         "right": 2}


def test_data_mix_of_several_sets_refuses_what_it_cannot_mix(bag_like_sets, tmp_path,
                                                             capsys):
    sets, _ = bag_like_sets
    two = ["--gestures", str(sets["left"]), "--gestures", str(sets["right"])]
    for argv, message in (
            (["--gestures", str(sets["left"]), "--gestures", str(sets["left"])],
             f"--gestures {sets['left']} is given twice"),
            ([*two, "--gesture-classes", "up"],
             (f"--gesture-classes: ['up'] not in any of {sets['left']}, {sets['right']} "
              "(they have ['left', 'right'])")),
            ([*two, "--gesture-classes", "left"],
             f"--gesture-classes: --gestures {sets['right']} has none of ['left']")):
        assert main(["data", "mix", *argv, "--out", str(tmp_path / "o")]) == 2
        assert message in _one_line(capsys.readouterr())
    (sets["mug"] / "window.json").unlink()
    assert main(["data", "mix", *two, "--objects", str(sets["cube"]), "--objects",
                 str(sets["mug"]), "--out", str(tmp_path / "o")]) == 2
    assert f"--objects {sets['mug']}: no window.json" in _one_line(capsys.readouterr())
    assert not (tmp_path / "o").exists()


# -- 3: a set that yields one class ------------------------------------------------------

def test_a_csv_set_read_as_folders_is_refused_naming_the_set_the_layout_and_the_class(
        image_set, tmp_path, capsys):
    model = tmp_path / "m.npz"
    for argv in (["train", str(image_set), "--layout", "folders", "--out", str(model)],
                 ["evaluate", str(image_set), "--layout", "folders"],
                 ["sweep", str(image_set), "--layout", "folders", "--out",
                  str(tmp_path / "r.csv"), "--quiet"],
                 ["report", str(image_set), "--layout", "folders", "--out",
                  str(tmp_path / "r.html")]):
        assert main(argv) == 1, argv
        err = _one_line(capsys.readouterr())
        assert err == (
            f"vplnet {argv[0]}: error: DATASET {image_set} (read as --layout folders) yields 1 "
            "class, gesture 'img' (66 windows); the classifier needs at least 2 gesture or "
            "object classes to tell apart; the folder has labels.csv, so its subfolder 'img' "
            "was taken for a class: use --layout csv (with --columns for other column names)")
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_a_set_of_one_class_is_refused_and_a_mix_suggested(tmp_path, capsys):
    one = _write_set(tmp_path / "left_set", [("left", "", "")] * 4)
    assert main(["train", str(one), "--out", str(tmp_path / "m.npz")]) == 1
    err = _one_line(capsys.readouterr())
    assert f"DATASET {one} (read as --layout csv) yields 1 class, gesture 'left' (4 windows)" \
        in err
    assert "vplnet data mix --gestures SET --objects SET" in err
    blank = _write_set(tmp_path / "blank", [("", "", "")] * 3)
    assert main(["evaluate", str(blank)]) == 1
    assert f"DATASET {blank} (read as --layout csv) has no gesture or object label on any " \
           "of its 3 images" in _one_line(capsys.readouterr())
    assert not (tmp_path / "m.npz").exists()


# -- 4: argparse's errors in one line; one rule for the exit codes -----------------------

@pytest.mark.parametrize("argv, line", [
    (["train", "{set}", "--out", "m.npz", "--columns", "gestur=class_name"],
     ("vplnet train: error: argument --columns: 'gestur' is not one of file, gesture, object, "
      "stability, group, pose (see vplnet train --help)")),
    (["train", "{set}", "--out", "m.npz", "--rect", "0,0,1.0,1.0"],
     ("vplnet train: error: argument --rect: '0,0,1.0,1.0' mixes pixels and fractions; write "
      "all four values with a dot for fractions of the frame (e.g. 0.0,0.1,0.8,0.9) or all "
      "four as whole pixels (e.g. 0,48,512,384) (see vplnet train --help)")),
    (["train", "{set}", "--out", "m.npz", "--n-vq", "0"],
     ("vplnet train: error: argument --n-vq: 0 should be a positive integer (see vplnet train "
      "--help)")),
    (["train", "{set}", "--out", "m.npz", "--fast"],
     "vplnet train: error: unrecognized arguments: --fast (see vplnet train --help)"),
    (["data", "mix", "--per-class", "0", "--out", "o"],
     ("vplnet data mix: error: argument --per-class: 0 should be a positive integer (see "
      "vplnet data mix --help)")),
    (["data"], ("vplnet data: error: the following arguments are required: DATA_COMMAND (see "
                "vplnet data --help)")),
])
def test_an_argparse_error_is_one_line_naming_the_option_and_the_value(image_set, capsys,
                                                                       argv, line):
    assert main([a.format(set=image_set) for a in argv]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and "usage:" not in captured.err
    assert _one_line(captured) == line


def test_help_is_still_printed_whole(capsys):
    assert main(["train", "--help"]) == 0
    assert "usage: vplnet train" in capsys.readouterr().out


def test_an_output_refused_for_its_place_is_bad_usage_found_before_any_work(
        image_set, bag_like_sets, tmp_path, capsys):
    sets, _ = bag_like_sets
    full = tmp_path / "full"
    full.mkdir()
    (full / "keep.txt").write_text("mine")
    assert main(["data", "mix", "--gestures", str(sets["left"]), "--objects",
                 str(sets["cube"]), "--out", str(full)]) == 2
    assert _one_line(capsys.readouterr()) == (
        f"vplnet data: error: --out {full}: folder is not empty; choose an empty one or "
        "pass --overwrite")
    assert main(["train", str(image_set), "--out", str(tmp_path / "no" / "m.npz")]) == 2
    assert _one_line(capsys.readouterr()) == (
        f"vplnet train: error: --out {tmp_path / 'no' / 'm.npz'}: cannot write there: the "
        f"folder {tmp_path / 'no'} does not exist")
    assert main(["inspect", str(tmp_path / "none.npz")]) == 2
    assert f"MODEL {tmp_path / 'none.npz'} does not exist" in _one_line(capsys.readouterr())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cube_set", "full", "left_set",
                                                          "mug_set", "right_set"]
    assert [p.name for p in full.iterdir()] == ["keep.txt"]


def test_an_input_refused_for_what_it_holds_is_a_failed_run(tmp_path, capsys):
    bad = _write_set(tmp_path / "bad", [("left", "cube", ""), ("right", "", "")])
    assert main(["train", str(bad), "--out", str(tmp_path / "m.npz")]) == 1
    assert "labels.csv line 2" in _one_line(capsys.readouterr())


# -- 5: a model file given as DATASET ----------------------------------------------------

@pytest.mark.parametrize("command, use", [
    ("evaluate", "to run the model on images use vplnet predict {m} IMAGES"),
    ("train", "vplnet inspect {m} says what the model is"),
    ("sweep", "to run the model on images use vplnet predict {m} IMAGES"),
    ("report", "to run the model on images use vplnet predict {m} IMAGES"),
])
def test_a_model_file_given_as_dataset_is_named_a_model_file(model_file, tmp_path, capsys,
                                                             command, use):
    out = {"evaluate": [], "train": ["--out", str(tmp_path / "m2.npz")],
           "sweep": ["--out", str(tmp_path / "r.csv")],
           "report": ["--out", str(tmp_path / "r.html")]}[command]
    assert main([command, str(model_file), *out]) == 2
    assert _one_line(capsys.readouterr()) == (
        f"vplnet {command}: error: DATASET {model_file} is a model file, not a set: {command} "
        "takes a set's folder (images + labels.csv, or one subfolder of images per class); "
        + use.format(m=model_file))
    assert list(tmp_path.iterdir()) == []


def test_a_label_file_given_as_dataset_names_its_folder(image_set, capsys):
    assert main(["evaluate", str(image_set / "labels.csv")]) == 2
    assert _one_line(capsys.readouterr()) == (
        f"vplnet evaluate: error: DATASET {image_set / 'labels.csv'} is a label file, not a "
        f"set: give the set's folder ({image_set}), the one that holds it")


# -- 6: the paper's columns of evaluate --baselines; plurals ----------------------------

def _table(out):
    lines = out.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("baselines on the same"))
    header, rows = lines[start + 1], lines[start + 3:start + 10]
    return header, {row.split("  ")[0]: row for row in rows}


def test_evaluate_baselines_drops_the_paper_columns_when_no_row_has_the_papers_figures(
        image_set, capsys):
    assert main(["evaluate", str(image_set), "--baselines", "--features", "raw", *FOLDS,
                 *SMALL]) == 0
    header, rows = _table(capsys.readouterr().out)
    assert header.split() == ["classifier", "gesture+object", "stability", "gestures",
                              "objects", "time"]
    assert len(rows) == 7 and not any(" - " in row for row in rows.values())


# the paper's N_VQ = 12 cells on 33 training windows: sklearn's PCA warns of the few samples
@pytest.mark.filterwarnings("ignore::UserWarning")
def test_evaluate_baselines_fills_the_paper_columns_of_the_papers_configuration(
        image_set, capsys):
    assert main(["evaluate", str(image_set), "--baselines", "--preset", "paper",
                 *FOLDS]) == 0
    header, rows = _table(capsys.readouterr().out)
    assert header.split() == ["classifier", "gesture+object", "paper", "stability", "paper",
                              "gestures", "objects", "time"]
    vpl = next(row for label, row in rows.items() if label.startswith("VPL"))
    plain = next(row for label, row in rows.items() if label.startswith("plain PCA"))
    # ours to one decimal, the paper's whole: gesture+object, paper, stability, paper
    assert re.search(r" \d+\.\d %  +91 %  +(\d+\.\d %|n/a)  +84 %  ", vpl), vpl
    assert re.search(r" \d+\.\d %  +86 %  +(\d+\.\d %|n/a)  +78 %  ", plain), plain
    others = [row for label, row in rows.items()
              if not label.startswith(("VPL", "plain PCA"))]
    assert len(others) == 5 and all(row.count(" - ") == 2 for row in others)


def test_counts_of_one_are_singular(bag_like_sets, tmp_path, capsys):
    sets, _ = bag_like_sets
    assert main(["data", "mix", "--gestures", str(sets["left"]), "--objects",
                 str(sets["cube"]), "--out", str(tmp_path / "mix")]) == 0
    assert ("6 windows: 3 gestures (1 class), 3 objects (1 class, 1 stability class)"
            in capsys.readouterr().out)
    assert [_common.counted(n, "class") for n in (0, 1, 2)] == ["0 classes", "1 class",
                                                                 "2 classes"]
    assert _common.counted(1, "window") == "1 window"
    assert _common.counted(3, "stability class") == "3 stability classes"


# -- 7: every line of the Fig. 8 plot looks unlike every other ----------------------------

def _style(line):
    return (matplotlib.colors.to_rgba(line.get_color()), line.get_linestyle(),
            line.get_marker())


def _sweep_result(labels, n_curves):
    def row(label, model, n_vq=None, n_pca=None, rate=0.5):
        return ResultRow(label=label, model=model, n_vq=n_vq, n_pca=n_pca,
                         n_llm=20 if model == "VPL" else None, params={}, protocol="loo",
                         scene=rate, stability=rate, gesture=rate, object=rate,
                         n_windows=190, n_gestures=130, n_objects=60, n_stability=60,
                         seconds=1.0)

    rows = [row("VPL", "VPL", n_vq, 2 + n_pca, 0.5 + 0.01 * n_vq)
            for n_pca in range(n_curves) for n_vq in (1, 2, 3)]
    rows += [row(label, "baseline", rate=0.9 - 0.03 * i) for i, label in enumerate(labels)]
    return SweepResult(rows, {"protocol": "loo"})


@pytest.mark.parametrize("n_curves", [1, 4, 12])
def test_every_line_of_the_fig8_plot_has_a_style_of_its_own(n_curves):
    from vplnet.plots import SweepDisplay

    labels = list(baselines())  # the full set, plain PCA included
    disp = SweepDisplay.from_results(_sweep_result(labels, n_curves))
    assert set(disp.baseline_lines_) == set(labels)
    lines = [*disp.lines_.values(), *disp.baseline_lines_.values()]
    assert len(lines) == n_curves + len(labels)
    for a, b in itertools.combinations(lines, 2):
        assert _style(a) != _style(b), (a.get_label(), b.get_label(), _style(a))
    matplotlib.pyplot.close(disp.figure_)


def test_many_baselines_still_look_unlike_each_other():
    from vplnet.plots import SweepDisplay

    labels = [f"baseline {i}" for i in range(30)]
    disp = SweepDisplay.from_results(_sweep_result(labels, 2))
    styles = [_style(line) for line in disp.baseline_lines_.values()]
    assert len(set(styles)) == 30
    matplotlib.pyplot.close(disp.figure_)
