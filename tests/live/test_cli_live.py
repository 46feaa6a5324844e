"""``vplnet live`` end to end: a model file, a folder of frames, commands as JSON lines."""

import csv
import json

import numpy as np
import pytest
from PIL import Image

from vplnet.cli import main
from vplnet.data import Window
from vplnet.io import save_model


@pytest.fixture(scope="module")
def files(tmp_path_factory, trained, held_out):
    root = tmp_path_factory.mktemp("live")
    model_path = root / "hands.npz"
    save_model(trained["model"], model_path, window=Window())
    # the training set as an image set, for --calibrate
    data = trained["data"]
    train = root / "train"
    (train / "images").mkdir(parents=True)
    with open(train / "labels.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["file", "gesture", "object", "stability"])
        for i, (img, t) in enumerate(zip(data.images, data.targets)):
            name = f"images/{i:03d}.png"
            Image.fromarray(np.round(img * 255).astype(np.uint8)).save(train / name)
            w.writerow([name, *t])
    # frames: 2 noise, 5 rights, 3 noise
    frames = root / "frames"
    frames.mkdir()
    rng = np.random.default_rng(5)
    seq = ([rng.integers(0, 256, (59, 81), dtype=np.uint8) for _ in range(2)]
           + held_out["gesture:right"][:5]
           + [rng.integers(0, 256, (59, 81), dtype=np.uint8) for _ in range(3)])
    for i, f in enumerate(seq):
        Image.fromarray(f).save(frames / f"f{i:02d}.png")
    return {"model": model_path, "train": train, "frames": frames, "root": root}


def test_live_on_a_folder_writes_commands_and_stats(files, capsys):
    out = files["root"] / "cmds.jsonl"
    stats = files["root"] / "stats.json"
    rc = main(["live", str(files["model"]), "--source", f"folder:{files['frames']}",
               "--robot", f"jsonl:{out}", "--calibrate", str(files["train"]),
               "--stats-json", str(stats), "--centring"])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert "calibration from 190 windows (out-of-fold)" in err
    assert (files["model"].parent / "hands.live.json").is_file()
    lines = [json.loads(x) for x in out.read_text().splitlines()]
    moving = [x["linear"] for x in lines if x["type"] == "twist"]
    # right from its third frame (frames 4, 5, 6), stop at the first noise frame
    assert moving == [[0.0, -0.02, 0.0]] * 3
    assert lines[-1]["type"] == "stop"
    s = json.loads(stats.read_text())
    assert s["frames"] == 10 and s["rejected"] == 5 and s["malformed"] == 0
    assert s["latency_ms_median"]["total"] > 0
    assert "all 10 images shown; robot stopped" in err
    # a second run finds the saved calibration; --max-frames stops early
    rc = main(["live", str(files["model"]), "--source", f"folder:{files['frames']}",
               "--robot", f"jsonl:{out}", "--max-frames", "4", "--stats-json", str(stats)])
    assert rc == 0 and "--max-frames 4 reached; robot stopped" in capsys.readouterr().err
    # the JSON is LoopStats.to_dict() with the end in the command line's words
    s = json.loads(stats.read_text())
    assert s["frames"] == 4 and s["end_reason"] == "--max-frames 4 reached"
    assert {"objects", "gestures_commanded", "stabilities", "latency_ms_p90"} <= set(s)


@pytest.mark.parametrize("argv, message", [
    (["--source", "webcam"], "--source 'webcam' is not known"),
    (["--source", "folder:/nonexistent/x"], "does not exist"),
    (["--source", "folder:F", "--robot", "serial"], "--robot 'serial' is not known"),
    (["--source", "folder:F", "--agree", "2", "4"], "need K <= N and 2K > N"),
    (["--source", "folder:F", "--workspace", "1,2"], "six numbers"),
    (["--source", "folder:F", "--calibration", "/nonexistent.json"], "does not exist"),
    (["--source", "folder:F", "--beep"], "--beep needs --centring"),
])
def test_bad_usage_exits_2_with_one_line(files, capsys, argv, message):
    argv = [a.replace("folder:F", f"folder:{files['frames']}") for a in argv]
    rc = main(["live", str(files["model"]), *argv])
    err = capsys.readouterr().err
    assert rc == 2 and message in err and "Traceback" not in err, err


def test_no_calibration_is_bad_usage(tmp_path, trained, files, capsys):
    path = tmp_path / "other.npz"
    save_model(trained["model"], path, window=Window())
    rc = main(["live", str(path), "--source", f"folder:{files['frames']}"])
    assert rc == 2 and "run once with --calibrate DATASET" in capsys.readouterr().err


def test_unreachable_ros_is_a_failed_run(files, capsys):
    from rosbridge_server import free_port

    rc = main(["live", str(files["model"]), "--source", f"folder:{files['frames']}",
               "--robot", f"ros:ws://127.0.0.1:{free_port()}", "--ros-timeout", "0.5"])
    err = capsys.readouterr().err
    assert rc == 1 and "cannot reach the rosbridge server" in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err


def test_missing_camera_is_a_failed_run_and_nothing_moves(files, capsys):
    out = files["root"] / "camera.jsonl"
    rc = main(["live", str(files["model"]), "--source", "camera:63", "--robot", f"jsonl:{out}"])
    err = capsys.readouterr().err
    assert rc == 1 and "cannot open camera 63" in err and "Traceback" not in err
    lines = [json.loads(x) for x in out.read_text().splitlines()]
    assert {x["type"] for x in lines} == {"stop"}  # the robot was stopped, never moved


def test_a_grasp_file_out_of_range_is_refused_at_start(files, trained, tmp_path, capsys):
    grasps = tmp_path / "grasps.json"
    out = tmp_path / "cmds.jsonl"
    trained["calibration"].save(tmp_path / "cal.json")
    argv = ["live", str(files["model"]), "--source", f"folder:{files['frames']}", "--robot",
            f"jsonl:{out}", "--grasps", str(grasps), "--calibration", str(tmp_path / "cal.json")]
    grasps.write_text(json.dumps({"default": {"offset": [1e6, 0, 0]}}))
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "offset=[1000000.0, 0, 0] is out of range" in err and "Traceback" not in err
    grasps.write_text(json.dumps({"default": {"offset": [0.3, 0, 0]}}))
    assert main([*argv, "--workspace", "-0.1,-0.1,-0.1,0.1,0.1,0.1"]) == 2
    err = capsys.readouterr().err
    assert "does not fit the workspace" in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()  # refused before the robot was opened
    # the same with a pose that fits: the run goes ahead (negative values, no '=')
    grasps.write_text(json.dumps({"default": {"offset": [0.03, 0, 0]}}))
    assert main([*argv, "--workspace", "-0.1,-0.1,-0.1,0.1,0.1,0.1"]) == 0
    capsys.readouterr()


def test_window_options_check_the_models_window(files, tmp_path, trained, capsys):
    argv = ["live", str(files["model"]), "--source", f"folder:{files['frames']}",
            "--robot", f"jsonl:{tmp_path / 'c.jsonl'}", "--no-reject-unknown"]
    # the model's own window passes (a check, as --features is) ...
    assert main([*argv, "--fit", "letterbox"]) == 0
    capsys.readouterr()
    # ... another is refused before any frame is read, naming the model's
    refused = tmp_path / "refused.jsonl"
    rc = main([*argv[:4], "--robot", f"jsonl:{refused}", *argv[6:], "--rect", "10,10,40,30"])
    err = capsys.readouterr().err
    assert rc == 2 and "--rect 10,10,40,30: the model" in err and \
        "was trained on windows of 81 x 59 from the whole frame, letterbox" in err, err
    assert not refused.exists()
    # with --scenario and no MODEL there is no model window to check
    rc = main(["live", "--scenario", "approach", "--normalize", "zscore"])
    assert rc == 2 and "check a MODEL's window" in capsys.readouterr().err


def test_a_model_window_outside_the_frames_is_one_error_line(files, tmp_path, trained,
                                                             capsys):
    path = tmp_path / "cut.npz"
    save_model(trained["model"], path, window=Window(rect=(100, 0, 81, 59)))
    out = tmp_path / "c.jsonl"
    rc = main(["live", str(path), "--source", f"folder:{files['frames']}", "--robot",
               f"jsonl:{out}", "--no-reject-unknown"])
    err = capsys.readouterr().err
    assert rc == 1 and err.strip().splitlines()[-1] == (
        f"vplnet live: error: the model's window does not fit the frames of image folder "
        f"{files['frames']} (81 x 59 pixels): rect=(100, 0, 81, 59) (pixels) reaches "
        "outside the image of 81 x 59 pixels (width x height); robot stopped"), err
    assert {json.loads(x)["type"] for x in out.read_text().splitlines()} == {"stop"}


def test_teach_usage_errors_are_one_line(files, tmp_path, capsys):
    base = ["live", str(files["model"]), "--source", f"folder:{files['frames']}",
            "--no-reject-unknown"]
    cases = [
        (["--teach-every", "5"], "--teach-every needs --teach SET"),
        (["--hold-every", "2"], "--hold-every needs --teach SET"),
        (["--bind", "0.0.0.0"], "--bind is the view's address: it needs --view or --teach"),
        (["--teach", str(tmp_path / "t"), "--teach-classes", "wave"],
         "--teach-classes: classes: 'wave' is not TASK:LABEL"),
        (["--teach", str(tmp_path / "t"), "--teach-classes", "hand:wave"],
         "task 'hand' (of hand:wave) is not known"),
        (["--teach", str(tmp_path / "no" / "t")], "the folder"),
        (["--teach", str(files["frames"])], "is --source"),
        (["--teach", str(files["root"])], "holds an input"),
        (["--teach", str(files["train"] / "images")],
         "the folder holds files but no labels.csv"),
    ]
    for extra, message in cases:
        rc = main([*base, *extra])
        err = capsys.readouterr().err
        assert rc == 2 and message in err and "Traceback" not in err, (extra, err)
    # a set cut with another window than the model's
    from vplnet.data import SetAppender

    other = tmp_path / "other"
    with SetAppender(other, window=Window(rect=(0, 0, 40, 30)), classes=["gesture:left"]):
        pass
    rc = main([*base, "--teach", str(other)])
    err = capsys.readouterr().err
    assert rc == 2 and "window" in err and str(other) in err, err
    rc = main(["live", "--scenario", "approach", "--teach", str(tmp_path / "t")])
    assert rc == 2 and "--teach runs with a MODEL and --source" in capsys.readouterr().err
