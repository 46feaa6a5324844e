"""The ``vplnet`` command line: the demo runs and prints the paper's table; bad usage is
exit 2 with a message, a failed run exit 1, never a traceback."""

import argparse
import re

import numpy as np
import pytest

from vplnet.cli import _common, _types, demo, main


@pytest.fixture(autouse=True)
def _private_cache(tmp_path, monkeypatch):
    """The demo caches its simulated set: never in the real user cache from the tests."""
    monkeypatch.setenv("VPLNET_CACHE_DIR", str(tmp_path / "vplnet-cache"))


@pytest.fixture(scope="module")
def demo_tables():
    """The demo's leave-one-out table computed once per set and rows, for the demo runs of
    this module: the first run of ``demo --quick --seed 3`` computes it (the real
    ``paper_table``), the plot test's runs of the same set take its rows and pay for their
    plots only.  Returns the tables computed, by key."""
    import hashlib

    real, tables = demo.paper_table, {}

    def paper_table_once(X, Y, *, estimators, **kwargs):
        estimators = list(estimators)
        key = (hashlib.sha256(np.ascontiguousarray(X).tobytes()).hexdigest(),
               "|".join(map(str, np.asarray(Y).ravel())), repr(estimators))
        if key not in tables:
            tables[key] = real(X, Y, estimators=estimators, **kwargs)
        return tables[key]

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(demo, "paper_table", paper_table_once)
        yield tables


def test_demo_quick_prints_the_table_next_to_the_papers_numbers(capsys, demo_tables):
    # the simulated default scenario is tested in tests/sim/test_generate.py
    assert main(["demo", "--quick", "--scene", "synthetic", "--seed", "3"]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    vpl = next(line for line in lines if line.startswith("VPL (N_VQ=12 N_PCA=8 N_LLM=20)"))
    pca = next(line for line in lines if line.startswith("plain PCA (N_VQ=1 N_PCA=8 N_LLM=20)"))
    # ours, then the paper's: gesture + object, then stability
    rates = re.findall(r"(\d+(?:\.\d)?) %", vpl)
    assert rates[1] == "91" and rates[3] == "84"
    rates_pca = re.findall(r"(\d+(?:\.\d)?) %", pca)
    assert rates_pca[1] == "86" and rates_pca[3] == "78"
    for ours in (rates[0], rates[2], rates_pca[0], rates_pca[2]):
        assert 0.0 <= float(ours) <= 100.0
    # the recommended configuration and its N_VQ = 1, beside the paper's VPL and plain PCA
    rec = next(line for line in lines if line.startswith("VPL, recommended (N_VQ=12 N_PCA=32"))
    rec1 = next(line for line in lines
                if line.startswith("plain PCA, recommended (N_VQ=1 N_PCA=32"))
    assert re.findall(r"(\d+(?:\.\d)?) %", rec)[1] == "91"
    assert re.findall(r"(\d+(?:\.\d)?) %", rec1)[1] == "86"
    assert "66 windows of 81 x 59 pixels" in out and "seed 3" in out
    assert "VPL: HandCameraClassifier: features raw, N_VQ=12, N_PCA=8, N_LLM=20" in out
    assert ("VPL, recommended: HandCameraClassifier: features hog:power=0.5, N_VQ=12, "
            "N_PCA=32, N_LLM=3, soft LLM, cells by soft") in out
    assert re.search(r"wall time: \d+\.\d s", out)


def test_demo_plot_writes_the_sweep_figure(tmp_path, monkeypatch, capsys, demo_tables):
    monkeypatch.setattr(demo, "FIG8_GRID", {"n_vq": [1, 2], "n_pca": [4]})  # a small grid
    # the set and table of the test above (demo_tables: computed there, or by the first
    # run here when this test runs alone); the default --n-jobs (two workers), then one
    for name, magic, jobs in (("fig8.png", b"\x89PNG\r\n\x1a\n", []),
                              ("fig8.svg", b"<?xml", ["--n-jobs", "1"])):
        path = tmp_path / name
        assert main(["demo", "--quick", "--scene", "synthetic", "--seed", "3", *jobs,
                     "--plot", str(path)]) == 0
        out = capsys.readouterr().out
        assert path.read_bytes().startswith(magic)
        assert re.search(rf"  Fig\. 8: {re.escape(str(path))} \(stratified 5-fold sweep, "
                         r"\d+\.\d s\)", out)
        assert "VPL (N_VQ=12 N_PCA=8 N_LLM=20)" in out  # the table, then the plot's line
    assert len(demo_tables) == 1  # one set, one table
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig8.png", "fig8.svg"]  # no temporary
    # a format it cannot write is bad usage, refused before any work
    assert main(["demo", "--quick", "--plot", str(tmp_path / "fig8.gif")]) == 2
    assert "--plot" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig8.png", "fig8.svg"]


def test_demo_stability_folds_equal_the_full_leave_one_out(seed):
    from vplnet import make_classifier
    from vplnet.cli.demo import _stability_loo
    from vplnet.data import make_hand_camera_set
    from vplnet.evaluation import leave_one_out_predict
    from vplnet.nets import stability_accuracy

    d = make_hand_camera_set(12, 15, random_state=seed)
    est = make_classifier("paper", n_vq=3, n_pca=3, n_llm=3, random_state=seed)
    full = stability_accuracy(d.targets, leave_one_out_predict(est, d.X, d.targets))
    assert _stability_loo(est, d.X, d.targets, 1, lambda n: None) == full


def test_help_exits_0(capsys):
    assert main(["--help"]) == 0
    assert "demo" in capsys.readouterr().out
    assert main(["demo", "--help"]) == 0
    out = capsys.readouterr().out
    assert "--seed" in out and "--n-jobs" in out and "--quick" in out
    assert "VPL 91 % / 84 %" in " ".join(out.split()) and "%%" not in out


def test_version(capsys):
    assert main(["--version"]) == 0
    assert re.match(r"vplnet \d+\.\d+\.\d+", capsys.readouterr().out)


@pytest.mark.parametrize(
    "argv, message",
    [
        ([], "required: COMMAND"),
        (["fly"], "invalid choice: 'fly'"),
        (["demo", "--seed", "x"], "argument --seed: 'x' is not an integer"),
        (["demo", "--seed", "-1"], "argument --seed: -1 should be in [0, 2**32)"),
        (["demo", "--seed"], "argument --seed: expected one argument"),
        (["demo", "--n-jobs", "0"], "argument --n-jobs: 0 should be a positive number"),
        (["demo", "--n-jobs", "two"], "argument --n-jobs: 'two' is not an integer"),
        (["demo", "--fast"], "unrecognized arguments: --fast"),
    ],
)
def test_bad_usage_is_exit_2_with_a_message(capsys, argv, message):
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert message in captured.err
    # one line, the usage block left to --help (issue 20)
    assert len(captured.err.strip().splitlines()) == 1 and "usage:" not in captured.err
    assert captured.err.strip().endswith(" --help)")
    assert "Traceback" not in captured.err + captured.out


def test_a_failed_run_is_exit_1_with_one_line(capsys, monkeypatch):
    def broken(*args, **kwargs):
        raise RuntimeError("the classifier fell over")

    monkeypatch.setattr(demo, "paper_table", broken)  # the demo's own binding
    monkeypatch.delenv("VPLNET_TRACEBACK", raising=False)
    assert main(["demo", "--quick", "--scene", "synthetic"]) == 1
    err = capsys.readouterr().err
    assert "vplnet demo: error: RuntimeError: the classifier fell over" in err
    assert "Traceback" not in err


@pytest.mark.parametrize("parse, text, value_or_error", [
    (_types.seed, "7", 7), (_types.seed, "x", "'x' is not an integer; give a seed such as 0"),
    (_types.n_jobs, "-1", -1),
    (_types.n_jobs, "0", "0 should be a positive number of processes, or -1 for all cores"),
    (_types.positive, "0", "0 should be a positive integer"),
    (_types.count, "0", 0), (_types.count, "-1", "-1 should be 0 or more"),
    (_types.positive_float, "0", "0.0 should be > 0"),
    (_types.non_negative_float, "0", 0.0),
    (_types.non_negative_float, "nan", "nan should be >= 0"),
    (_types.seconds, "x", "'x' is not a number of seconds"),
    (_types.seconds, "-2", "-2.0 should be a positive number of seconds"),
    (_types.port, "65536", "65536 should be in [0, 65535] (0: any free port)"),
    (_types.port, "0", 0),
    (_types.frame_size, "162x118", (162, 118)),
    (_types.frame_size, "162", "'162' is not WIDTHxHEIGHT; write e.g. 162x118"),
    (_types.frame_size, "20x20",
     "'20x20': width and height should be in [32, 1024], e.g. 162x118"),
    (_types.class_names, " five, fist ,", ["five", "fist"]),
    (_types.class_names, ",", "',' names no class; write e.g. five,fist,V"),
    (_types.int_list, "1-3,2,8", [1, 2, 3, 8]),
    (_types.columns, "group=subject", {"group": "subject"}),
])
def test_the_argument_types(parse, text, value_or_error):
    if isinstance(value_or_error, str):
        with pytest.raises(argparse.ArgumentTypeError) as exc:
            parse(text)
        assert str(exc.value) == value_or_error
    else:
        assert parse(text) == value_or_error


def test_a_scheduler_address_is_checked():
    assert _common.scheduler_address("tcp://host:8786") == "tcp://host:8786"
    with pytest.raises(_common.UsageError, match=r"--scheduler host:8786: expected an address"):
        _common.scheduler_address("host:8786")


def test_reword_writes_a_parameter_as_its_option():
    assert _common.reword("spec='webcam' is not known", "spec", "--source") == \
        "--source 'webcam' is not known"
    assert _common.reword("max_frames=4 reached", "max_frames", "--max-frames") == \
        "--max-frames 4 reached"
    assert _common.reword("inspec=1; spec=2", "spec", "--s") == "inspec=1; --s 2"
    assert _common.reword("nothing to do", "spec", "--s") == "nothing to do"


def _args(**kw):
    base = {"dataset": None, "layout": "csv", "columns": None, "quick": True,
            "synthetic": False, "seed": 4}
    return argparse.Namespace(**{**base, **kw})


def test_the_synthetic_set_or_dataset_loader(tmp_path):
    got = _common.load_set_or_synthetic(_args())
    n = _common.QUICK_SET["n_gestures"] + _common.QUICK_SET["n_grasps"]
    assert got.X.shape == (n, 59 * 81) and got.targets.shape == (n, 3)
    assert got.groups is None and got.poses is None and len(got.data) == n
    assert got.name == "synthetic set, seed 4"
    assert got.source == "built-in synthetic set (36 gestures, 30 grasps, seed 4)"
    assert got.summary == "the synthetic set (36 gestures + 30 grasps, seed 4)"
    for kw, protocol, message in [
        ({"columns": {"group": "g"}}, None, "--layout and --columns apply to a DATASET"),
        ({"layout": "folders"}, None, "--layout and --columns apply to a DATASET"),
        ({}, "view", "--protocol view: the synthetic set has no poses"),
        ({}, "group", "--protocol group: the synthetic set has no groups"),
        ({"dataset": str(tmp_path), "synthetic": True}, None,
         f"give DATASET ({tmp_path}) or --synthetic, not both"),
        ({"dataset": str(tmp_path)}, None,
         "--quick applies to the built-in synthetic set, not to a DATASET"),
        ({"dataset": str(tmp_path / "missing"), "quick": False}, None,
         "does not exist or is not a folder"),
    ]:
        with pytest.raises(_common.UsageError, match=re.escape(message)):
            _common.load_set_or_synthetic(_args(**kw), protocol=protocol)
