"""The live loop on the simulated hand camera: source, robot, and the approach scenario."""

import pytest

from vplnet.live import Twist


@pytest.fixture(scope="module")
def scene():
    sim = pytest.importorskip("vplnet.sim")
    try:
        s = sim.HandCameraScene()
    except sim.SimUnavailable as exc:
        pytest.skip(f"no simulator here: {exc}")
    yield s
    s.close()


def test_sim_robot_moves_the_hand_base_in_the_tool_frame(scene):
    from vplnet.live._sim import SimRobot

    scene.reset()
    scene.set_base(0.0, 0.0, 0.40)
    robot = SimRobot(scene)
    with robot:
        for _ in range(10):  # 0.02 m/s away from the user for 10 x 0.05 s: 10 mm along +y
            robot.send(Twist((0.02, 0.0, 0.0)), 0.05)
        scene.step(0.2)
        x, y, z, _ = scene.base
        assert abs(y - 0.010) < 0.001 and abs(x) < 0.0005 and abs(z - 0.40) < 0.001
        robot.send(Twist((0.0, 0.02, 0.0)), 0.25)  # the user's left: world -x
        scene.step(0.2)
        assert abs(scene.base[0] + 0.005) < 0.001
    assert len(robot.path) == 11 and robot.last_command.is_zero  # stopped on exit


def test_sim_source_runs_on_the_simulated_clock(scene):
    from vplnet.live._sim import SimSource

    calls = []

    def before(k, t_s):
        calls.append((k, round(t_s, 6)))
        return False if k == 3 else None

    before.reason = "the instructor left"
    src = SimSource(scene, frame_period=0.05, before_frame=before)
    with src:
        frames = list(src)
    assert [f.t_ns for f in frames] == [0, 50_000_000, 100_000_000]
    assert frames[0].image.shape == (scene.height, scene.width, 3)
    assert calls == [(0, 0.0), (1, 0.05), (2, 0.1), (3, 0.15)]
    assert src.end_reason == "the instructor left"


_scenarios = {}  # the approach test's model and report, for the recording tests after it


@pytest.mark.slow
def test_approach_scenario_reaches_and_grasps_without_motion_without_a_gesture(scene):
    from vplnet.live._scenario import run_approach, train_scenario_model

    # a smaller model than the command line's (120 gestures, 30 grasps, 24 empty views):
    # measured, 3 episodes each for seeds 0, 1, 2: success 3/3, 3/3, 1/3; never a motion
    # without a gesture; wrong-direction motions 2-8 % of all motions
    model, window, cal = train_scenario_model(n_gestures=120, n_grasps=30, n_none=24, seed=0)
    report = run_approach(model, window, cal, episodes=2, seed=0)
    s = report.summary()
    _scenarios["approach"] = (model, window, cal, report)
    assert s["episodes"] == 2 and s["motions_without_gesture"] == 0
    assert s["success_rate"] >= 0.5
    assert s["motions_wrong_direction"] <= 0.15 * s["motions"]
    for e in report.episodes:
        assert e["grasps"] == len(e["outcomes"]) and e["motions"] > 20  # it did travel
        if e["success"]:
            assert e["outcomes"][-1] in ("stable", "semi-stable") and e["final_error_mm"] < 12


@pytest.mark.slow
def test_a_recorded_scenario_holds_every_episode_on_one_increasing_clock(scene, tmp_path):
    import itertools
    import json
    import warnings

    import numpy as np

    from vplnet.cli import main
    from vplnet.data import read_bag_frames
    from vplnet.io import save_model
    from vplnet.live import McapRecorder, calibration_path
    from vplnet.live._scenario import run_approach, train_scenario_model

    if "approach" not in _scenarios:  # run alone: train the same model
        model, window, cal = train_scenario_model(n_gestures=120, n_grasps=30, n_none=24,
                                                  seed=0)
        _scenarios["approach"] = (model, window, cal, run_approach(model, window, cal,
                                                                   episodes=2, seed=0))
    model, window, cal, unrecorded = _scenarios["approach"]
    run = tmp_path / "approach.mcap"
    with McapRecorder(run) as rec:
        report = run_approach(model, window, cal, episodes=2, seed=0, recorder=rec)
    # recording changes nothing of what the episodes do
    assert report.episodes == unrecorded.episodes

    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(run, "rb") as fh:
        msgs = [(c.topic, m) for _, c, _, m in make_reader(
            fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages()]
    status = [json.loads(m.data) for t, m in msgs if t == "/vplnet/run_status"]
    assert sum(t == "/vplnet/config" for t, _ in msgs) == 1
    assert [e["run"] for e in status if e["event"] == "run"] == [2]
    episodes = [e for e in status if e["event"] == "episode"]
    assert [(e["episode"], e["object"], e["success"], e["outcomes"]) for e in episodes] == \
        [(i + 1, e["object"], e["success"], e["outcomes"]) for i, e in enumerate(
            report.episodes)]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a complete file
        frames = list(read_bag_frames(run, "/vplnet/camera/compressed"))
    stamps = [f.stamp_ns for f in frames]
    assert len(frames) == rec.messages["/vplnet/camera/compressed"] > 100
    assert all(b > a for a, b in itertools.pairwise(stamps))
    # the simulated clock: 1/30 s between the frames of an episode
    gaps = np.diff(stamps)
    assert np.median(gaps) == pytest.approx(1e9 / 30, abs=1)

    # and through the command line, with the model from a file
    path = tmp_path / "approach.npz"
    save_model(model, path, window=window)
    cal.save(calibration_path(path))
    out = tmp_path / "cli.mcap"
    assert main(["live", str(path), "--scenario", "approach", "--episodes", "1",
                 "--record", str(out)]) == 0
    with open(out, "rb") as fh:
        (config,) = [json.loads(m.data) for _, c, _, m in make_reader(
            fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages()
            if c.topic == "/vplnet/config"]
    assert config["scenario"] == {"name": "approach", "episodes": 1, "seed": 0}
    assert config["model_file"] == str(path) and len(config["model_sha256"]) == 64
