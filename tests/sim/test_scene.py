"""The simulated hand camera: the scene compiles, frames have the right size, segmentation
shows the fingertips at the borders, the part between them, the instructor's hand near the
centre; grasp outcomes depend on the offset."""

import numpy as np
import pytest

from vplnet.sim import GESTURES, OBJECTS, HandCameraScene, parse_conditions
from vplnet.sim._grasp import run_grasp


@pytest.fixture(scope="module")
def scene():
    with HandCameraScene() as s:
        yield s


def _centroid(mask):
    ys, xs = np.nonzero(mask)
    return xs.mean(), ys.mean()


def test_frames_have_the_size_asked_for():
    with HandCameraScene(width=100, height=64) as s:
        img = s.render()
        assert img.shape == (64, 100, 3) and img.dtype == np.uint8
        assert s.segmentation().shape == (64, 100)


def test_stretched_fingertips_sit_at_the_image_borders(scene):
    scene.reset()
    seg = scene.segmentation()
    h, w = seg.shape
    cx = []
    for i in range(3):  # the distal link and its tip (the link's end hides the tip ball)
        mask = np.isin(seg, scene.geom_ids(f"f{i}_link3") + scene.geom_ids(f"f{i}_tip"))
        assert mask.sum() > 20, f"fingertip {i} not visible"
        x, y = _centroid(mask)
        cx.append(x)
        if i == 0:  # the lone finger: at the top border, in the middle
            assert y < 0.15 * h and abs(x - w / 2) < 0.1 * w
        else:  # the pair: at the bottom border, towards the corners
            assert y > 0.85 * h and abs(x - w / 2) > 0.25 * w
    assert cx[1] < w / 2 < cx[2]
    # nothing else in the picture: the rest is table (the table's geom id)
    table = scene.geom_ids("table")[0]
    assert np.isin(seg, scene.geom_ids("f") + [table]).all()


@pytest.mark.parametrize("name", list(OBJECTS))
def test_the_part_lies_between_the_fingertips_when_grasped(scene, name):
    out = run_grasp(scene, {"object": name, "dx": 0.0, "dy": 0.0, "yaw_error": 0.0,
                            "pose_yaw": 0.0}, render=False)
    assert out.contacts == 3  # a centred grasp: all three fingers touch the part
    # the view from the stretched hand at grasping height, before closing
    scene.reset()
    scene.place_object(name)
    scene.set_base(0.0, 0.0, scene.grasp_height())
    seg = scene.segmentation()
    part = np.isin(seg, scene.object_geom_ids())
    assert part.sum() > 150
    tips = np.array([_centroid(np.isin(seg, scene.geom_ids(f"f{i}_link3")))
                     for i in range(3)])
    x, y = _centroid(part)
    # inside the triangle of the fingertips (barycentric coordinates all positive)
    a, b, c = tips
    m = np.array([b - a, c - a]).T
    u, v = np.linalg.solve(m, np.array([x, y]) - a)
    assert u > 0 and v > 0 and u + v < 1


@pytest.mark.parametrize("gesture", GESTURES)
def test_the_instructors_hand_is_near_the_centre(scene, gesture):
    scene.reset()
    scene.show_gesture(gesture, np.random.default_rng(0))
    seg = scene.segmentation()
    h, w = seg.shape
    palm = seg == scene.geom_ids("h_palm")[0]
    hand = np.isin(seg, scene.geom_ids("h_"))
    assert hand.mean() > 0.12  # at the training distance the hand fills a good part
    x, y = _centroid(palm)
    assert abs(x - w / 2) < 0.2 * w and abs(y - h / 2) < 0.25 * h


def test_gestures_look_different(scene):
    imgs = {}
    for g in GESTURES:
        scene.reset()
        scene.show_gesture(g, np.random.default_rng(1))
        imgs[g] = scene.render().astype(float).mean(axis=2)
    for a in GESTURES:
        for b in GESTURES:
            if a < b:
                assert np.abs(imgs[a] - imgs[b]).mean() > 2.0, (a, b)


def test_move_base_moves_the_view(scene):
    scene.reset()
    scene.place_object("cube")
    scene.set_base(0.0, 0.0, 0.25)
    x0, _ = _centroid(np.isin(scene.segmentation(), scene.object_geom_ids()))
    scene.move_base(dx=0.02)  # the hand goes right, the part moves left in the picture
    assert scene.base[0] == pytest.approx(0.02, abs=1e-3)
    x1, _ = _centroid(np.isin(scene.segmentation(), scene.object_geom_ids()))
    assert x1 < x0 - 5


def test_a_centred_cube_grasp_is_stable_more_often_than_a_far_off_one(scene):
    # the episodes are deterministic (no random draw); measured over 8 directions
    # (0, 45, ..., 315 deg): centred 8/8 stable; 15 mm off 2/8; 20 mm off 3/8 (2 lost);
    # 26 mm off 1/8 stable (5 lost); 30 mm off 0/8 (vplnet 0.1.0, mujoco 4.0.1).  Here
    # the four directions 0, 90, 180, 270 deg: centred 4/4, 26 mm off 1/4.
    def stable(offset):
        k = 0
        for ang in (0.0, np.pi / 2, np.pi, 3 * np.pi / 2):
            out = scene.grasp("cube", dx=offset * np.cos(ang), dy=offset * np.sin(ang),
                              yaw_error=0.0, pose_yaw=0.0, render=False)
            k += out.label == "stable"
        return k

    assert stable(0.0) >= 3
    assert stable(0.026) <= 2


def test_conditions_parse_and_refuse_bad_values():
    assert parse_conditions("paper") == parse_conditions(None)
    c = parse_conditions("dark-table,light=0.5,lights=2")
    assert (c.table, c.light, c.lights) == (0.12, 0.5, 2)
    for bad, msg in (("fog", "neither a preset"), ("table=2", "table=2.0 should be"),
                     ("lights=x", "lights='x' is not a valid int"),
                     ("colour=red", "unknown key 'colour'")):
        with pytest.raises(ValueError, match=msg):
            parse_conditions(bad)


def test_a_dark_table_changes_the_background(scene):
    scene.reset()
    bright = scene.render().mean()
    with HandCameraScene(conditions="dark-table") as dark:
        assert dark.render().mean() < 0.5 * bright


def test_grasp_draws_its_parameters_and_refuses_unknown_ones(scene):
    a = scene.grasp("nut", np.random.default_rng(4), render=False)
    b = scene.grasp("nut", np.random.default_rng(4), render=False)
    assert a.params == b.params and a.label == b.label and a.slip_mm == b.slip_mm
    assert a.label in ("stable", "semi-stable", "unstable") and a.image is None
    with pytest.raises(TypeError, match="unknown parameters"):
        scene.grasp("nut", offset=0.01)
    with pytest.raises(ValueError, match="object 'wheel' is not one of cube"):
        scene.grasp("wheel")
