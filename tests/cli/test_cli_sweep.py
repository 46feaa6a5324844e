"""``vplnet sweep``: the results file equals the library's sweep of the same set, a rerun
resumes it, the plot is written, a --config file sets the options; bad usage is exit 2 and
an unreachable scheduler exit 1, each with one line naming what is wrong."""

import json

import pytest

from vplnet import HandCameraClassifier, make_classifier
from vplnet.cli import main
from vplnet.data import make_hand_camera_set
from vplnet.evaluation import SweepResult, sweep

QUICK = ["--quick", "--seed", "4", "--preset", "paper", "--protocol", "stratified",
         "--n-splits", "3",
         "--n-vq", "1-2", "--n-pca", "4", "--n-llm", "10", "--no-baselines", "--n-jobs", "1"]


@pytest.fixture(scope="module")
def library_rows():
    d = make_hand_camera_set(36, 30, random_state=4)
    return sweep(d.X, d.targets, grid={"n_vq": [1, 2], "n_pca": [4], "n_llm": [10]},
                 estimator=HandCameraClassifier(random_state=4), protocol="stratified",
                 n_splits=3, baselines=False, random_state=4).rows


def test_sweep_writes_the_library_rows_then_resumes(tmp_path, capsys, library_rows):
    out, plot = tmp_path / "r.csv", tmp_path / "fig8.png"
    assert main(["sweep", *QUICK, "--out", str(out), "--plot", str(plot)]) == 0
    captured = capsys.readouterr()
    assert SweepResult.from_file(out).rows == library_rows
    assert "[2/2] VPL n_vq=2 n_pca=4 n_llm=10" in captured.err
    table = [line for line in captured.out.splitlines() if line.startswith("*")]
    best = max(library_rows, key=lambda r: r.scene)
    assert len(table) == 2 and f"{100 * best.scene:.1f} %" in table[0]
    assert f"best VPL configuration by scene: N_VQ={best.n_vq}, N_PCA=4" in captured.out
    assert "2 configurations computed" in captured.out
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    assert main(["sweep", *QUICK, "--out", str(out), "--quiet"]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    assert f"0 configurations computed, 2 taken from {out}" in captured.out
    assert SweepResult.from_file(out).rows == library_rows


def test_config_file_sets_the_grid_and_the_command_line_wins(tmp_path, capsys, library_rows):
    cfg = tmp_path / "sweep.toml"
    cfg.write_text('n_vq = [1, 2]\nn_pca = "4"\nn_llm = 10\nprotocol = "stratified"\n'
                   'n_splits = 5\nbaselines = false\nseed = 4\nn_jobs = 1\n'
                   'preset = "paper"\n')
    out = tmp_path / "r.json"
    assert main(["sweep", "--quick", "--config", str(cfg), "--n-splits", "3", "--out",
                 str(out), "--quiet"]) == 0
    assert SweepResult.from_file(out).rows == library_rows
    assert json.loads(out.read_text())["meta"]["n_splits"] == 3


def test_results_of_another_protocol_are_refused(tmp_path, capsys):
    out = tmp_path / "r.csv"
    assert main(["sweep", *QUICK, "--out", str(out), "--quiet"]) == 0
    capsys.readouterr()
    other = [a if a != "stratified" else "loo" for a in QUICK]
    assert main(["sweep", *other, "--out", str(out), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "made on another protocol" in err and "--overwrite" in err
    assert "Traceback" not in err


def test_unreachable_scheduler_exits_1_naming_it(tmp_path, capsys):
    pytest.importorskip("distributed")
    out = tmp_path / "r.csv"
    assert main(["sweep", *QUICK, "--out", str(out), "--scheduler", "tcp://127.0.0.1:9",
                 "--connect-timeout", "0.5"]) == 1
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("vplnet sweep: error: --scheduler: cannot reach the Dask "
                          "scheduler at tcp://127.0.0.1:9 within 0.5 s")
    assert not out.exists()


@pytest.mark.parametrize("extra, message", [
    (["--n-vq", "5-2"], "argument --n-vq: range '5-2' is empty"),
    (["--n-pca", "4,x"], "argument --n-pca: 'x' is not an integer or a range"),
    (["--n-llm", "0"], "argument --n-llm: 0 in '0' should be a positive integer"),
    (["--protocol", "kfold"], "argument --protocol: invalid choice: 'kfold'"),
    (["--scheduler", "localhost"], ("--scheduler localhost: expected an address such as "
                                    "tcp://HOST:PORT")),
    (["--plot", "fig.jpg"], r"--plot fig.jpg: expected a file name ending in .png, .svg"),
    (["--n-splits", "1"], "--n-splits 1: stratified needs at least 2"),
])
def test_bad_usage_exits_2(tmp_path, capsys, extra, message):
    argv = ["sweep", *QUICK, "--out", str(tmp_path / "r.csv"), *extra]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "r.csv").exists()


def test_unwritable_out_and_bad_config_exit_2(tmp_path, capsys):
    assert main(["sweep", *QUICK, "--out", str(tmp_path / "no" / "r.csv")]) == 2
    assert f"--out: results file {tmp_path / 'no' / 'r.csv'}: the folder " \
        f"{tmp_path / 'no'} does not exist" in capsys.readouterr().err
    assert main(["sweep", *QUICK]) == 2
    assert "--out FILE is required" in capsys.readouterr().err
    cfg = tmp_path / "c.json"
    cfg.write_text('{"n_vq": "1-3", "grid_size": 4}')
    assert main(["sweep", "--config", str(cfg), "--out", str(tmp_path / "r.csv")]) == 2
    assert "unknown option 'grid_size'" in capsys.readouterr().err
    cfg.write_text('{"protocol": "kfold"}')
    assert main(["sweep", "--config", str(cfg), "--out", str(tmp_path / "r.csv")]) == 2
    assert f"--config {cfg}: argument --protocol: invalid choice: 'kfold'" \
        in capsys.readouterr().err
    assert main(["sweep", str(tmp_path / "missing"), "--out", str(tmp_path / "r.csv")]) == 2
    assert "does not exist or is not a folder" in capsys.readouterr().err


def test_view_protocol_sweep_scores_the_test_views(coil_six, tmp_path, capsys):
    from vplnet.data import Window, load_image_set
    from vplnet.evaluation import cross_validate_predict, task_report

    # COIL-100 objects 2..7 (tests/conftest.py): the row is compared with the library's
    out = tmp_path / "view.csv"
    assert main(["sweep", str(coil_six), "--columns", "object=object,pose=angle_deg",
                 "--protocol", "view", "--every", "6", "--n-vq", "3", "--n-pca", "4",
                 "--n-llm", "4", "--no-baselines", "--out", str(out), "--quiet"]) == 0
    s = load_image_set(coil_six, columns={"object": "object", "pose": "angle_deg"})
    Y_pred, test = cross_validate_predict(  # the default preset, its grid point
        make_classifier("recommended", n_vq=3, n_pca=4, n_llm=4, random_state=0),
        s.windows(Window()), s.targets,
        protocol="view", poses=s.pose_indices(), every=6)
    expected = task_report(s.targets[test], Y_pred).scene
    rows = {r.n_vq: r for r in SweepResult.from_file(out).rows}
    assert rows[3].scene == pytest.approx(expected, abs=1e-12)
    assert main(["sweep", "--protocol", "view", "--out", str(tmp_path / "s.csv")]) == 2
    assert "synthetic set has no poses" in capsys.readouterr().err


@pytest.mark.parametrize("config, message", [
    ('{"n_vq": "5-2"}', "argument --n-vq: range '5-2' is empty"),
    ('{"n_pca": [4, 0]}', "argument --n-pca: 0 in '4,0' should be a positive integer"),
    ('{"n_jobs": "many"}', "argument --n-jobs:"),
    ('{"baselines": "no"}', "baselines: 'no' should be true or false"),
    ('{"seed": [1]}', "seed: [1] should be a string or a number"),
])
def test_config_values_go_through_the_command_line_parser(tmp_path, capsys, config, message):
    cfg = tmp_path / "c.json"
    cfg.write_text(config)
    assert main(["sweep", "--quick", "--config", str(cfg), "--out", str(tmp_path / "r.csv")]) \
        == 2
    err = capsys.readouterr().err
    assert f"--config {cfg}: {message}" in err and "Traceback" not in err
    assert not (tmp_path / "r.csv").exists()
