"""No command writes over, deletes or adds to what it reads (issue 9, items 1 and 3).

For every command that writes, an output path that is an input, contains one (or, for a
folder output, lies inside an input folder) is refused with one line and exit 2 before any
work, and every input is byte for byte what it was (the tree is hashed before and after).
"""

import csv

import numpy as np
import pytest
from hostile import tree_hash
from PIL import Image

from vplnet.cli import main
from vplnet.data import Window, make_hand_camera_set
from vplnet._atomic import OutputOverlapError, check_not_input


@pytest.fixture()
def world(tmp_path):
    """An image set S (labels.csv + img/), a model file M trained on it, and a frames
    folder F, in a fresh folder for every test (a test may break them on old code)."""
    data = make_hand_camera_set(36, 30, random_state=0)
    s = tmp_path / "S"
    (s / "img").mkdir(parents=True)
    with open(s / "labels.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["file", "gesture", "object", "stability"])
        for i, (image, row) in enumerate(zip(data.images, data.targets)):
            name = f"img/{i:03d}.png"
            Image.fromarray(np.round(image * 255).astype(np.uint8)).save(s / name)
            w.writerow([name, *row])
    from vplnet import HandCameraClassifier
    from vplnet.io import save_model
    from vplnet.live import calibrate

    model = HandCameraClassifier(3, 4, 4, random_state=0).fit(data.X, data.targets)
    m = tmp_path / "M.npz"
    save_model(model, m, window=Window())
    calibrate(model, data.X, data.targets).save(tmp_path / "M.live.json")
    f = tmp_path / "F"
    f.mkdir()
    for i in range(3):
        Image.fromarray(np.round(data.images[i] * 255).astype(np.uint8)).save(f / f"f{i}.png")
    return {"S": s, "M": m, "F": f, "tmp": tmp_path}


QUICK_MODEL = ["--n-vq", "2", "--n-pca", "2", "--n-llm", "2"]

CASES = {
    # the cases first
    "report md over DATASET": (["report", "{S}", "--format", "md", "--out", "{S}",
                                "--overwrite", "--no-baselines", "--n-jobs", "1",
                                "--protocol", "stratified", "--n-splits", "2", *QUICK_MODEL],
                               "--out {S} is DATASET {S}"),
    "data mix --copy over its input": (["data", "mix", "--objects", "{S}", "--out", "{S}",
                                        "--copy", "--overwrite"],
                                       "--out {S} is --objects {S}"),
    "data mix over its input's labels": (["data", "mix", "--objects", "{S}", "--out", "{S}",
                                          "--per-class", "2", "--overwrite"],
                                         "--out {S} is --objects {S}"),
    "data mix inside its input": (["data", "mix", "--gestures", "{S}", "--out", "{S}/mix"],
                                  "--out {S}/mix lies inside --gestures {S}"),
    "data mix around its input": (["data", "mix", "--gestures", "{S}/img/..", "--out",
                                   "{tmp}", "--overwrite"],
                                  "--out {tmp} contains --gestures {S}/img/.."),
    "train over the labels": (["train", "{S}", "--out", "{S}/labels.csv", *QUICK_MODEL],
                              "--out {S}/labels.csv is DATASET's labels {S}/labels.csv"),
    "train over an image": (["train", "{S}", "--out", "{S}/img/004.png", *QUICK_MODEL],
                            "--out {S}/img/004.png is an image of DATASET"),
    "train over the dataset": (["train", "{S}", "--out", "{S}", *QUICK_MODEL],
                               "--out {S} is DATASET {S}"),
    "predict --csv over the model": (["predict", "{M}", "{S}/img", "--csv", "{M}"],
                                     "--csv {M} is MODEL {M}"),
    "predict --csv over an image": (["predict", "{M}", "{S}/img", "--csv", "{S}/img/001.png"],
                                    "--csv {S}/img/001.png is the image {S}/img/001.png"),
    "sweep over the labels": (["sweep", "{S}", "--out", "{S}/labels.csv", "--overwrite",
                               "--n-vq", "1", "--n-pca", "2", "--n-llm", "2",
                               "--no-baselines", "--protocol", "stratified", "--n-splits",
                               "2", "--n-jobs", "1", "--quiet"],
                              "--out {S}/labels.csv is DATASET's labels"),
    "sweep --plot over an image": (["sweep", "{S}", "--out", "{tmp}/r.csv", "--plot",
                                    "{S}/img/002.png", "--n-vq", "1", "--n-pca", "2",
                                    "--n-llm", "2", "--no-baselines", "--quiet"],
                                   "--plot {S}/img/002.png is an image of DATASET"),
    "report html over the labels": (["report", "{S}", "--out", "{S}/labels.csv",
                                     "--overwrite", "--no-baselines", "--n-jobs", "1",
                                     "--protocol", "stratified", "--n-splits", "2",
                                     *QUICK_MODEL],
                                    "--out {S}/labels.csv is DATASET's labels"),
    "report md inside the dataset": (["report", "{S}", "--format", "md", "--out",
                                      "{S}/report", "--no-baselines", *QUICK_MODEL],
                                     "--out {S}/report lies inside DATASET {S}"),
    "live commands over the model": (["live", "{M}", "--source", "folder:{F}", "--robot",
                                      "jsonl:{M}"],
                                     "--robot jsonl: {M} is MODEL {M}"),
    "live stats over a frame": (["live", "{M}", "--source", "folder:{F}", "--robot",
                                 "jsonl:{tmp}/c.jsonl", "--stats-json", "{F}/f1.png"],
                                "--stats-json {F}/f1.png is a frame of --source {F}/f1.png"),
    "live calibration over the labels": (["live", "{M}", "--source", "folder:{F}",
                                          "--calibrate", "{S}", "--calibration",
                                          "{S}/labels.csv", "--robot", "jsonl:{tmp}/c.jsonl"],
                                         "the calibration {S}/labels.csv is --calibrate's "
                                         "labels"),
    "live --teach into the frames": (["live", "{M}", "--source", "folder:{F}", "--teach",
                                      "{F}", "--robot", "jsonl:{tmp}/c.jsonl"],
                                     "--teach {F} is --source {F}"),
    "live --teach around the model": (["live", "{M}", "--source", "folder:{F}", "--teach",
                                       "{tmp}", "--robot", "jsonl:{tmp}/c.jsonl"],
                                      "--teach {tmp} contains MODEL {M}"),
    "collect into the frames": (["collect", "--source", "folder:{F}", "--out", "{F}",
                                 "--classes", "gesture:left"],
                                "--out {F} is --source {F}"),
    "collect around the frames": (["collect", "--source", "folder:{F}", "--out", "{tmp}",
                                   "--classes", "gesture:left"],
                                  "--out {tmp} contains --source {F}"),
}


def _fill(text, world):
    return text.format(**{k: str(v) for k, v in world.items()})


@pytest.mark.parametrize("case", list(CASES))
def test_an_output_over_an_input_is_refused_and_the_input_unchanged(world, case, capsys):
    argv, message = CASES[case]
    argv = [_fill(a, world) for a in argv]
    before = tree_hash(world["tmp"])
    rc = main(argv)
    err = capsys.readouterr().err
    after = tree_hash(world["tmp"])
    assert after == before, f"{case}: the inputs changed ({err.strip()})"
    assert rc == 2, err
    assert _fill(message, world) in err, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err


def test_sim_generate_never_replaces_the_current_folder(tmp_path, monkeypatch, capsys):
    pytest.importorskip("mujoco")
    here = tmp_path / "project"
    (here / "src").mkdir(parents=True)
    (here / "src" / "keep.txt").write_text("mine")
    monkeypatch.chdir(here)
    before = tree_hash(tmp_path)
    for out in (".", str(tmp_path)):
        rc = main(["sim", "generate", "--out", out, "--gestures", "6", "--grasps", "0",
                   "--size", "48x36", "--overwrite", "--quiet"])
        err = capsys.readouterr().err
        assert rc == 2 and "the current folder" in err and "refusing" in err, err
        assert tree_hash(tmp_path) == before


def test_the_inputs_survive_an_ordinary_mix_with_copy(world, capsys):
    """The legitimate case still works: OUT next to the input, written twice."""
    out = world["tmp"] / "mixed"
    before = tree_hash(world["S"])
    for _ in range(2):  # the second run replaces images/ and labels.csv
        assert main(["data", "mix", "--objects", str(world["S"]), "--out", str(out),
                     "--copy", "--overwrite", "--per-class", "2"]) == 0
    assert tree_hash(world["S"]) == before
    names = sorted(p.name for p in (out / "images").iterdir())
    assert len(names) == 5 * 2 + 6 * 2  # 5 objects and 6 gestures, 2 each
    assert sorted(p.name for p in out.iterdir()) == ["images", "labels.csv"]  # no leftovers
    capsys.readouterr()


def test_a_failed_copy_leaves_the_old_output(world, monkeypatch):
    import shutil

    from vplnet.data import load_image_set, write_image_set

    out = world["tmp"] / "mixed"
    data = load_image_set(world["S"])
    write_image_set(data, out, copy=True)
    before = tree_hash(out)
    calls = {"n": 0}
    copy2 = shutil.copy2

    def failing(src, dst, **kw):
        calls["n"] += 1
        if calls["n"] > 10:
            raise OSError(28, "No space left on device")
        return copy2(src, dst, **kw)

    monkeypatch.setattr(shutil, "copy2", failing)
    with pytest.raises(OSError, match="No space left"):
        write_image_set(data, out, copy=True, overwrite=True)
    assert tree_hash(out) == before  # the old images and labels, nothing half-written


def test_check_not_input_relations(tmp_path):
    d = tmp_path / "in"
    (d / "sub").mkdir(parents=True)
    (d / "a.png").write_bytes(b"x")
    link = tmp_path / "link"
    link.symlink_to(d / "a.png")
    with pytest.raises(OutputOverlapError, match="is DATASET"):
        check_not_input(d, [("DATASET", d)])
    with pytest.raises(OutputOverlapError, match="is the input"):
        check_not_input(link, [d / "a.png"])  # the same file through a link
    with pytest.raises(OutputOverlapError, match="contains DATASET"):
        check_not_input(tmp_path, [("DATASET", d)])
    with pytest.raises(OutputOverlapError, match="lies inside DATASET"):
        check_not_input(d / "sub" / "new", [("DATASET", d)], inside=True)
    check_not_input(d / "model.npz", [("DATASET", d)])  # a new file next to the data
    check_not_input(tmp_path / "other", [("DATASET", d), None, ("x", None)], inside=True)
