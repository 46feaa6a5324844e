"""The paper's stability label (the grasp's configuration at the picture): geometric truth.

Two kinds of construction, both by placing the hand (no random draw):

* *posed*: the part lies still, the hand is put at an offset and each finger is bent, with
  no physics, just until it touches the part (so the contacts are those of the geometry);
* *episodes*: the real grasp episode (lower, close, picture) from a chosen offset.
"""

import math

import numpy as np
import pytest

from vplnet.sim import OBJECTS, HandCameraScene
from vplnet.sim._configuration import (
    GRIP_FACES,
    HOLE_REACH,
    configuration_label,
    grasp_configuration,
)
from vplnet.sim._grasp import run_grasp

OPEN = -0.3  # a finger bent outwards: clear of every part


@pytest.fixture(scope="module")
def scene():
    with HandCameraScene(width=64, height=48) as s:
        yield s


def _touching(scene, i):
    part = set(scene.object_geom_ids())
    finger = set(scene.geom_ids(f"f{i}_"))
    d = scene.data
    return any({int(c.geom1), int(c.geom2)} & part and {int(c.geom1), int(c.geom2)} & finger
               for c in d.contact[:d.ncon])


def pose(scene, name, dx=0.0, dy=0.0, yaw=0.0, fingers=(0, 1, 2), press=0.01):
    """The part at the origin, the hand at (dx, dy) m turned by yaw deg, at grasping height;
    each finger in ``fingers`` bent inwards until it first touches the part (then ``press``
    rad more), the others open.  Returns the configuration."""
    scene.reset()
    scene.place_object(name)
    scene.set_base(dx, dy, scene.grasp_height(), yaw)
    angles = np.full(3, OPEN)
    for i in fingers:
        lo, hi = OPEN, None
        for a in np.arange(OPEN, 0.4, 0.01):  # sweep inwards to the first touch
            q = angles.copy()
            q[i] = a
            scene.pose_fingers(q)
            if _touching(scene, i):
                hi = a
                break
            lo = a
        if hi is None:
            continue  # it misses the part: leave it open
        for _ in range(20):  # then bisect the touching angle
            q = angles.copy()
            q[i] = (lo + hi) / 2
            scene.pose_fingers(q)
            lo, hi = (lo, q[i]) if _touching(scene, i) else (q[i], hi)
        angles[i] = hi + press
    scene.pose_fingers(angles)
    return grasp_configuration(scene)


def test_the_label_counts_the_fingers_that_grip():
    assert [configuration_label(k) for k in (3, 2, 1, 0)] == [
        "stable", "semi-stable", "unstable", "unstable"]
    assert set(GRIP_FACES) == set(OBJECTS)
    assert HOLE_REACH == pytest.approx(0.0115)  # hole radius 5.5 mm + tip radius 6 mm


@pytest.mark.parametrize("dx, grips", [(0.0, True), (0.005, True), (0.011, True),
                                       (0.0125, False), (0.014, False)])
def test_a_fingertip_grips_the_cube_only_over_its_hole(scene, dx, grips):
    # the lone finger alone, closed on the +y face at dx from the hole's centre line: it
    # is over the hole up to 5.5 + 6 mm
    c = pose(scene, "cube", dx=dx, fingers=(0,))
    tip_x = scene.data.geom_xpos[scene.tip_geoms[0], 0]
    assert tip_x == pytest.approx(dx, abs=1e-4)
    if grips:
        assert c.grips == ("+y hole", None, None) and c.reasons[0] == "grips"
    else:
        assert c.grips == (None, None, None) and c.reasons[0] == "off the zone"
    assert c.reasons[1:] == ("no contact", "no contact") and c.label == "unstable"


@pytest.mark.parametrize("name, dx, dy, yaw, grips", [
    # all three fingers on their grip faces
    ("nut", 0.0, 0.0, 0.0, ("flat 90", "flat 210", "flat 330")),
    ("bar", 0.0, 0.0, 0.0, ("+y side", "-y side", "-y side")),
    ("bolt", 0.0, 0.0, 0.0, ("shaft", "head end", "shaft")),
    # the pair meet the cube's sides 12 mm off the holes' centres when the hand is centred
    # (a grasp's squeeze brings them to about 6 mm); 6 mm towards the lone finger they are
    # there from the start
    ("cube", 0.0, 0.006, 0.0, ("+y hole", "-x hole", "+x hole")),
])
def test_a_posed_grasp_with_every_finger_on_a_grip_face_is_stable(scene, name, dx, dy, yaw,
                                                                  grips):
    c = pose(scene, name, dx, dy, yaw)
    assert c.grips == grips and c.reasons == ("grips",) * 3
    assert c.label == "stable"


@pytest.mark.parametrize("name, dx, dy, yaw, lost, reason", [
    # turned by 45 deg the cube shows the lone finger a vertical edge, the pair two faces
    # 15 deg off square, their tips 4 mm from the holes' centres
    ("cube", 0.0, 0.0, 45.0, 0, "off the face"),
    # 16 mm along the bar a pair finger is at 23 + 16 = 39 mm, past the side's zone (36 mm:
    # the tip's width from the end); the other two stay on the sides
    ("bar", 0.016, 0.0, 0.0, 2, "off the zone"),
    ("bar", -0.016, 0.0, 0.0, 1, "off the zone"),
    # 12 mm towards the bolt's free end the right pair finger meets the shaft's rounded end
    ("bolt", 0.012, 0.0, 0.0, 2, "off the zone"),
])
def test_a_posed_grasp_with_one_finger_off_is_semi_stable(scene, name, dx, dy, yaw, lost,
                                                          reason):
    c = pose(scene, name, dx, dy, yaw)
    assert c.grips[lost] is None and c.reasons[lost] == reason
    assert all(g is not None for k, g in enumerate(c.grips) if k != lost)
    assert c.label == "semi-stable"


@pytest.mark.parametrize("name, dx, dy, yaw, lost", [
    # the nut turned by 30 deg: a corner faces every finger (normals 30 deg from the flats')
    ("nut", 0.0, 0.0, 30.0, (0, 1, 2)),
    ("nut", 0.0, 0.0, -30.0, (0, 1, 2)),
    # the hand 10 mm towards the pair: they meet the cube's vertical edges, not its sides
    ("cube", 0.0, -0.010, 0.0, (1, 2)),
    # the hand 12 mm towards the lone finger: the pair come to the bar's far top edge
    ("bar", 0.0, 0.012, 0.0, (1, 2)),
])
def test_a_posed_grasp_that_misses_with_two_fingers_or_more_is_unstable(scene, name, dx, dy,
                                                                       yaw, lost):
    c = pose(scene, name, dx, dy, yaw)
    assert tuple(k for k, g in enumerate(c.grips) if g is None) == lost
    assert all(c.reasons[k] == "off the face" for k in lost)
    assert c.label == "unstable"


# -- the real episode: lower, close, picture ------------------------------------------------


def _episode(scene, name, dx=0.0, dy=0.0, yaw=0.0):
    return run_grasp(scene, {"object": name, "dx": dx, "dy": dy, "yaw_error": yaw,
                             "pose_yaw": 0.0}, render=False)


@pytest.mark.parametrize("name", list(OBJECTS))
def test_a_centred_aligned_grasp_of_every_part_is_stable(scene, name):
    out = _episode(scene, name)
    assert out.configuration == "stable"
    assert all(g is not None for g in out.grips)
    assert out.grips[0] == {"cube": "+y hole", "bolt": "shaft", "bar": "+y side",
                            "nut": "flat 90", "rhomb": "edge -x+y"}[name]


# measured with mujoco 4.0.1 (the episodes are deterministic); each with the finger that
# loses its grip and why
@pytest.mark.parametrize("name, dx, dy, yaw, lost", [
    ("cube", 0.0, 0.0, 20.0, 1),  # turned 20 deg: the left pair finger slides off its hole
    ("cube", 0.0, 0.0, -20.0, 2),  # and the right one, turned the other way
    ("bar", 0.020, 0.0, 0.0, 2),  # 20 mm along the bar: the right finger is past its end
    ("bar", -0.020, 0.0, 0.0, 1),
    ("bolt", 0.014, 0.0, 0.0, 2),  # towards the free end: the right finger on the round end
    ("nut", 0.0, 0.020, 0.0, 0),  # 20 mm towards the lone finger: it cannot reach the nut
    ("rhomb", 0.0, 0.0, 20.0, 2),  # turned: a pair finger slides to the acute corner
    ("rhomb", 0.0, 0.0, -20.0, 1),
])
def test_a_grasp_with_one_finger_off_is_semi_stable(scene, name, dx, dy, yaw, lost):
    out = _episode(scene, name, dx, dy, yaw)
    assert out.grips[lost] is None
    assert all(g is not None for k, g in enumerate(out.grips) if k != lost)
    assert out.configuration == "semi-stable"


@pytest.mark.parametrize("name, dx, dy, yaw", [
    ("cube", 0.028, 0.0, 0.0),  # 28 mm off: no finger touches it
    ("nut", 0.028, 0.0, 0.0),
    ("bolt", 0.0, -0.020, 0.0),
    ("bar", 0.0, 0.012, 0.0),  # 12 mm towards the lone finger: the pair land on top
    ("rhomb", 0.0, 0.012, 0.0),
])
def test_a_grasp_that_misses_with_two_fingers_or_more_is_unstable(scene, name, dx, dy, yaw):
    out = _episode(scene, name, dx, dy, yaw)
    assert sum(g is not None for g in out.grips) <= 1
    assert out.configuration == "unstable"


def test_the_picture_is_judged_not_the_lift(scene):
    # the same episode gives the configuration of the closed grip whatever the lift does
    # next: a centred bolt is judged stable but rolls in the grip when shaken
    out = _episode(scene, "bolt")
    assert out.configuration == "stable" and out.label == "semi-stable"
    assert out.tilt_deg > 8.0 and out.height > 0.03
    assert math.isfinite(out.slip_mm) and out.contacts == 3
