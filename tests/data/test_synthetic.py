"""The built-in synthetic hand-camera set: layout, balance, determinism, scene content."""

import math
from collections import Counter

import numpy as np
import pytest

from vplnet.data import (
    GESTURE_CLASSES,
    OBJECT_CLASSES,
    STABILITY_CLASSES,
    SyntheticSet,
    make_hand_camera_set,
)

H, W = 59, 81
CENTRE = ((W - 1) / 2.0, (H - 1) / 2.0)
FINGER_DIRECTIONS = (-90.0, 30.0, 150.0)  # top, lower right, lower left
DARK = 0.33  # robot fingers are darker than this; table, skin and parts mostly are not


@pytest.fixture
def full_set(seed):
    """The paper-sized set (130 gestures, 60 grasps) for this run's seed."""
    return make_hand_camera_set(random_state=seed)


def _ray_to_border(direction_deg, inside=12.0):
    """Pixels (row, col) on a finger's ray, from `inside` px within the border to the border."""
    ux, uy = math.cos(math.radians(direction_deg)), math.sin(math.radians(direction_deg))
    border = min(abs(CENTRE[0] / ux) if ux else np.inf, abs(CENTRE[1] / uy) if uy else np.inf)
    pixels = []
    for r in np.arange(border - inside, border + 1.0, 1.0):
        col, row = round(CENTRE[0] + r * ux), round(CENTRE[1] + r * uy)
        if 0 <= row < H and 0 <= col < W:
            pixels.append((row, col))
    return tuple(np.array(pixels).T)


def test_layout_dtype_range_and_view(seed):
    data = make_hand_camera_set(random_state=seed)
    assert isinstance(data, SyntheticSet) and len(data) == 190
    assert data.images.shape == (190, H, W) and data.images.dtype == np.float32
    assert data.X.shape == (190, H * W) and data.X.dtype == np.float32
    assert np.shares_memory(data.X, data.images)  # a view, not a copy
    np.testing.assert_array_equal(data.X[7].reshape(H, W), data.images[7])  # row-major
    assert data.images.min() >= 0.0 and data.images.max() <= 1.0
    # 8-bit camera: every value is a multiple of 1/255
    levels = data.images * 255.0
    np.testing.assert_allclose(levels, np.round(levels), atol=1e-3)
    # real images, not flat fields: every window has contrast and a grey mean
    assert (data.X.std(axis=1) > 0.05).all()
    assert (0.2 < data.X.mean(axis=1)).all() and (data.X.mean(axis=1) < 0.7).all()
    assert data.targets.shape == (190, 3) and data.targets.dtype == object
    assert len(data.params) == 190


def test_class_balance(full_set):
    Y = full_set.targets
    gestures = Counter(Y[:130, 0])
    assert set(gestures) == set(GESTURE_CLASSES)
    assert sorted(gestures.values()) == [21, 21, 22, 22, 22, 22]  # 130 over 6 classes
    assert Counter(Y[130:, 1]) == {o: 12 for o in OBJECT_CLASSES}
    assert Counter(Y[130:, 2]) == {s: 20 for s in STABILITY_CLASSES}
    # every (object, stability) pair occurs equally often
    assert Counter(map(tuple, Y[130:, 1:])) == {
        (o, s): 4 for o in OBJECT_CLASSES for s in STABILITY_CLASSES}


def test_domains_leave_the_other_columns_empty(seed):
    data = make_hand_camera_set(24, 15, random_state=seed)
    Y = data.targets
    is_gesture = Y[:, 0] != ""
    assert is_gesture.sum() == 24
    assert (Y[is_gesture, 1] == "").all() and (Y[is_gesture, 2] == "").all()
    assert (Y[~is_gesture, 1] != "").all() and (Y[~is_gesture, 2] != "").all()
    assert set(Y[~is_gesture, 2]) == set(STABILITY_CLASSES)  # all three, even in 15 grasps
    assert all(isinstance(v, str) for v in Y.ravel())
    assert [p["domain"] for p in data.params] == ["gesture"] * 24 + ["object"] * 15


def test_same_seed_same_set_other_seed_other_set(seed):
    a = make_hand_camera_set(30, 12, random_state=seed)
    b = make_hand_camera_set(30, 12, random_state=seed)
    c = make_hand_camera_set(30, 12, random_state=seed + 1)
    assert a.images.tobytes() == b.images.tobytes()  # bit-exact
    assert a.params == b.params
    np.testing.assert_array_equal(a.targets, b.targets)
    np.testing.assert_array_equal(a.targets, c.targets)  # labels follow the index
    # each window differs, not just the set as a whole
    assert all(not np.array_equal(a.images[i], c.images[i]) for i in range(len(a)))


def test_smaller_set_is_a_prefix_of_a_larger_one(seed):
    small = make_hand_camera_set(12, 10, random_state=seed)
    large = make_hand_camera_set(30, 25, random_state=seed)
    np.testing.assert_array_equal(small.images[:12], large.images[:12])
    np.testing.assert_array_equal(small.images[12:], large.images[30:40])


def test_generator_seed_is_accepted():
    a = make_hand_camera_set(6, 5, random_state=np.random.default_rng(3))
    b = make_hand_camera_set(6, 5, random_state=np.random.default_rng(3))
    assert a.images.tobytes() == b.images.tobytes()


def test_stability_follows_the_documented_rule(full_set):
    bands = {"stable": (0.0, 0.5), "semi-stable": (0.5, 1.0), "unstable": (1.0, 1.6)}
    for p in full_set.params[130:]:
        q = p["offset_px"] / 10.0 + p["tilt_deg"] / 32.0
        assert q == pytest.approx(p["instability"], abs=1e-9)
        lo, hi = bands[p["stability"]]
        assert lo <= q < hi
    # the unstable grasps are visibly further off the grip centre than the stable ones
    off = {s: np.mean([p["offset_px"] for p in full_set.params[130:] if p["stability"] == s])
           for s in STABILITY_CLASSES}
    assert off["stable"] < off["semi-stable"] < off["unstable"]


def test_closed_fingers_reach_in_from_the_borders(full_set):
    images, Y = full_set.images, full_set.targets
    is_object = Y[:, 1] != ""
    dark_share = []
    for direction in FINGER_DIRECTIONS:
        rows, cols = _ray_to_border(direction)
        dark = (images[:, rows, cols] < DARK).mean(axis=1)
        # object windows: a dark finger bar covers the last 12 px of each ray to the border
        assert dark[is_object].min() >= 0.8, direction
        dark_share.append((dark[is_object].mean(), dark[~is_object].mean()))
    # gesture windows: only the open hand's fingertips, so the rays are far less covered
    for objects, gestures in dark_share:
        assert objects - gestures > 0.2
    # the table shows in the corners between the fingers, in both domains
    assert (images[:, 2:9, 2:9].mean(axis=(1, 2)) > DARK).all()
    assert (images[:, 2:9, -9:-2].mean(axis=(1, 2)) > DARK).all()


def test_fingertips_touch_the_part_and_are_dark(full_set):
    stretched = [p["fingertips"] for p in full_set.params[:130]]
    assert all(t == stretched[0] for t in stretched)  # open hand: fixed in the camera frame
    for i in range(130, 190):
        for k, (x, y) in enumerate(full_set.params[i]["fingertips"]):
            r_closed = math.hypot(x - CENTRE[0], y - CENTRE[1])
            r_open = math.hypot(stretched[0][k][0] - CENTRE[0], stretched[0][k][1] - CENTRE[1])
            assert r_closed < r_open - 4.0  # the closed finger reaches in towards the part
            assert full_set.images[i, round(y), round(x)] < DARK  # and its tip is there


def test_index_finger_points_where_the_gesture_says(full_set):
    images, Y, params = full_set.images, full_set.targets, full_set.params
    cx, cy = CENTRE
    robot_tips = params[0]["fingertips"]  # the open hand's, the same in every gesture window
    for i in range(130):
        gesture, (x, y) = Y[i, 0], params[i]["index_tip"]
        if gesture == "left":
            assert x < cx - 12
        elif gesture == "right":
            assert x > cx + 12
        elif gesture == "away":
            assert y < cy - 10
        else:  # come, up, down: bent, foreshortened or hidden, so near the hand
            assert abs(x - cx) < 20 and abs(y - cy) < 25
        under_robot = min(math.hypot(x - rx, y - ry) for rx, ry in robot_tips) < 7.0
        if gesture != "down" and not under_robot:
            assert images[i, round(y), round(x)] > 0.55  # skin, well above the table
    # come (palm up) and up (back up) show their stub on opposite sides of the hand
    tip_x = {g: np.mean([params[i]["index_tip"][0] for i in range(130) if Y[i, 0] == g])
             for g in ("come", "up")}
    assert tip_x["come"] > tip_x["up"] + 5


def test_parts_differ_in_brightness_against_the_same_table(full_set):
    images, Y, params = full_set.images, full_set.targets, full_set.params
    table = images[:, 2:9, 2:9].mean()
    # the cube's top face beside its hole is bright, the hole at its centre dark
    is_cube = Y[:, 1] == "cube"
    assert images[is_cube, 27:32, 30:34].mean() > table + 0.2
    for i in np.nonzero(is_cube)[0]:
        x, y = params[i]["centre"]
        assert images[i, round(y), round(x)] < table - 0.1
    # the nut is dark all over
    assert images[Y[:, 1] == "nut"][:, 25:34, 36:45].mean() < table - 0.1


def test_other_window_sizes_and_fewer_objects():
    data = make_hand_camera_set(6, 6, n_objects=2, window=(162, 118), random_state=1)
    assert data.images.shape == (12, 118, 162) and data.X.shape == (12, 118 * 162)
    assert set(data.targets[6:, 1]) == {"cube", "bolt"}
    # the same scene at twice the resolution: downsampled, it matches the 81 x 59 window
    small = make_hand_camera_set(6, 6, n_objects=2, random_state=1)
    coarse = data.images.reshape(12, 59, 2, 81, 2).mean(axis=(2, 4))
    assert np.abs(coarse - small.images).mean() < 0.03


def test_one_domain_only():
    assert (make_hand_camera_set(6, 0, random_state=0).targets[:, 0] != "").all()
    objects = make_hand_camera_set(0, 3, n_objects=1, random_state=0).targets
    assert (objects[:, 0] == "").all() and set(objects[:, 2]) == set(STABILITY_CLASSES)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"n_gestures": 5}, r"n_gestures=5 should be 0 or an integer >= 6"),
        ({"n_gestures": -6}, r"n_gestures=-6"),
        ({"n_gestures": 6.0}, r"n_gestures=6\.0"),
        ({"n_grasps": 2}, r"n_grasps=2 should be 0 or an integer >= 5"),
        ({"n_grasps": 4}, r"n_grasps=4 .*n_objects=5"),
        ({"n_objects": 6}, r"n_objects=6 should be an integer in \[1, 5\]"),
        ({"n_objects": 0}, r"n_objects=0"),
        ({"n_gestures": 0, "n_grasps": 0}, r"empty"),
        ({"window": (81,)}, r"window=\(81,\) should be \(width, height\)"),
        ({"window": (4, 59)}, r"window=\(4, 59\)"),
        ({"window": "81x59"}, r"window='81x59'"),
        ({"random_state": -1}, r"random_state=-1 should be None, a non-negative int"),
        ({"random_state": "seed"}, r"random_state='seed'"),
    ],
)
def test_bad_arguments_name_the_parameter(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make_hand_camera_set(**kwargs)
