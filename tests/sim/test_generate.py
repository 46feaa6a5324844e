"""``generate_set`` and ``vplnet sim generate``: the labelled-set format, the same seed gives
identical files, bad input is refused with a message; the demo's cache."""

import csv
import json
import os
import re

import pytest

from vplnet.cli import main
from vplnet.data import load_image_set
from vplnet.sim._generate import generate_set


@pytest.fixture(scope="module")
def small_set(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim") / "set"
    meta = generate_set(out, 6, 5, seed=11, size=(96, 70))
    return out, meta


def _files(folder):
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def test_the_set_is_a_labelled_image_set(small_set):
    out, meta = small_set
    data = load_image_set(out)
    assert len(data) == 11
    counts = data.class_counts()
    assert counts["gesture"] == {g: 1 for g in ("away", "come", "down", "left", "right", "up")}
    assert counts["object"] == {o: 1 for o in ("bar", "bolt", "cube", "nut", "rhomb")}
    assert sum(counts["stability"].values()) == 5
    assert set(data.groups) == {"instructor0", "session0"}
    rows = [json.loads(line) for line in (out / "scene.jsonl").read_text().splitlines()]
    assert [r["file"] for r in rows] == list(data.files)
    assert all("slip_mm" in r and "dx" in r for r in rows if r["kind"] == "grasp")
    assert meta["counts"]["object"]["cube"] == 1 and meta["size"] == [96, 70]
    assert json.loads((out / "meta.json").read_text())["seed"] == 11
    from PIL import Image

    with Image.open(out / data.files[0]) as im:
        assert im.size == (96, 70)


def test_stability_is_the_configuration_and_outcome_the_lift(small_set, tmp_path):
    out, meta = small_set
    with open(out / "labels.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    jsonl = [json.loads(line) for line in (out / "scene.jsonl").read_text().splitlines()]
    labels = ("stable", "semi-stable", "unstable")
    for row, rec in zip(rows, jsonl):
        if row["object"]:
            assert row["stability"] in labels and row["outcome"] in labels
            assert (rec["stability"], rec["outcome"]) == (row["stability"], row["outcome"])
            # the label is the count of fingers that grip when the picture is taken
            n = sum(g is not None for g in rec["grips"])
            assert row["stability"] == {3: "stable", 2: "semi-stable"}.get(n, "unstable")
            assert [r == "grips" for r in rec["grip_reasons"]] == [
                g is not None for g in rec["grips"]]
        else:
            assert row["stability"] == row["outcome"] == ""
    assert sum(meta["counts"]["outcome"].values()) == 5
    assert meta["stability_per_object"].keys() == meta["outcome_per_object"].keys()
    # the loader reads stability and ignores outcome, or reads outcome as the stability
    default = load_image_set(out)
    assert [s for s in default.targets[:, 2] if s] == [r["stability"] for r in rows
                                                       if r["object"]]
    from vplnet.cli._types import columns

    mapping = columns("stability=outcome")  # what --columns stability=outcome gives
    assert mapping == {"stability": "outcome"}
    physical = load_image_set(out, columns=mapping)
    assert [s for s in physical.targets[:, 2] if s] == [r["outcome"] for r in rows
                                                        if r["object"]]
    assert (physical.targets[:, :2] == default.targets[:, :2]).all()
    assert list(physical.files) == list(default.files)
    assert list(physical.groups) == list(default.groups)
    # a typo is still an error without columns=
    typo = tmp_path / "typo.csv"
    typo.write_text("file,object,stabilty\n" + rows[6]["file"] + ",cube,x\n")
    with pytest.raises(ValueError, match=r"unknown column\(s\) \['stabilty'\]"):
        load_image_set(out, labels=typo)


def test_the_same_seed_gives_identical_files_with_any_number_of_workers(small_set, tmp_path):
    out, _ = small_set
    again = tmp_path / "again"
    generate_set(again, 6, 5, seed=11, size=(96, 70), n_jobs=2)
    assert _files(again) == _files(out)
    other = tmp_path / "other"
    generate_set(other, 6, 0, seed=12, size=(96, 70))
    a, b = _files(other), _files(out)
    assert a["images/g0000_left.png"] != b["images/g0000_left.png"]


def test_the_cli_writes_a_set_and_reports_the_rate(tmp_path, capsys):
    out = tmp_path / "cli"
    assert main(["sim", "generate", "--out", str(out), "--gestures", "6", "--grasps", "0",
                 "--size", "64x48", "--n-jobs", "1"]) == 0
    cap = capsys.readouterr()
    assert "wrote 6 images of 64 x 48 pixels" in cap.out
    assert re.search(r"\d+\.\d frames/s", cap.out)
    assert "6/6 images (100 %" in cap.err
    with open(out / "labels.csv", newline="") as fh:
        assert next(csv.reader(fh)) == ["file", "gesture", "object", "stability", "outcome",
                                        "group"]


@pytest.mark.parametrize("argv, message", [
    (["--gestures", "3"], "--gestures 3: give 0 or at least 6"),
    (["--grasps", "2"], "--grasps 2: give 0 or at least 5"),
    (["--gestures", "0", "--grasps", "0"], "the set would be empty"),
    (["--gestures", "-1"], "argument --gestures: -1 should be 0 or more"),
    (["--size", "20x20"], "width and height should be in [32, 1024]"),
    (["--size", "big"], "is not WIDTHxHEIGHT"),
    (["--conditions", "fog"], "--conditions 'fog': conditions: 'fog' is neither a preset"),
])
def test_bad_usage_is_exit_2(tmp_path, capsys, argv, message):
    assert main(["sim", "generate", "--out", str(tmp_path / "x"), *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "x").exists()


def test_a_non_empty_folder_is_refused_unless_overwrite(tmp_path, capsys):
    out = tmp_path / "full"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    argv = ["sim", "generate", "--out", str(out), "--gestures", "6", "--grasps", "0",
            "--size", "64x48", "--n-jobs", "1"]
    assert main(argv) == 2
    assert "folder is not empty; choose another or add --overwrite" in capsys.readouterr().err
    assert (out / "keep.txt").read_text() == "mine"
    assert main(argv + ["--overwrite"]) == 0
    assert not (out / "keep.txt").exists() and (out / "labels.csv").is_file()
    # nothing left behind next to it
    assert sorted(p.name for p in tmp_path.iterdir()) == ["full"]


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write anywhere")
def test_an_unwritable_folder_is_a_failed_run(tmp_path, capsys):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        assert main(["sim", "generate", "--out", str(locked / "set"), "--gestures", "6",
                     "--grasps", "0", "--n-jobs", "1"]) == 1
        err = capsys.readouterr().err
        assert f"--out {locked / 'set'}: cannot write there" in err
        assert "Traceback" not in err
    finally:
        locked.chmod(0o700)


def test_no_opengl_gives_a_message_naming_the_backends(monkeypatch, tmp_path, capsys):
    import vplnet.sim._render as render

    def no_context(mujoco, model, height, width):
        raise render.SimUnavailable(
            "no offscreen OpenGL context for MUJOCO_GL='egl' (test); " + render._GL_HINT)

    monkeypatch.setattr(render, "make_renderer", no_context)
    import vplnet.sim._hand_camera as hc

    monkeypatch.setattr(hc, "make_renderer", no_context)
    assert main(["sim", "generate", "--out", str(tmp_path / "s"), "--gestures", "6",
                 "--grasps", "0", "--n-jobs", "1"]) == 1
    err = capsys.readouterr().err
    assert "MUJOCO_GL=egl" in err and "MUJOCO_GL=osmesa" in err
    assert "apt-get install libegl1" in err and "libosmesa6" in err
    assert not (tmp_path / "s").exists()


def test_a_real_missing_gl_context_is_reported(monkeypatch):
    import vplnet.sim._render as render

    class Broken:
        class Renderer:
            def __init__(self, *a, **k):
                raise RuntimeError("eglInitialize failed")

    with pytest.raises(render.SimUnavailable, match="apt-get install libosmesa6"):
        render.make_renderer(Broken, None, 10, 10)


def test_missing_mujoco_names_the_extra(monkeypatch, tmp_path, capsys):
    import builtins

    import vplnet.sim._render as render

    real_import = builtins.__import__

    def fake_import(name, *args, **kwargs):
        if name == "mujoco":
            raise ModuleNotFoundError("No module named 'mujoco'", name="mujoco")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", fake_import)
    with pytest.raises(render.SimUnavailable, match=r'pip install "vplnet\[sim\]"'):
        render.import_mujoco()
    assert main(["sim", "generate", "--out", str(tmp_path / "s"), "--gestures", "6",
                 "--grasps", "0", "--n-jobs", "1"]) == 1
    assert 'pip install "vplnet[sim]"' in capsys.readouterr().err


def test_the_demo_generates_once_then_reads_its_cache(monkeypatch, tmp_path, capsys):
    import vplnet.cli._common as common
    from vplnet.cli import demo

    monkeypatch.setenv("VPLNET_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(common, "QUICK_SET", {"n_gestures": 12, "n_grasps": 10})
    monkeypatch.setattr(demo, "QUICK_SET", {"n_gestures": 12, "n_grasps": 10})
    # the paper's two rows (VPL, plain PCA) only: the cache is under test here, the
    # recommended rows of the table are tested in tests/cli/test_cli.py
    real_estimators = demo.demo_estimators
    monkeypatch.setattr(demo, "demo_estimators", lambda seed: real_estimators(seed)[:2])
    # a set cached by an older generator (no outcome column, stability = the outcome) is
    # not reused: the folder name carries the generator's version
    from vplnet.sim import GENERATOR_VERSION

    assert GENERATOR_VERSION != "3"
    stale = tmp_path / "cache" / "sim-v3-mujoco4.0.1-g12-o10-s5-162x118-paper"
    stale.mkdir(parents=True)
    (stale / "labels.csv").write_text("file,gesture,object,stability,group\n")
    (stale / "meta.json").write_text("{}")
    argv = ["demo", "--quick", "--seed", "5", "--n-jobs", "1"]
    assert main(argv) == 0
    cap = capsys.readouterr()
    assert "generating the simulated set" in cap.err
    assert "22 windows of 81 x 59 pixels: 12 gestures" in cap.out
    first = re.search(r"VPL \(N_VQ=12 N_PCA=8 N_LLM=20\).*", cap.out).group(0)
    # stability on the paper's label in the table; beside it, retrained on the outcome
    assert "each classifier retrained on it" in cap.out
    for name in ("VPL", "plain PCA"):
        m = re.search(rf"^  {name}: (\d+\.\d) % on the outcome, (\d+\.\d) % on the paper's "
                      "label$", cap.out, re.M)
        assert m and all(0.0 <= float(v) <= 100.0 for v in m.groups())
        row = re.search(rf"^{name} \(N_VQ=.*", cap.out, re.M).group(0)
        assert re.findall(r"(\d+(?:\.\d)?) %", row)[2] == m.group(2)
    assert re.search(r"\d+ semi-stable, \d+ unstable; outcome \d+ stable", cap.out)
    cached = sorted(p for p in (tmp_path / "cache").iterdir() if p != stale)
    assert len(cached) == 1 and cached[0].name.endswith("-g12-o10-s5-162x118-paper")
    assert cached[0].name.startswith(f"sim-v{GENERATOR_VERSION}-")
    with open(cached[0] / "labels.csv", newline="") as fh:
        assert "outcome" in next(csv.reader(fh))
    assert (stale / "labels.csv").read_text() == "file,gesture,object,stability,group\n"
    assert main(argv) == 0
    cap = capsys.readouterr()
    assert "generating" not in cap.err and "read from the cache" in cap.out
    again = re.search(r"VPL \(N_VQ=12 N_PCA=8 N_LLM=20\).*", cap.out).group(0)
    assert again.split()[:8] == first.split()[:8]  # same rates (the time column differs)


def test_the_demo_says_when_the_cache_cannot_be_written(monkeypatch, tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("VPLNET_CACHE_DIR", str(blocker / "cache"))
    assert main(["demo", "--quick", "--n-jobs", "1"]) == 1
    err = capsys.readouterr().err
    assert "cannot write the cache folder" in err and "VPLNET_CACHE_DIR" in err


def test_an_output_under_a_file_is_a_failed_run(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    assert main(["sim", "generate", "--out", str(blocker / "set"), "--gestures", "6",
                 "--grasps", "0", "--n-jobs", "1"]) == 1
    err = capsys.readouterr().err
    assert f"--out {blocker / 'set'}:" in err and "Traceback" not in err
    assert blocker.read_text() == "not a folder"
