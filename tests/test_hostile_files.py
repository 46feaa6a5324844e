"""Hostile image sets and command lines (issue 9, items 5, 9-13, 15, 16): non-regular and
oversize label files and images are refused without blocking, one image reader for every
path, non-UTF-8 class folders refused before training, terminal escapes never printed raw,
classes absent from a fold's training part warned about, sweep ranges bounded, one-line
errors; and the labels.csv reader fuzzed with Hypothesis."""

import csv
import os
import re
import signal
import subprocess
import sys
import time
import warnings

import numpy as np
import pytest
from hostile import bounded, memory_limit, probe
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from PIL import Image

from vplnet import HandCameraClassifier
from vplnet.cli import main
from vplnet.data import Window, load_image_set
from vplnet.evaluation import cross_validate_predict, sweep
from vplnet.io import save_model

FAST = ["--preset", "paper", "--n-vq", "2", "--n-pca", "2", "--n-llm", "2", "--n-jobs", "1"]
ESC = "\x1b[2J\x1b[31m"


def write_png(path, value=128, size=(16, 12)):
    path.parent.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(value)
    Image.fromarray(rng.integers(0, 256, size[::-1], dtype=np.uint8)).save(path)
    return path


def write_set(root, rows, header=("file", "gesture", "object", "stability", "group")):
    """``rows``: (file, gesture, object, stability, group); every file is written."""
    root.mkdir(parents=True, exist_ok=True)
    for i, r in enumerate(rows):
        if not (root / r[0]).exists():
            write_png(root / r[0], value=i)
    with open(root / "labels.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)
    return root


def small_rows(gestures=("left", "right"), objects=("cube", "bolt"), per=4, groups=2):
    rows = []
    for g in gestures:
        rows += [(f"img/{g}{i}.png", g, "", "", f"p{i % groups}") for i in range(per)]
    for o in objects:
        rows += [(f"img/{o}{i}.png", "", o, "stable" if i // groups % 2 else "unstable",
                  f"p{i % groups}") for i in range(per)]
    return rows


def run_python(code, *, timeout=20, memory_mb=2000):
    """``code`` in a fresh interpreter under a memory limit: (rc, out, err), or 'timeout'."""
    try:
        p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           timeout=timeout, preexec_fn=memory_limit(memory_mb))
    except subprocess.TimeoutExpired:
        return "timeout"
    return p.returncode, p.stdout, p.stderr


def one_error_line(err, command):
    lines = err.strip().splitlines()
    assert len(lines) == 1, err[-3000:]
    assert lines[0].startswith(f"vplnet {command}: error: ")
    assert "Traceback" not in err
    return lines[0]


# -- item 5: label files and images that are not regular files ---------------------------


LOAD_SET = """
from vplnet.data import Window, load_image_set
try:
    load_image_set({root!r}, verify={verify}){windows}
    result = "loaded"
except ValueError as e:
    result = "refused: " + str(e)
"""
LABEL_KINDS = {"/dev/zero": "is a character device (a symbolic link to /dev/zero), not a "
                            "regular file",
               "fifo": "is a FIFO (named pipe), not a regular file"}
IMAGE_KINDS = {"fifo": "is a FIFO (named pipe), not a regular file",
               "/dev/zero": "is a character device (a symbolic link to /dev/zero), not a "
                            "regular file",
               "folder": "is a folder; expected an image file"}


@pytest.fixture(scope="module")
def probed(tmp_path_factory):
    """The cases that would hang or exhaust the memory before the fixes, in one probe:
    label files and images that are FIFOs, /dev/zero or folders; train on such a set;
    the sweep's huge range; a sweep results file that is a FIFO."""
    root = tmp_path_factory.mktemp("probe")
    cases, fifos = [], []
    for target in LABEL_KINDS:
        d = write_set(root / f"labels-{target.strip('/').replace('/', '-')}", small_rows())
        (d / "labels.csv").unlink()
        if target == "fifo":
            os.mkfifo(d / "labels.csv")
            fifos.append(str(d / "labels.csv"))
        else:
            (d / "labels.csv").symlink_to("/dev/zero")
            cases.append({"id": "train /dev/zero", "code": (
                "from vplnet.cli import main\n"
                f"result = main(['train', {str(d)!r}, '--out', {str(d / 'm.npz')!r}, "
                "'--preset', 'paper', '--n-vq', '2', '--n-pca', '2', '--n-llm', '2'])")})
        cases.append({"id": f"labels {target}",
                      "code": LOAD_SET.format(root=str(d), verify=True, windows="")})
    rows = small_rows()
    for target in IMAGE_KINDS:
        for verify in (True, False):
            d = write_set(root / f"image-{target.strip('/').replace('/', '-')}-{verify}", rows)
            bad = d / rows[2][0]
            bad.unlink()
            if target == "fifo":
                os.mkfifo(bad)
                fifos.append(str(bad))
            elif target == "/dev/zero":
                bad.symlink_to("/dev/zero")
            else:
                bad.mkdir()
            cases.append({"id": f"image {target} {verify}", "code": LOAD_SET.format(
                root=str(d), verify=verify, windows="" if verify else ".windows(Window())")})
    cases.append({"id": "int_list", "code": (
        "from vplnet.cli.sweep import int_list\n"
        "try:\n    int_list('1-100000000')\n"
        "except Exception as e:\n    result = str(e)\n")})
    cases.append({"id": "sweep range", "code": (
        "from vplnet.cli import main\n"
        f"result = main(['sweep', '--synthetic', '--quick', '--out', {str(root / 'x.csv')!r}, "
        "'--n-vq', '1-100000000'])")})
    results = root / "r.json"
    os.mkfifo(results)
    fifos.append(str(results))
    cases.append({"id": "results fifo", "code": (
        "from vplnet.evaluation import SweepResult\n"
        f"try:\n    SweepResult.from_file({str(results)!r})\n"
        "except ValueError as e:\n    result = str(e)\n")})
    grasps, calibration = root / "grasps.json", root / "calibration.json"
    os.mkfifo(grasps)
    fifos.append(str(grasps))
    calibration.symlink_to("/dev/zero")
    for name, call in (("grasps fifo", f"GraspConfig.load({str(grasps)!r})"),
                       ("calibration /dev/zero", f"Calibration.load({str(calibration)!r})")):
        cases.append({"id": name, "code": (
            "from vplnet.live._commands import GraspConfig\n"
            "from vplnet.live._decision import Calibration\n"
            f"try:\n    {call}\nexcept ValueError as e:\n    result = str(e)\n")})
    for c in cases:
        c["unblock"] = fifos
    return probe(cases)


def ok(r, what):
    assert not r.get("hung"), f"{what} hung"
    assert "error" not in r, f"{what}: {r['error']}"
    return r


@pytest.mark.parametrize("target", LABEL_KINDS)
def test_a_label_file_that_is_not_a_regular_file(probed, target):
    r = ok(probed[f"labels {target}"], f"load_image_set on a {target} labels.csv")
    assert r["result"].startswith("refused: label file ") and "labels.csv" in r["result"]
    assert LABEL_KINDS[target] in r["result"] and r["seconds"] < 1


def test_train_on_a_label_file_linked_to_dev_zero(probed):
    r = ok(probed["train /dev/zero"], "train on a labels.csv linked to /dev/zero")
    assert r["result"] == 1 and r["out"] == ""
    assert "character device" in one_error_line(r["err"], "train")


def test_an_oversize_label_file_is_refused_before_reading(tmp_path):
    root = write_set(tmp_path / "set", small_rows())
    with open(root / "labels.csv", "r+b") as fh:
        fh.truncate(300 * 2**20)  # sparse: nothing is written
    with bounded(1.0, 8):
        with pytest.raises(ValueError, match=r"labels\.csv is 314,572,800 bytes; expected a "
                                             r"label CSV file of at most"):
            load_image_set(root)


@pytest.mark.parametrize("verify", [True, False])
@pytest.mark.parametrize("target", IMAGE_KINDS)
def test_an_image_that_is_not_a_regular_file(probed, target, verify):
    r = ok(probed[f"image {target} {verify}"], f"an image that is a {target}")
    assert r["result"].startswith("refused: "), r["result"]
    assert "line 4 (file 'img/left2.png')" in r["result"] and IMAGE_KINDS[target] in r["result"]
    assert "missing" not in r["result"]


def test_an_image_over_the_pixel_bound_is_refused_before_decoding(tmp_path):
    rows = small_rows()
    root = write_set(tmp_path / "set", rows)
    Image.new("1", (12000, 12000)).save(root / rows[0][0])  # 144 Mpixels, a few KiB
    with bounded(2.0, 32):
        with pytest.raises(ValueError, match=r"12000 x 12000 pixels; expected at most"):
            load_image_set(root)


# -- item 11: the live folder source reads images as training does ------------------------


def test_the_folder_source_names_a_truncated_image(tmp_path):
    from vplnet.live._sources import FolderSource

    write_png(tmp_path / "a.png", 1)
    data = write_png(tmp_path / "b.png", 2, size=(80, 60)).read_bytes()
    (tmp_path / "b.png").write_bytes(data[: len(data) // 2])
    frames = []
    with pytest.raises(OSError, match=r"b\.png: cannot read the image .*truncated"):
        with FolderSource(tmp_path) as source:
            for frame in source:
                frames.append(frame)
    assert len(frames) == 1


def test_the_folder_source_refuses_a_16_bit_image_as_training_does(tmp_path):
    from vplnet.live._sources import FolderSource

    wide = np.full((12, 16), 40000, dtype=np.uint16)
    root = tmp_path / "set"
    root.mkdir()
    Image.fromarray(wide).save(root / "w.png")
    (root / "labels.csv").write_text("file,gesture\nw.png,left\n")
    with pytest.raises(ValueError, match="not 8 bit per channel"):
        load_image_set(root)
    frames = tmp_path / "frames"
    frames.mkdir()
    Image.fromarray(wide).save(frames / "wide.png")
    with pytest.raises(OSError, match=r"wide\.png: cannot read the image .*not 8 bit per "
                                      r"channel"):
        with FolderSource(frames) as source:
            list(source)


# -- item 12: class folders whose names are not UTF-8 ------------------------------------


def _bad_name_set(tmp_path):
    root = tmp_path / "folders"
    for name in (b"left", b"caf\xe9"):
        d = os.path.join(os.fsencode(root), name)
        os.makedirs(d)
        for i in range(4):
            write_png(tmp_path / "tmp.png", value=i)
            os.replace(tmp_path / "tmp.png", os.path.join(d, b"%d.png" % i))
    return root


def test_a_class_folder_that_is_not_utf8_is_refused_before_training(tmp_path, capsys):
    root = _bad_name_set(tmp_path)
    with pytest.raises(ValueError, match=r"class folder b'caf\\xe9' is not valid UTF-8"):
        load_image_set(root, layout="folders")
    s = load_image_set(root, layout="folders", skip_bad=True)
    assert sorted(set(s.targets[:, 0])) == ["left"] and s.n_skipped == 1
    t0 = time.perf_counter()
    assert main(["train", str(root), "--layout", "folders", "--out",
                 str(tmp_path / "m.npz"), *FAST[:8]]) == 1
    assert time.perf_counter() - t0 < 5
    line = one_error_line(capsys.readouterr().err, "train")
    assert "b'caf\\xe9'" in line and "UTF-8" in line
    assert not (tmp_path / "m.npz").exists()


# -- item 13: escape sequences from names are never printed raw ---------------------------


@pytest.fixture(scope="module")
def escape_model(tmp_path_factory):
    """A model whose classes carry terminal escapes, and an image to predict."""
    root = tmp_path_factory.mktemp("esc")
    rng = np.random.default_rng(0)
    window = Window(size=(8, 6))
    rows = [["left" + ESC, "", ""], ["right", "", ""], ["", "cube\x07", "stable\x1b[0m"],
            ["", "bolt", "unstable"]]
    X = np.vstack([rng.normal(i, 0.1, (6, 48)) for i in range(len(rows))])
    Y = np.array([r for r in rows for _ in range(6)], dtype=object)
    clf = HandCameraClassifier(n_vq=2, n_pca=2, n_llm=2, random_state=0).fit(X, Y)
    path = save_model(clf, root / "m.npz", window=window)
    write_png(root / "a.png")
    return path, root / "a.png"


def assert_no_raw_controls(text):
    bad = sorted({c for c in text if not c.isprintable() and c != "\n"})
    assert not bad, f"raw control characters {bad!r} in {text[-500:]!r}"


def test_inspect_escapes_class_names(escape_model, capsys):
    assert main(["inspect", str(escape_model[0])]) == 0
    out = capsys.readouterr().out
    assert_no_raw_controls(out)
    assert "left\\x1b[2J\\x1b[31m" in out and "cube\\x07" in out and "stable\\x1b[0m" in out


def test_predict_escapes_labels_and_file_names(escape_model, tmp_path, capsys):
    model, image = escape_model
    odd = tmp_path / "frame\x1b[1A.png"
    odd.write_bytes(image.read_bytes())
    assert main(["predict", str(model), str(odd)]) == 0
    out = capsys.readouterr().out
    assert_no_raw_controls(out)
    assert "frame\\x1b[1A.png" in out


def test_evaluate_escapes_class_names_and_errors(tmp_path, capsys):
    rows = small_rows(gestures=("left" + ESC, "right"), objects=("cube\x1b]0;x\x07",))
    root = write_set(tmp_path / "set", rows)
    assert main(["evaluate", str(root), "--protocol", "stratified", "--n-splits", "2",
                 "--per-class", *FAST]) == 0
    captured = capsys.readouterr()
    assert_no_raw_controls(captured.out + captured.err)
    assert "gesture:left\\x1b[2J\\x1b[31m" in captured.out
    # an error message naming a file from the CSV
    with open(root / "labels.csv", "a", newline="") as fh:
        csv.writer(fh).writerow(["gone\x1b[2K.png", "left", "", "", "p0"])
    assert main(["evaluate", str(root), *FAST]) == 1
    err = capsys.readouterr().err
    assert_no_raw_controls(err)
    assert "gone\\x1b[2K.png" in one_error_line(err, "evaluate")


# -- item 15: a class absent from a fold's training part ---------------------------------


def lonely_set(tmp_path):
    rows = small_rows(groups=2)
    rows.append(("img/lonely.png", "", "lonely", "stable", "p1"))  # in group p1 only
    return write_set(tmp_path / "set", rows), rows


def test_cross_validation_warns_once_per_absent_class_and_fold(tmp_path):
    from vplnet.evaluation import AbsentClassWarning

    root, _ = lonely_set(tmp_path)
    s = load_image_set(root)
    X = s.windows(Window(size=(8, 6)))
    with pytest.warns(AbsentClassWarning) as record:
        cross_validate_predict(HandCameraClassifier(2, 2, 2, random_state=0), X, s.targets,
                               protocol="group", n_splits=2, groups=s.groups)
    messages = [str(w.message) for w in record if w.category is AbsentClassWarning]
    assert len(messages) == 1, messages
    assert re.search(r"^group fold [12] of 2: class 'object:lonely' has 1 test window ",
                     messages[0]), messages[0]
    assert "1 test window" in messages[0] and "np.str_" not in messages[0]
    with warnings.catch_warnings():
        warnings.simplefilter("error", AbsentClassWarning)  # none where every class trains
        keep = s.targets[:, 1] != "lonely"
        cross_validate_predict(HandCameraClassifier(2, 2, 2, random_state=0), X[keep],
                               s.targets[keep], protocol="group", n_splits=2,
                               groups=s.groups[keep])


def test_sweep_warns_about_absent_classes(tmp_path):
    from vplnet.evaluation import AbsentClassWarning

    root, _ = lonely_set(tmp_path)
    s = load_image_set(root)
    X = s.windows(Window(size=(8, 6)))
    with pytest.warns(AbsentClassWarning, match=r"group fold [12] of 2: class 'object:lonely'"):
        sweep(X, s.targets, grid={"n_vq": [1, 2], "n_pca": [2], "n_llm": [2]},
              protocol="group", n_splits=2, groups=s.groups, baselines=False)


def test_evaluate_prints_the_warning_once_per_class_and_fold(tmp_path, capsys):
    root, _ = lonely_set(tmp_path)
    assert main(["evaluate", str(root), "--protocol", "group", "--n-splits", "2",
                 *FAST]) == 0
    err = capsys.readouterr().err
    lines = [x for x in err.splitlines() if "lonely" in x]
    assert len(lines) == 1, err
    assert re.match(r"vplnet evaluate: warning: group fold [12] of 2: class "
                    r"'object:lonely' has 1 test window but none", lines[0]), lines[0]
    assert "Warning" not in err and "warnings.warn" not in err


def test_report_prints_the_warning_once_per_class_and_fold(tmp_path, capsys):
    root, _ = lonely_set(tmp_path)
    assert main(["report", str(root), "--out", str(tmp_path / "r.html"), "--protocol",
                 "group", "--n-splits", "2", "--no-baselines", *FAST]) == 0
    err = capsys.readouterr().err
    lines = [x for x in err.splitlines() if "lonely" in x]
    assert len(lines) == 1, err  # the VPL and plain PCA run the same folds: said once
    assert re.match(r"vplnet report: warning: group fold [12] of 2: class 'object:lonely'",
                    lines[0]), lines[0]


# -- item 16: messages --------------------------------------------------------------------


def test_a_bad_byte_is_reported_on_its_own_line(tmp_path):
    root = write_set(tmp_path / "set", small_rows())
    text = (root / "labels.csv").read_bytes().split(b"\n")
    text[2] = text[2].replace(b"left", b"l\xffft")
    (root / "labels.csv").write_bytes(b"\n".join(text))
    with pytest.raises(ValueError, match=r"labels\.csv line 3: not UTF-8 text \(byte 0xff"):
        load_image_set(root)
    text[1] = text[1].replace(b"img", b"\xe9mg")
    (root / "labels.csv").write_bytes(b"\n".join(text))
    with pytest.raises(ValueError, match=r"labels\.csv line 2: not UTF-8 text"):
        load_image_set(root)


def test_messages_show_class_names_not_numpy_reprs(tmp_path):
    root, _ = lonely_set(tmp_path)
    s = load_image_set(root)
    with pytest.raises(ValueError) as info:
        cross_validate_predict(HandCameraClassifier(2, 2, 2), s.windows(Window((8, 6))),
                               s.targets, protocol="stratified", n_splits=2)
    assert "'object:lonely' (1)" in str(info.value) and "np.str_" not in str(info.value)


def test_a_folder_in_the_file_column_is_not_called_missing(tmp_path):
    rows = small_rows()
    root = write_set(tmp_path / "set", rows)
    (root / "img" / "sub").mkdir()
    with open(root / "labels.csv", "a", newline="") as fh:
        csv.writer(fh).writerow(["img/sub", "left", "", "", "p0"])
    with pytest.raises(ValueError, match=r"line \d+ \(file 'img/sub'\): is a folder; "
                                         r"expected an image file"):
        load_image_set(root)
    s = load_image_set(root, skip_bad=True)
    assert s.skipped[0].reason == "is a folder; expected an image file"


def test_joblib_workers_die_with_a_killed_parent():
    """A process that ran folds on joblib workers is SIGKILLed: its workers exit within
    a few seconds (loky's own idle timeout would keep them 300 s)."""
    code = """
import os, sys
import numpy as np
from vplnet.evaluation._workers import workers_die_with_parent
from joblib import Parallel, delayed
with workers_die_with_parent():
    pids = Parallel(n_jobs=2)(delayed(os.getpid)() for _ in range(8))
print(" ".join(str(p) for p in sorted(set(pids))), flush=True)
import time; time.sleep(60)
"""
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        pids = [int(x) for x in p.stdout.readline().split()]
        assert pids and p.pid not in pids
        for pid in pids:
            os.kill(pid, 0)  # alive while the parent lives
        p.send_signal(signal.SIGKILL)
        p.wait(10)
        deadline = time.monotonic() + 10
        alive = pids
        while alive and time.monotonic() < deadline:
            time.sleep(0.2)
            alive = [pid for pid in alive if _alive(pid)]
        assert not alive, f"workers {alive} outlived their killed parent"
    finally:
        p.kill()
        p.stdout.close()


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie waiting for init to reap it is gone
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


# -- items 9 and 10: sweep ranges, schedulers and configs ---------------------------------


def test_a_huge_sweep_range_is_refused_at_once(probed):
    # in the probe: the quadratic de-duplication this guards against runs for hours
    r = ok(probed["int_list"], "int_list('1-100000000')")
    assert "range '1-100000000' has 100000000 values; expected at most" in r["result"]
    assert r["seconds"] < 0.1
    r = ok(probed["sweep range"], "vplnet sweep --n-vq 1-100000000")
    assert r["result"] == 2 and "100000000 values" in r["err"] and r["seconds"] < 2


def test_int_list_deduplicates_in_linear_time():
    from vplnet.cli.sweep import int_list

    text = ",".join(["1-1000"] * 50 + [str(v) for v in range(1000, 0, -1)])
    t0 = time.perf_counter()
    assert int_list(text) == list(range(1, 1001))
    assert time.perf_counter() - t0 < 0.2
    assert int_list("4,6,4,1-3,2") == [4, 6, 1, 2, 3]


def test_a_scheduler_that_is_not_a_dask_address(tmp_path):
    addresses = ["http://x", "ftp://host:1", "tcp//host", "tcp://"]
    # one interpreter that exits normally: a Client that failed to start complained (and
    # hung) at exit
    code = ("import sys, time\nfrom vplnet.cli import main\n"
            + "".join(f"t0 = time.perf_counter(); rc = main(['sweep', '--synthetic', "
                      f"'--quick', '--out', {str(tmp_path / 's.csv')!r}, '--scheduler', "
                      f"{a!r}]); print(rc, round(time.perf_counter() - t0, 2))\n"
                      for a in addresses))
    t0 = time.perf_counter()
    result = run_python(code, timeout=60)
    assert result != "timeout"
    rc, out, err = result
    assert rc == 0 and time.perf_counter() - t0 < 20
    assert [line.split()[0] for line in out.splitlines()] == ["2"] * len(addresses)
    assert all(float(line.split()[1]) < 1 for line in out.splitlines())
    lines = err.strip().splitlines()
    assert len(lines) == len(addresses), err[-3000:]
    for a, line in zip(addresses, lines):
        assert line.startswith(f"vplnet sweep: error: --scheduler {a}: expected an address "
                               "such as tcp://HOST:PORT")
    assert "__del__" not in err and "Exception ignored" not in err


def test_a_deeply_nested_sweep_config(tmp_path, capsys):
    cfg = tmp_path / "c.json"
    cfg.write_text('{"n_vq": ' + "[" * 100_000 + "]" * 100_000 + "}")
    assert main(["sweep", "--synthetic", "--out", str(tmp_path / "s.csv"), "--config",
                 str(cfg)]) == 2
    line = one_error_line(capsys.readouterr().err, "sweep")
    assert "c.json" in line and "nests" in line


def test_a_deeply_nested_sweep_results_file(tmp_path):
    from vplnet.evaluation import SweepResult

    path = tmp_path / "r.json"
    path.write_text('{"format": "vplnet-sweep", "rows": ' + "[" * 100_000
                    + "]" * 100_000 + "}")
    with pytest.raises(ValueError, match=r"r\.json.*nests"):
        SweepResult.from_file(path)


@pytest.mark.parametrize("case, kind", [
    ("grasps fifo", "is a FIFO (named pipe), not a regular file"),
    ("calibration /dev/zero", "is a character device (a symbolic link to /dev/zero)")])
def test_live_grasp_and_calibration_files_that_are_not_regular(probed, case, kind):
    r = ok(probed[case], case)
    assert kind in r["result"] and r["seconds"] < 1


def test_an_oversize_sweep_results_file_is_refused_before_reading(tmp_path):
    from vplnet.evaluation import SweepResult
    from vplnet.report._build import read_sweep

    path = tmp_path / "r.csv"
    with open(path, "wb") as fh:
        fh.truncate(300 * 2**20)  # sparse: nothing is written
    with bounded(1.0, 8):
        for read in (SweepResult.from_file, read_sweep):
            with pytest.raises(ValueError, match=r"r\.csv is 314,572,800 bytes; expected a "
                                                 r"sweep results file of at most"):
                read(path)


def test_a_sweep_results_file_that_is_a_fifo(probed):
    r = ok(probed["results fifo"], "reading a FIFO as sweep results")
    assert "is a FIFO (named pipe), not a regular file" in r["result"]


# -- Hypothesis: any labels.csv loads or raises ValueError naming it ----------------------


@pytest.fixture(scope="module")
def fuzz_set(tmp_path_factory):
    root = tmp_path_factory.mktemp("fuzzset")
    for name in ("a.png", "b.png", "img/c.png"):
        write_png(root / name)
    return root


FUZZ = settings(max_examples=200, deadline=2000, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])
TOKENS = st.sampled_from(["file", "gesture", "object", "stability", "group", "pose",
                          "a.png", "b.png", "img/c.png", "img", "..", "/etc/passwd",
                          "missing.png", "left", "right", "cube", "stable", "unstable",
                          "semi-stable", "p0", "0", "90", "nan", "inf", "-1e308", ",", ",",
                          ",", "\n", "\n", "\r\n", '"', '""', " ", "\x00", "\ufeff", "\x1b",
                          "é", "\udcff"])


def check_labels(root, data):
    (root / "labels.csv").write_bytes(data)
    with bounded(2.0, 64):
        try:
            s = load_image_set(root)
        except ValueError as e:
            assert "labels.csv" in str(e) or str(root) in str(e), str(e)
            return
    assert len(s) >= 1 and s.targets.shape == (len(s), 3)


@FUZZ
@given(data=st.binary(max_size=2048))
def test_fuzz_labels_csv_bytes(fuzz_set, data):
    check_labels(fuzz_set, data)


@FUZZ
@given(parts=st.lists(TOKENS, max_size=60))
def test_fuzz_labels_csv_text(fuzz_set, parts):
    text = "".join(parts)
    header = "file,gesture,object,stability,group,pose\n"
    check_labels(fuzz_set, (header + text).encode("utf-8", "surrogateescape"))
