"""Commands: gesture directions in the tool frame, limits, the workspace box, grasp configs."""

import json

import numpy as np
import pytest

from vplnet.live import (GESTURE_DIRECTIONS, GraspConfig, GraspPose, MotionController,
                         StabilityPolicy, Twist, Workspace)


def test_each_gesture_moves_along_its_tool_axis():
    c = MotionController(speed=0.02)
    expect = {"left": (0, 0.02, 0), "right": (0, -0.02, 0), "away": (0.02, 0, 0),
              "come": (-0.02, 0, 0), "up": (0, 0, 0.02), "down": (0, 0, -0.02)}
    for g, v in expect.items():
        t = c.command(g, 0.1)
        np.testing.assert_allclose(t.linear, v)
        assert t.angular == (0.0, 0.0, 0.0) and t.frame == "tool"
    assert set(GESTURE_DIRECTIONS) == set(expect)
    assert c.command(None, 0.1) == Twist() and Twist().is_zero


def test_speed_limit_and_step_mode():
    c = MotionController(speed=0.2, speed_limit=0.05)
    np.testing.assert_allclose(c.command("away", 0.1).linear, (0.05, 0, 0))
    assert c.clamped == 1
    s = MotionController(mode="step", step=0.004, speed_limit=0.05)
    np.testing.assert_allclose(s.command("left", 0.2).linear, (0, 0.02, 0))  # 4 mm in 0.2 s
    np.testing.assert_allclose(s.position, (0, 0.004, 0))
    np.testing.assert_allclose(s.command("left", 0.04).linear, (0, 0.05, 0))  # capped


def test_workspace_box_cuts_the_motion_at_its_wall():
    ws = Workspace((-0.1, -0.05, 0.0), (0.1, 0.05, 0.3))
    c = MotionController(speed=0.02, workspace=ws, position=(0, 0.045, 0.1))
    t = c.command("left", 0.5)  # would go 1 cm, only 5 mm are left
    np.testing.assert_allclose(t.linear, (0, 0.01, 0), atol=1e-12)
    np.testing.assert_allclose(c.position, (0, 0.05, 0.1))
    assert c.command("left", 0.5).is_zero  # at the wall: no motion at all
    assert not c.command("right", 0.5).is_zero


def test_workspace_in_a_rotated_tool_frame():
    # tool turned 90 degrees about z: tool x (away) is base y
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    ws = Workspace((-1, -1, -1), (1, 0.01, 1))
    c = MotionController(speed=0.02, workspace=ws, rotation=R)
    t = c.command("away", 1.0)
    np.testing.assert_allclose(t.linear, (0.01, 0, 0), atol=1e-12)
    np.testing.assert_allclose(c.position, (0, 0.01, 0), atol=1e-12)


def test_bad_motion_settings_are_named():
    with pytest.raises(ValueError, match="speed_limit=0"):
        MotionController(speed_limit=0)
    with pytest.raises(ValueError, match="outside the workspace"):
        MotionController(workspace=Workspace((1, 1, 1), (2, 2, 2)))
    with pytest.raises(ValueError, match="six numbers"):
        Workspace.parse("1,2,3")
    with pytest.raises(ValueError, match="not below"):
        Workspace((0, 0, 1), (1, 1, 0))


def test_grasp_config_from_json(tmp_path):
    path = tmp_path / "grasps.json"
    path.write_text(json.dumps({"cube": {"offset": [0.01, 0, 0], "yaw_deg": 30,
                                         "descend": 0.04},
                                "default": {"descend": 0.06}}))
    cfg = GraspConfig.load(path)
    assert cfg.pose("cube").offset == (0.01, 0.0, 0.0) and cfg.pose("cube").yaw_deg == 30
    assert cfg.pose("bolt").descend == 0.06
    path.write_text(json.dumps({"cube": {"offset": [1, 2]}}))
    with pytest.raises(ValueError, match=r"grasps.json: 'cube' offset=\[1, 2\]"):
        GraspConfig.load(path)
    path.write_text(json.dumps({"cube": {"yaw": 3}}))
    with pytest.raises(ValueError, match=r"unknown field\(s\) \['yaw'\]"):
        GraspConfig.load(path)
    with pytest.raises(KeyError, match="no grasp pose for object 'nut'"):
        GraspConfig.from_dict({"cube": {}}).pose("nut")


def test_stability_policy():
    p = StabilityPolicy(max_regrasps=1)
    assert p.decide("stable", 0) == "accept"
    assert p.decide("unstable", 0) == "regrasp"
    assert p.decide("semi-stable", 1) == "abort"
    assert p.decide("", 0) == "regrasp"  # not recognised: try again


def test_a_grasp_file_out_of_range_is_refused(tmp_path):
    path = tmp_path / "grasps.json"
    for bad, message in (({"cube": {"offset": [1e6, 0, 0]}}, r"offset=\[1000000.0, 0, 0\] is "
                                                              "out of range"),
                         ({"cube": {"descend": 3.0}}, r"descend=3.0 should be in \[0, 1\] m"),
                         ({"cube": {"yaw_deg": 1e9}}, r"yaw_deg=1000000000.0 should be in")):
        path.write_text(json.dumps(bad))
        with pytest.raises(ValueError, match=message):
            GraspConfig.load(path)
    # within the sanity bound but not within this workspace: refused at start
    ws = Workspace((-0.1, -0.1, 0.0), (0.1, 0.1, 0.2))
    c = MotionController(workspace=ws, position=(0, 0, 0.1))
    with pytest.raises(ValueError, match="'cube' offset=.* does not fit the workspace"):
        c.check_grasps(GraspConfig.from_dict({"cube": {"offset": [0.5, 0, 0]}}))
    with pytest.raises(ValueError, match="does not fit the workspace"):
        c.check_grasps(GraspConfig.from_dict({"cube": {"descend": 0.5}}))
    c.check_grasps(GraspConfig.from_dict({"cube": {"offset": [0.05, 0, 0], "descend": 0.05}}))


def test_every_grasp_pose_is_cut_to_the_workspace():
    ws = Workspace((-0.1, -0.1, 0.0), (0.1, 0.1, 0.2))
    c = MotionController(workspace=ws, position=(0.08, 0.0, 0.03))
    pose, cut = c.clamp_grasp(GraspPose((0.05, -0.02, 0.0), 10.0, 0.05))
    assert cut and c.clamped == 1
    np.testing.assert_allclose(pose.offset, (0.02, -0.02, 0.0), atol=1e-12)  # to x = 0.1
    assert pose.descend == pytest.approx(0.03) and pose.yaw_deg == 10.0  # to the floor
    np.testing.assert_allclose(c.position, (0.1, -0.02, 0.03))  # the approach point
    inside, cut = c.clamp_grasp(GraspPose((-0.01, 0.0, 0.0), 0.0, 0.01))
    assert not cut and inside == GraspPose((-0.01, 0.0, 0.0), 0.0, 0.01)


def test_the_loop_sends_only_bounded_grasps_and_twists(trained, held_out):
    """A grasp with a 0.9 m offset (within the file's bound) from the middle of a 10 cm box
    reaches the robot cut to the box."""
    import io

    from vplnet.data import Window
    from vplnet.live import ArraySource, Decider, JsonlRobot, LiveLoop

    obj = next(k for k in held_out if k.startswith("object:"))
    frames = held_out[obj][:1] * 8
    buf = io.StringIO()
    ws = Workspace((-0.05, -0.05, -0.05), (0.05, 0.05, 0.05))
    controller = MotionController(workspace=ws, speed_limit=0.05)
    grasps = GraspConfig.from_dict({"default": {"offset": [0.9, -0.9, 0.0], "descend": 0.9}})
    robot = JsonlRobot(stream=buf)
    loop = LiveLoop(Window(), ArraySource(frames), robot,
                    Decider(trained["model"], calibration=trained["calibration"]), controller,
                    grasp_config=grasps)
    with robot:
        loop.run()
    sent = [json.loads(x) for x in buf.getvalue().splitlines()]
    grasp = [x for x in sent if x["type"] == "grasp"]
    assert grasp, sent
    np.testing.assert_allclose(grasp[0]["pose"]["offset"], [0.05, -0.05, 0.0], atol=1e-12)
    assert grasp[0]["pose"]["descend"] == pytest.approx(0.05)


def test_no_twist_leaves_faster_than_the_speed_limit(trained, held_out):
    import io

    from vplnet.data import Window
    from vplnet.live import ArraySource, Decider, JsonlRobot, LiveLoop

    class Reckless(MotionController):
        def command(self, gesture, dt):  # a controller that forgets its own limit
            t = super().command(gesture, dt)
            return t if t.is_zero else Twist(tuple(10 * v for v in t.linear))

    buf = io.StringIO()
    robot = JsonlRobot(stream=buf)
    loop = LiveLoop(Window(), ArraySource(held_out["gesture:right"][:1] * 6), robot,
                    Decider(trained["model"], calibration=trained["calibration"]),
                    Reckless(speed=0.02, speed_limit=0.05))
    with robot:
        loop.run()
    speeds = [np.linalg.norm(json.loads(x)["linear"]) for x in buf.getvalue().splitlines()]
    assert max(speeds) == pytest.approx(0.05)


def test_workspace_with_negative_values_without_equals_sign(tmp_path):
    from vplnet.cli import _build_parser

    args = _build_parser().parse_args(["live", "m.npz", "--source", "folder:x",
                                       "--workspace", "-0.1,-0.1,0,0.1,0.1,0.2"])
    assert args.workspace == "-0.1,-0.1,0,0.1,0.1,0.2"
    args = _build_parser().parse_args(["live", "m.npz", "--workspace", "-.5,-1,-1,1,1,1"])
    assert Workspace.parse(args.workspace).lo == (-0.5, -1.0, -1.0)
