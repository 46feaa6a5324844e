"""Commands: gesture directions in the tool frame, limits, the workspace box, grasp configs."""

import json

import numpy as np
import pytest

from vplnet.live import (GESTURE_DIRECTIONS, GraspConfig, MotionController, StabilityPolicy,
                         Twist, Workspace)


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
