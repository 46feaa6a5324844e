"""The instructor's hand: an articulated right hand of capsules, and the six gestures.

The hand is kinematic (no contacts, no dynamics): a mocap body ``instructor`` at the wrist
carries the forearm (skin, then a sleeve) and, through a three-axis wrist (yaw, pitch,
roll), the palm with five fingers of three phalanges each (index, middle, ring, little:
abduction and flexion at the knuckle, flexion at the two finger joints; thumb: two axes at
its base, flexion at the other two).  Hand frame: x along the fingers, y towards the thumb
(a right hand with the palm down), z out of the back of the hand.

The gestures, seen by the palm camera from above with the user at the bottom of the image
(world -y), as in the paper (Fig. 3):

* ``left``, ``right``, ``away``: back of the hand up, the index finger stretched in that
  direction, the other fingers curled;
* ``come``: beckoning, palm up, the index hooked back towards the user;
* ``up``: the index points up at the camera: foreshortened to a stub with a large near tip,
  so it looks much like ``come`` (the paper says so);
* ``down``: the index points down at the table, hidden under the hand (hardly visible).

Variation per image (drawn from the image's generator, see :func:`gesture_pose`): position
near the centre (uniform +-8 mm each way, about +-3 pixels of the 81 x 59 window), yaw (sd
5 deg), tilt (sd 3 deg), finger pose (each joint sd 0.08 rad, the wrist half that), size
(the instructor's, 0.92-1.07, times 1 + N(0, 3 %), within +-10 % overall), distance (sd
4 mm), the skin tone (the instructor's, sd 0.02) and the light intensities (sd 8 %).
"""

from __future__ import annotations

import math

import numpy as np

from vplnet.data import GESTURE_CLASSES

__all__ = ["GESTURES", "INSTRUCTORS", "gesture_pose", "human_xml"]

# the data's gesture classes, in their channel order: the scene poses exactly these
GESTURES = GESTURE_CLASSES

# instructors: (size factor, skin rgb, sleeve rgb); the group of a gesture image
INSTRUCTORS = (
    (1.00, (0.87, 0.67, 0.54), (0.20, 0.25, 0.45)),
    (0.92, (0.92, 0.74, 0.62), (0.55, 0.10, 0.12)),
    (1.07, (0.76, 0.56, 0.42), (0.15, 0.15, 0.15)),
    (0.96, (0.83, 0.62, 0.49), (0.30, 0.45, 0.30)),
    (1.03, (0.89, 0.70, 0.58), (0.60, 0.60, 0.62)),
)

# finger: (name, base (x, y, z) in the palm frame, phalanx lengths, radius)
_FINGERS = (
    ("index", (0.088, 0.027, 0.0), (0.042, 0.025, 0.020), 0.0092),
    ("middle", (0.092, 0.008, 0.0), (0.046, 0.028, 0.021), 0.0095),
    ("ring", (0.088, -0.011, 0.0), (0.043, 0.026, 0.020), 0.0090),
    ("little", (0.080, -0.029, 0.0), (0.034, 0.020, 0.018), 0.0080),
)
_THUMB_BASE = (0.022, 0.030, -0.008)
_THUMB_LENGTHS = (0.040, 0.030, 0.024)

SKIN = 'rgba="0.87 0.67 0.54 1" contype="0" conaffinity="0" group="2"'


def _finger_xml(name, base, lengths, r):
    l1, l2, l3 = lengths
    x, y, z = base
    return (
        f'<body name="h_{name}1" pos="{x} {y} {z}" gravcomp="1">'
        f'<joint name="h_{name}_abd" type="hinge" axis="0 0 1" range="-0.6 0.6"/>'
        f'<joint name="h_{name}_mcp" type="hinge" axis="0 1 0" range="-1.6 1.8"/>'
        f'<geom name="h_{name}_p1" type="capsule" fromto="0 0 0 {l1} 0 0" size="{r}" {SKIN}/>'
        f'<body name="h_{name}2" pos="{l1} 0 0" gravcomp="1">'
        f'<joint name="h_{name}_pip" type="hinge" axis="0 1 0" range="-0.2 2.0"/>'
        f'<geom name="h_{name}_p2" type="capsule" fromto="0 0 0 {l2} 0 0" '
        f'size="{r * 0.92:.4f}" {SKIN}/>'
        f'<body name="h_{name}3" pos="{l2} 0 0" gravcomp="1">'
        f'<joint name="h_{name}_dip" type="hinge" axis="0 1 0" range="-0.2 1.6"/>'
        f'<geom name="h_{name}_p3" type="capsule" fromto="0 0 0 {l3} 0 0" '
        f'size="{r * 0.85:.4f}" {SKIN}/>'
        '</body></body></body>')


def human_xml():
    """The instructor's hand as a mocap body ``instructor``, parked out of view."""
    fingers = "".join(_finger_xml(*f) for f in _FINGERS)
    t1, t2, t3 = _THUMB_LENGTHS
    tx, ty, tz = _THUMB_BASE
    thumb = (
        f'<body name="h_thumb1" pos="{tx} {ty} {tz}" euler="0 0 0.87" gravcomp="1">'
        '<joint name="h_thumb_abd" type="hinge" axis="0 0 1" range="-0.8 0.8"/>'
        '<joint name="h_thumb_cmc" type="hinge" axis="1 0 0" range="-1.2 1.2"/>'
        f'<geom name="h_thumb_p1" type="capsule" fromto="0 0 0 {t1} 0 0" size="0.0115" '
        f'{SKIN}/>'
        f'<body name="h_thumb2" pos="{t1} 0 0" gravcomp="1">'
        '<joint name="h_thumb_mcp" type="hinge" axis="0 1 0" range="-0.3 1.4"/>'
        f'<geom name="h_thumb_p2" type="capsule" fromto="0 0 0 {t2} 0 0" size="0.0105" '
        f'{SKIN}/>'
        f'<body name="h_thumb3" pos="{t2} 0 0" gravcomp="1">'
        '<joint name="h_thumb_ip" type="hinge" axis="0 1 0" range="-0.3 1.4"/>'
        f'<geom name="h_thumb_p3" type="capsule" fromto="0 0 0 {t3} 0 0" size="0.0095" '
        f'{SKIN}/>'
        '</body></body></body>')
    palm = (
        '<geom name="h_palm" type="ellipsoid" size="0.050 0.042 0.015" pos="0.045 0 0" '
        f'{SKIN}/>'
        '<geom name="h_palm_knuckles" type="capsule" fromto="0.082 0.026 0 0.084 -0.028 0" '
        f'size="0.0125" {SKIN}/>'
        '<geom name="h_palm_heel" type="capsule" fromto="0.012 0.022 -0.002 0.012 -0.022 '
        f'-0.002" size="0.014" {SKIN}/>')
    forearm = (
        '<geom name="h_wrist" type="capsule" fromto="0 0 0 -0.10 0 0" size="0.025" '
        f'{SKIN}/>'
        '<geom name="h_sleeve" type="capsule" fromto="-0.10 0 0 -0.40 0 0" size="0.038" '
        'rgba="0.20 0.25 0.45 1" contype="0" conaffinity="0" group="2"/>')
    return (
        '<body name="instructor" mocap="true" pos="0 -3 -1">'
        f'{forearm}'
        '<body name="h_palm_body" pos="0 0 0" gravcomp="1">'
        '<joint name="h_wrist_yaw" type="hinge" axis="0 0 1" range="-1.2 1.2"/>'
        '<joint name="h_wrist_pitch" type="hinge" axis="0 1 0" range="-1.2 1.2"/>'
        '<joint name="h_wrist_roll" type="hinge" axis="1 0 0" range="-3.3 3.3"/>'
        f'{palm}{fingers}{thumb}'
        '</body></body>')


# gesture templates: wrist and joint angles (rad); the forearm's yaw in the world (deg)
_CURLED = {"mcp": 1.45, "pip": 1.6, "dip": 1.0}
_POINT = {"mcp": 0.0, "pip": 0.05, "dip": 0.05}
_THUMB_TUCKED = {"abd": 0.5, "cmc": 0.5, "mcp": 0.7, "ip": 0.6}


def _template(gesture):
    """(forearm yaw deg, wrist yaw, wrist pitch, wrist roll, index pose, others, thumb)."""
    if gesture == "away":  # a little to the left, past the robot's lone fingertip
        return 90.0, 0.3, 0.0, 0.0, _POINT, _CURLED, _THUMB_TUCKED
    if gesture == "left":
        return 125.0, 0.75, 0.0, 0.0, _POINT, _CURLED, _THUMB_TUCKED
    if gesture == "right":
        return 60.0, -0.85, 0.0, 0.0, _POINT, _CURLED, _THUMB_TUCKED
    if gesture == "come":  # palm up, the index hooked back towards the user
        return (90.0, 0.0, 0.0, math.pi, {"mcp": 0.7, "pip": 1.7, "dip": 1.2},
                {"mcp": 1.55, "pip": 1.8, "dip": 1.2},
                {"abd": -0.2, "cmc": -0.3, "mcp": 0.3, "ip": 0.2})
    if gesture == "up":  # the hand tilted up, the index pointing at the camera
        return (90.0, 0.0, -0.35, 0.0, {"mcp": -1.2, "pip": 0.05, "dip": 0.05}, _CURLED,
                _THUMB_TUCKED)
    if gesture == "down":  # the index points at the table, under the hand
        return (90.0, 0.0, 0.1, 0.0, {"mcp": 1.55, "pip": 0.05, "dip": 0.05}, _CURLED,
                _THUMB_TUCKED)
    raise ValueError(f"gesture {gesture!r} is not one of {', '.join(GESTURES)}")


def gesture_pose(gesture, rng, instructor=0):
    """Draw the pose of one gesture image.

    Parameters
    ----------
    gesture : str
        One of :data:`GESTURES`.
    rng : numpy.random.Generator
    instructor : int
        Index into :data:`INSTRUCTORS` (size, skin and sleeve colour).

    Returns
    -------
    dict
        ``dx``, ``dy`` (m, from under the camera), ``dz`` (m, distance change), ``yaw``
        (deg, of the forearm), ``scale``, ``joints`` {joint name: angle}, ``skin``,
        ``sleeve``, ``instructor``.
    """
    yaw0, wyaw, wpitch, wroll, index, others, thumb = _template(gesture)
    size, skin, sleeve = INSTRUCTORS[instructor % len(INSTRUCTORS)]
    scale = float(np.clip(size * (1.0 + rng.normal(0.0, 0.03)), 0.9, 1.1))
    jit = lambda: float(rng.normal(0.0, 0.08))
    joints = {"h_wrist_yaw": wyaw + jit() * 0.5, "h_wrist_pitch": wpitch + jit() * 0.5,
              "h_wrist_roll": wroll + jit() * 0.5}
    for name, _, _, _ in _FINGERS:
        pose = index if name == "index" else others
        for j in ("mcp", "pip", "dip"):
            joints[f"h_{name}_{j}"] = pose[j] + jit()
        spread = {"index": 0.08, "middle": 0.0, "ring": -0.06, "little": -0.14}[name]
        joints[f"h_{name}_abd"] = spread + jit() * 0.5
    for j, v in thumb.items():
        joints[f"h_thumb_{j}"] = v + jit()
    tone = float(rng.normal(0.0, 0.02))
    return {
        "gesture": gesture,
        "instructor": int(instructor % len(INSTRUCTORS)),
        "dx": float(rng.uniform(-0.008, 0.008)),
        "dy": float(rng.uniform(-0.008, 0.008)),
        "dz": float(rng.normal(0.0, 0.004)),
        "yaw": yaw0 + float(rng.normal(0.0, 5.0)),
        "tilt": float(rng.normal(0.0, 3.0)),
        "scale": scale,
        "joints": joints,
        "skin": tuple(float(np.clip(c + tone, 0, 1)) for c in skin),
        "sleeve": sleeve,
    }
