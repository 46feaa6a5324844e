"""A small built-in synthetic hand-camera image set, generated in code.

The scenes imitate the end-effector camera of Heidemann & Ritter (2003): a camera in the palm
of a three-fingered robot hand looks down between the fingers at a homogeneous table under
diffuse light.  Two qualitatively different domains share the same window:

* **gesture windows** -- the instructor's hand held under the open (stretched) robot hand,
  pointing *left*, *right* or *away* (from the user), or beckoning *come* (towards the
  user); *up* and *down* are symbolic, as in the paper: a finger pointing up at the camera is
  foreshortened to a stub and looks similar to *come*, a finger pointing down at the table is
  hardly visible;
* **object windows** -- one of five Baufix-like parts (cube with a hole, bolt, slotted bar,
  hexagon nut, rhomb plate) held by the three closed fingers, whose tips reach in from the
  image borders and touch the part.  The grasp is *stable*, *semi-stable* or *unstable*
  depending on how far the part sits off the grip centre and how much it is tilted.

Everything is drawn with numpy only, as anti-aliased signed-distance fields (capsules,
ellipses, rounded boxes, polygons), with soft shading, soft shadows, vignetting, a little
lighting jitter, Gaussian sensor noise and 8-bit quantisation.

It is the scene that needs nothing beyond numpy, beside the simulated hand camera
(:mod:`vplnet.sim`, MuJoCo, the demo's default): ``vplnet demo --scene synthetic``, ``sweep``
and ``report`` without a DATASET, the doc examples and many tests run on it.  It is
deliberately small (the paper's 190 windows are generated in a fraction of a second) and
deliberately not rigged: every class varies in position, rotation, pose, size and lighting,
the symbolic gestures *come*, *up* and *down* are genuinely similar, and stability is a
continuous score cut into three bands, so grasps near a band edge are ambiguous.

The shapes, the pixel grid and the camera are drawn by :mod:`vplnet.data._drawing`; this
module is the scene (hand, fingers, parts, grasps), one module because its renderers
share the scene's constants.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._drawing import (
    CX,
    CY,
    REF_H,
    Canvas,
    finish,
    frame_coords,
    illumination,
    norm,
    paint,
    regular_polygon,
    rim,
    sd_box,
    sd_capsule,
    sd_circle,
    sd_ellipse,
    sd_polygon,
    unit,
)

__all__ = [
    "GESTURE_CLASSES",
    "OBJECT_CLASSES",
    "STABILITY_CLASSES",
    "SyntheticSet",
    "make_hand_camera_set",
]

#: Gesture classes in channel order (paper, Fig. 3).
GESTURE_CLASSES: tuple[str, ...] = ("left", "right", "come", "away", "up", "down")
#: Object classes of the synthetic set, Baufix-like parts.
OBJECT_CLASSES: tuple[str, ...] = ("cube", "bolt", "bar", "nut", "rhomb")
#: Grasp stability classes, shared by all objects (paper, section 4).
STABILITY_CLASSES: tuple[str, ...] = ("stable", "semi-stable", "unstable")


# Directions (image coordinates, y down, degrees) of the three robot fingers seen from the
# palm camera: an equilateral triangle, one finger at the top, two at the lower corners.
_FINGER_DIRECTIONS = (-90.0, 30.0, 150.0)

# Grey values (albedo) of the materials.
_TABLE = 0.44
_SKIN = 0.70
_SLEEVE = 0.27
_ROBOT = 0.22
_OBJECT_ALBEDO = {"cube": 0.86, "bolt": 0.24, "bar": 0.70, "nut": 0.13, "rhomb": 0.36}

# Stability rule: instability q = offset / _OFFSET_REF + tilt / _TILT_REF.
_OFFSET_REF = 10.0  # reference pixels
_TILT_REF = 32.0  # degrees
_STABILITY_BOUNDS = ((0.0, 0.5), (0.5, 1.0), (1.0, 1.6))

# Nuisance variation of the gesture windows: the hand is held roughly centred under the
# camera (uniform shift, reference pixels), turned a little (normal, degrees).
_HAND_SHIFT = (3.5, 2.5)
_HAND_TURN_SD = 7.0
_FINGER_TURN_SD = 5.0

# Nuisance variation of the object windows: the part's turn in the grip (degrees) and shift
# (pixels) besides the stability offset; the chance that the lone top finger is the one that
# pushes; the range of the offset share of the instability; the scatter of the push and
# tilt directions (degrees); the part's albedo (relative); the fingers' play (degrees).
_GRASP_JITTER = {"turn_sd": 1.0, "shift_sd": 0.25, "pusher_top": 0.9, "split": (0.3, 0.45),
                 "push_turn_sd": 8.0, "albedo": 0.04, "finger_turn_sd": 1.0}
# distance of the open hand's fingertips from the image centre: just inside the borders
_STRETCHED_TIP_RADII = (26.5, 44.5, 44.5)


@dataclass(frozen=True)
class SyntheticSet:
    """A synthetic two-domain hand-camera image set.

    Attributes
    ----------
    images : ndarray of shape (n_images, height, width), dtype float32
        Grey windows in [0, 1], rows top to bottom (59 x 81 for the paper's window).
    X : ndarray of shape (n_images, height * width), dtype float32
        The same pixels flattened row-major: a reshape *view* of `images` (no copy).
    targets : ndarray of shape (n_images, 3), dtype object
        Columns ``gesture``, ``object``, ``stability`` as str; ``""`` where a column does not
        apply (gesture rows have no object and no stability; object rows have no gesture).
    params : tuple of dict
        Per-image scene parameters (domain, class, pose, lighting, for object windows the
        offset, tilt and instability score ``q`` that decided the stability label, the
        fingertip contact points, ...), all plain Python values.
    """

    images: np.ndarray
    X: np.ndarray
    targets: np.ndarray
    params: tuple[dict[str, Any], ...]

    def __len__(self) -> int:
        return int(self.images.shape[0])


class _Canvas(Canvas):
    """The scene's canvas: a :class:`Canvas` that keeps the open hand's fingertips."""

    def __init__(self, width: int, height: int):
        super().__init__(width, height)
        self._stretched = None

    def stretched_fingertips(self):
        """Cover and colour of the open robot hand's fingertips (fixed in the camera frame)."""
        if self._stretched is None:
            cover = np.zeros(self.shape, np.float32)
            colour = np.zeros(self.shape, np.float32)
            tips = []
            for direction, r_tip in zip(_FINGER_DIRECTIONS, _STRETCHED_TIP_RADII):
                d, c, tip = _robot_finger(self, direction, r_tip)
                a = self.coverage(d)
                colour += (c - colour) * a
                cover += (1.0 - cover) * a
                tips.append(tip)
            self._stretched = (cover, colour, tuple(tips))
        return self._stretched


def _robot_finger(cv, direction_deg, r_tip, tip_radius=4.6):
    """One robot finger seen from the palm camera: a tapered bar from the border inwards.

    Returns its distance field, its colour field and the tip centre.
    """
    ux, uy = unit(direction_deg)
    tx, ty = CX + r_tip * ux, CY + r_tip * uy
    bx, by = CX + 70.0 * ux, CY + 70.0 * uy
    d = sd_capsule(cv.x, cv.y, tx, ty, bx, by, tip_radius, tip_radius + 5.0)
    # cylinder shading across the bar with a metallic highlight along its axis
    rx, ry = cv.x - tx, cv.y - ty
    across = np.abs(rx * -uy + ry * ux)
    half = tip_radius + 5.0 * np.clip((rx * ux + ry * uy) / 70.0, 0.0, 1.0)
    t = across / half
    shade = _ROBOT * (0.75 + 0.55 * np.exp(-((t / 0.35) ** 2)))
    # the rubber fingertip pad is darker
    pad = np.clip(1.0 - norm(rx, ry) / (tip_radius + 1.5), 0.0, 1.0)
    return d, shade * (1.0 - 0.35 * pad), (float(tx), float(ty))


# ----------------------------------------------------------------------------------------
# gesture windows


def _hand_params(gesture, rng):
    """Parameters of the instructor's hand for one gesture window (reference pixels)."""
    s = rng.uniform(0.9, 1.1)  # size +-10 %
    # forward direction of the hand (knuckles); the forearm leaves towards the user (bottom)
    heading = {"left": 180.0, "right": 0.0}.get(gesture, -90.0)
    heading += rng.normal(0.0, _HAND_TURN_SD)
    centre = (CX + rng.uniform(-_HAND_SHIFT[0], _HAND_SHIFT[0]),
              CY + rng.uniform(-_HAND_SHIFT[1], _HAND_SHIFT[1]))
    return {
        "scale": float(s),
        "heading_deg": float(heading),
        "centre": (float(centre[0]), float(centre[1])),
        "palm_up": gesture == "come",
        "finger_dev_deg": float(rng.normal(0.0, _FINGER_TURN_SD)),
        "finger_len": float(rng.uniform(0.9, 1.1)),
        "thumb_pose": float(rng.uniform(0.0, 0.7)),
        "curl": float(rng.uniform(-1.0, 1.0)),
        "sleeve_at": float(rng.uniform(17.0, 23.0)),
        "skin": float(_SKIN + rng.normal(0.0, 0.02)),
        # come / up / down: how much of the bent or foreshortened index finger shows
        "stub_len": float(rng.uniform(0.0, 1.0)),
    }


def _hand_parts(cv, gesture, p):
    """The hand as a list of (distance field, colour field), in painting order.

    Records the image position of the index fingertip in ``p["index_tip"]``.

    The hand frame has u along the heading (wrist to knuckles) and v across it; the thumb of
    the right hand is on the -v side with the back of the hand up, on the +v side palm up.
    """
    s = p["scale"]
    hx, hy = unit(p["heading_deg"])
    # keep the whole hand (fist plus a pointing finger) near the centre
    cx, cy = p["centre"]
    shift = 5.0 * s if gesture in ("left", "right", "away") else -1.0 * s
    cx, cy = cx - shift * hx, cy - shift * hy
    vx, vy = -hy, hx
    thumb_side = 1.0 if p["palm_up"] else -1.0
    x, y = cv.x, cv.y
    skin = p["skin"]
    parts = []  # (distance field, colour field)

    def at(u_, v_):  # hand frame -> image
        return cx + u_ * s * hx + v_ * s * vx, cy + u_ * s * hy + v_ * s * vy

    # forearm: from the wrist straight back, then bending towards the user (bottom border)
    wx, wy = at(-9.0, 0.0)
    ex, ey = cx - 18.0 * s * hx, cy - 18.0 * s * hy + 4.0 * s
    bx, by = ex - 12.0 * s * hx, REF_H + 30.0
    d_forearm = np.minimum(
        sd_capsule(x, y, cx, cy, wx, wy, 7.5 * s),
        sd_capsule(x, y, wx, wy, ex, ey, 7.5 * s, 8.5 * s))
    d_forearm = np.minimum(d_forearm, sd_capsule(x, y, ex, ey, bx, by, 8.5 * s, 10.5 * s))
    # the sleeve starts some way up the forearm (an anti-aliased cuff)
    cuff = np.clip((norm(x - wx, y - wy) - p["sleeve_at"] * s) / cv.aa + 0.5, 0.0, 1.0)
    parts.append((d_forearm, rim(d_forearm, skin + (_SLEEVE - skin) * cuff, 0.2, 2.0 * s)))

    # the index finger's knuckle, at the thumb-side front corner
    kx, ky = at(7.0, 7.5 * thumb_side)
    full = 20.0 * s * p["finger_len"]
    if gesture == "down":
        # pointing down at the table: hidden under the hand, at most its tip peeks out in
        # front of the fist (drawn first: the fist covers the rest)
        tipx, tipy = at(9.5 + 3.5 * p["stub_len"], -7.0)
        d = sd_capsule(x, y, kx, ky, tipx, tipy, 2.7 * s, 2.3 * s)
        parts.append((d, rim(d, skin * 0.82, 0.3, 1.0)))
        p["index_tip"] = (float(tipx), float(tipy))

    u, v = frame_coords(x, y, cx, cy, p["heading_deg"])
    d_fist = sd_box(u, v, 10.0 * s, 11.0 * s, 6.0 * s)
    if p["palm_up"]:
        # the open palm, lighter in the middle, with two creases
        dome = 0.92 + 0.14 * np.clip(-d_fist / (7.0 * s), 0.0, 1.0)
        colour = rim(d_fist, skin * dome, 0.25, 1.5 * s)
        for du, a_, b_ in ((1.0, 7.0 * s, 9.5 * s), (-3.0, 6.0 * s, 8.0 * s)):
            crease = np.abs(sd_ellipse(u - du * s - 6.0 * s, v, a_, b_)) - 0.5
            colour = colour * (1.0 - 0.18 * cv.coverage(np.maximum(crease, d_fist + 3.0 * s)))
        parts.append((d_fist, colour))
    else:
        # the back of the fist
        dome = 0.88 + 0.12 * np.clip(-d_fist / (6.0 * s), 0.0, 1.0)
        parts.append((d_fist, rim(d_fist, skin * dome, 0.25, 1.5 * s)))

    # the other fingers, curled: rolls across the front of the fist (palm up: the curled
    # fingertips, seen as pads); the little finger is shorter
    for k, vk in enumerate((7.5, 2.5, -2.5, -7.0)):
        if k == 0 and gesture != "up":
            continue  # the index finger is extended, bent, or hidden under the hand
        front = (9.0 + p["curl"] * (0.3 + 0.2 * k) - (1.5 if k == 3 else 0.0))
        if p["palm_up"]:
            px_, py_ = at(front - 2.5, -vk * thumb_side)
            d = sd_circle(x - px_, y - py_, 2.9 * s)
            parts.append((d, rim(d, skin * 1.02, 0.35, 1.2 * s)))
        else:
            ax, ay = at(2.0, -vk * thumb_side)
            bx, by = at(front, -vk * thumb_side)
            d = sd_capsule(x, y, ax, ay, bx, by, 2.7 * s)
            parts.append((d, rim(d, skin * 0.97, 0.35, 1.2 * s)))

    # thumb: from the thumb side of the palm, tucked in front or spread out sideways
    t = p["thumb_pose"]
    tbx, tby = at(-3.0, 10.0 * thumb_side)
    ttx, tty = at(5.0 + 2.0 * t, (6.0 + 9.0 * t) * thumb_side)
    d_thumb = sd_capsule(x, y, tbx, tby, ttx, tty, 3.4 * s, 3.0 * s)
    parts.append((d_thumb, rim(d_thumb, skin, 0.35, 1.3 * s)))

    fdir = p["heading_deg"] + p["finger_dev_deg"]
    fx, fy = unit(fdir)
    if gesture in ("left", "right", "away"):
        # pointing: the index finger extended in the direction
        tipx, tipy = kx + full * fx, ky + full * fy
        d = sd_capsule(x, y, kx, ky, tipx, tipy, 3.4 * s, 3.0 * s)
        parts.append((d, rim(d, skin, 0.35, 1.3 * s)))
        nail = sd_ellipse(*frame_coords(x, y, tipx - 2.2 * s * fx, tipy - 2.2 * s * fy, fdir),
                           2.2 * s, 1.9 * s)
        parts.append((nail, skin * 1.08))
        p["index_tip"] = (float(tipx), float(tipy))
    elif gesture == "come":
        # beckoning, palm up: the index finger is hooked up and back towards the user, seen
        # as a short bent stub beyond the front of the palm
        length = (0.35 + 0.2 * p["stub_len"]) * full
        tipx, tipy = kx + length * fx, ky + length * fy
        d = sd_capsule(x, y, kx, ky, tipx, tipy, 3.4 * s, 3.9 * s)
        parts.append((d, rim(d, skin * 1.04, 0.5, 1.5 * s)))
        pad = sd_circle(x - tipx, y - tipy, 2.6 * s)
        parts.append((pad, rim(pad, skin * 1.1, 0.3, 1.0 * s)))
        p["index_tip"] = (float(tipx), float(tipy))
    elif gesture == "up":
        # pointing up at the camera: foreshortened to a stub beyond the front of the fist,
        # its tip near the camera and large -- it looks similar to *come*
        length = (0.3 + 0.2 * p["stub_len"]) * full
        tipx, tipy = kx + length * fx, ky + length * fy
        d = sd_capsule(x, y, kx, ky, tipx, tipy, 3.8 * s, 4.8 * s)
        parts.append((d, rim(d, skin * 1.08, 0.5, 1.6 * s)))
        nail = sd_ellipse(*frame_coords(x, y, tipx, tipy, fdir), 2.8 * s, 2.5 * s)
        parts.append((nail, skin * 1.16))
        p["index_tip"] = (float(tipx), float(tipy))
    return parts


def _render_gesture(cv, gesture, rng):
    light, lp = illumination(cv, rng)
    albedo = np.full(cv.shape, _TABLE, dtype=np.float32)
    p = _hand_params(gesture, rng)
    parts = _hand_parts(cv, gesture, p)
    # soft shadow of the hand on the table far below it: its silhouette shifted and blurred
    shadow_dx, shadow_dy = rng.normal(7.0, 1.0), rng.normal(6.0, 1.0)
    silhouette = parts[0][0]
    for d, _ in parts[1:]:
        silhouette = np.minimum(silhouette, d)
    albedo *= 1.0 - 0.30 * cv.coverage(cv.shift(silhouette, shadow_dx, shadow_dy), soft=6.0)
    for d, colour in parts:
        paint(albedo, cv.coverage(d), colour)
    # the robot hand is open: only the tips of its three fingers show at the borders
    cover, colour, tips = cv.stretched_fingertips()
    paint(albedo, cover, colour)
    p.update(lp)
    p.update({"domain": "gesture", "gesture": gesture, "fingertips": tips,
              "shadow_offset": (float(shadow_dx), float(shadow_dy))})
    return finish(cv, albedo, light, rng), p


# ----------------------------------------------------------------------------------------
# object windows


def _object_shape(name, pose):
    """Top-face distance field, holes and height of one part, in its own frame (u, v).

    Returns ``(outline, holes, height, hole_kind)`` where `outline(u, v)` and `holes(u, v)`
    are signed distances and `hole_kind` is ``"blind"`` (dark), ``"through"`` (the table
    shows through, shadowed) or ``"groove"`` (a shallow darkening: the bolt's thread).
    """
    if name == "cube":
        # Baufix cube: a wooden cube with a threaded hole in every face
        outline = lambda u, v: sd_box(u, v, 12.0, 12.0, 2.0)  # noqa: E731
        holes = lambda u, v: sd_circle(u, v, 4.3)  # noqa: E731
        return outline, holes, 24.0, "blind"
    if name == "bolt":
        # Baufix bolt lying in the grip: a flat head and a threaded shaft
        side = 1.0 if pose == 0 else -1.0

        def outline(u, v):
            us = side * u
            head = sd_box(us + 13.0, v, 3.5, 7.5, 2.0)
            shaft = sd_capsule(us, v, -10.0, 0.0, 16.0, 0.0, 3.6)
            return np.minimum(head, shaft)

        def holes(u, v):  # the screw thread: shallow dark grooves across the shaft
            us = side * u
            groove = np.abs(((us + 20.0) % 2.6) - 1.3) - 0.45
            in_shaft = sd_capsule(us, v, -8.5, 0.0, 15.0, 0.0, 2.6)
            return np.maximum(groove, in_shaft)

        return outline, holes, 7.0, "groove"
    if name == "bar":
        # Baufix slotted bar with three holes
        outline = lambda u, v: sd_box(u, v, 18.0, 5.2, 5.2)  # noqa: E731
        holes = lambda u, v: np.minimum(  # noqa: E731
            sd_circle(np.abs(u) - 12.0, v, 2.6), sd_circle(u, v, 2.6))
        return outline, holes, 4.0, "through"
    if name == "nut":
        hexagon = regular_polygon(6, 10.0, 30.0 * pose)
        outline = lambda u, v: sd_polygon(u, v, hexagon)  # noqa: E731
        holes = lambda u, v: sd_circle(u, v, 4.2)  # noqa: E731
        return outline, holes, 9.0, "through"
    if name == "rhomb":
        rhomb = np.array([[16.0, 0.0], [0.0, 13.0], [-16.0, 0.0], [0.0, -13.0]])

        def holes(u, v):
            d = sd_circle(u, v, 2.2)
            d = np.minimum(d, sd_circle(np.abs(u) - 8.0, v, 2.0))
            return np.minimum(d, sd_circle(u, np.abs(v) - 6.5, 2.0))

        return (lambda u, v: sd_polygon(u, v, rhomb)), holes, 3.0, "through"
    raise AssertionError(name)  # pragma: no cover


# canonical in-plane orientation of each part in the grip: the robot hand is turned into the
# optimal grasping position for the recognised object type (paper, section 2)
_GRASP_ORIENTATION = {"cube": 0.0, "bolt": 0.0, "bar": 0.0, "nut": 0.0, "rhomb": 0.0}
_N_POSES = {"cube": 1, "bolt": 2, "bar": 1, "nut": 1, "rhomb": 1}


def _object_frame(ox, oy, rot_deg, tilt_deg, tilt_dir_deg):
    """Map image points to the part's frame: shift, turn, undo the tilt's foreshortening."""
    nx, ny = unit(tilt_dir_deg)
    squash = 1.0 / math.cos(math.radians(tilt_deg))

    def to_local(x, y):
        dx, dy = x - ox, y - oy
        along = dx * nx + dy * ny
        extra = along * (squash - 1.0)
        return frame_coords(dx + extra * nx, dy + extra * ny, 0.0, 0.0, rot_deg)

    return to_local


def _contact_radius(sdf_xy, direction_deg, tip_radius, r_min=6.0, r_max=40.0):
    """Close a finger along its ray until its tip touches the part (or fully closes)."""
    ux, uy = unit(direction_deg)
    r = np.arange(r_max, r_min - 1e-9, -0.25)
    d = sdf_xy(CX + r * ux, CY + r * uy)
    touching = np.nonzero(d <= tip_radius - 0.6)[0]  # the rubber pad is pressed a little
    return float(r[touching[0]]) if touching.size else float(r_min)


def _render_grasp(cv, name, stability, rng):
    light, lp = illumination(cv, rng)
    albedo = np.full(cv.shape, _TABLE, dtype=np.float32)
    k = STABILITY_CLASSES.index(stability)
    lo, hi = _STABILITY_BOUNDS[k]
    q = rng.uniform(lo, hi)
    # one finger (`pusher`; mostly the lone one at the top, which works against the pair at
    # the bottom) presses harder than the others: the part is pushed off the grip centre,
    # away from it, and tilts away from it
    pusher = 0 if rng.uniform() < _GRASP_JITTER["pusher_top"] else int(rng.integers(1, 3))
    away = _FINGER_DIRECTIONS[pusher] + 180.0
    w = rng.uniform(*_GRASP_JITTER["split"])  # how q splits into offset and tilt
    offset = w * q * _OFFSET_REF
    tilt = (1.0 - w) * q * _TILT_REF
    off_dir = away + rng.normal(0.0, _GRASP_JITTER["push_turn_sd"])
    tilt_dir = away + rng.normal(0.0, _GRASP_JITTER["push_turn_sd"])
    ux, uy = unit(off_dir)
    ox = CX + offset * ux + rng.normal(0.0, _GRASP_JITTER["shift_sd"])
    oy = CY + offset * uy + rng.normal(0.0, _GRASP_JITTER["shift_sd"])
    pose = int(rng.integers(_N_POSES[name]))
    rot = _GRASP_ORIENTATION[name] + rng.normal(0.0, _GRASP_JITTER["turn_sd"])
    outline, holes, height, hole_kind = _object_shape(name, pose)
    to_local = _object_frame(ox, oy, rot, tilt, tilt_dir)

    def sdf_xy(x, y):
        return outline(*to_local(x, y))

    base = _OBJECT_ALBEDO[name] * (1.0 + rng.uniform(-_GRASP_JITTER["albedo"],
                                                     _GRASP_JITTER["albedo"]))
    d_top = sdf_xy(cv.x, cv.y)
    # visible side face: the top face swept towards the tilt direction
    lift = height * math.sin(math.radians(tilt))
    nx, ny = unit(tilt_dir)
    d_side = d_top
    for f in (0.33, 0.66, 1.0):
        d_side = np.minimum(d_side, sdf_xy(cv.x - f * lift * nx, cv.y - f * lift * ny))
    # soft contact shadow to the lower right, longer for taller parts
    sx, sy = 2.0 + 0.05 * height, 2.5 + 0.05 * height
    d_sh = np.minimum(d_side, sdf_xy(cv.x - sx, cv.y - sy))
    albedo *= 1.0 - 0.35 * cv.coverage(d_sh, soft=2.5)
    paint(albedo, cv.coverage(d_side), base * 0.62)
    # top face: a tilt towards the light brightens it, away from it darkens it
    # (the top face turns away from the visible side face, i.e. towards -n)
    lx, ly = unit(-135.0)  # towards the light
    facing = 1.0 - 0.45 * math.sin(math.radians(tilt)) * (nx * lx + ny * ly)
    u, v = to_local(cv.x, cv.y)
    top = rim(d_top, base * facing * (1.0 + 0.05 * (u / 15.0)), 0.18, 1.2)
    cover_h = cv.coverage(holes(u, v))
    if hole_kind == "blind":
        top = top + (0.10 - top) * cover_h
    elif hole_kind == "through":
        top = top + (_TABLE * 0.45 - top) * cover_h
    else:  # groove
        top = top * (1.0 - 0.35 * cover_h)
    paint(albedo, cv.coverage(d_top), top)
    # the three closed fingers
    contacts = []
    for direction in _FINGER_DIRECTIONS:
        direction = direction + rng.normal(0.0, _GRASP_JITTER["finger_turn_sd"])
        tip_r = 4.6
        r_c = _contact_radius(sdf_xy, direction, tip_r)
        d, colour, tip = _robot_finger(cv, direction, r_c, tip_radius=tip_r)
        paint(albedo, cv.coverage(d), colour)
        contacts.append(tip)
    p = {
        "domain": "object",
        "object": name,
        "stability": stability,
        "pose": pose,
        "centre": (float(ox), float(oy)),
        "rotation_deg": float(rot),
        "offset_px": float(offset),
        "offset_dir_deg": float(off_dir),
        "tilt_deg": float(tilt),
        "tilt_dir_deg": float(tilt_dir),
        "instability": float(q),
        "pusher": pusher,
        "fingertips": tuple(contacts),
    }
    p.update(lp)
    return finish(cv, albedo, light, rng), p


# ----------------------------------------------------------------------------------------
# public entry point


def _check_count(name, value, minimum, extra=""):
    if (not isinstance(value, numbers.Integral) or isinstance(value, bool)
            or (value != 0 and value < minimum) or value < 0):
        raise ValueError(
            f"{name}={value!r} should be 0 or an integer >= {minimum}{extra}.")
    return int(value)


def _as_generator(random_state):
    if isinstance(random_state, np.random.RandomState):
        return np.random.default_rng(random_state.randint(0, 2**31 - 1))
    try:
        return np.random.default_rng(random_state)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"random_state={random_state!r} should be None, a non-negative int, a "
            f"numpy Generator, RandomState or SeedSequence ({exc}).") from None


def make_hand_camera_set(
    n_gestures: int = 130,
    n_grasps: int = 60,
    *,
    n_objects: int = 5,
    window: tuple[int, int] = (81, 59),
    random_state: int | np.random.Generator | None = None,
) -> SyntheticSet:
    """Generate a synthetic two-domain hand-camera image set (gestures and grasps).

    The defaults give the size of the paper's experiment: 130 gesture windows and 60 windows
    of objects in the grip, 190 in all, at 81 x 59 pixels.

    Parameters
    ----------
    n_gestures : int, default=130
        Number of gesture windows, 0 or >= 6.  Window ``i`` shows gesture
        ``GESTURE_CLASSES[i % 6]``, so the classes are as even as `n_gestures` allows.
    n_grasps : int, default=60
        Number of object windows, 0 or >= max(3, n_objects).  Window ``j`` holds object
        ``OBJECT_CLASSES[j % n_objects]`` and its stability cycles per object, so grasps are
        spread evenly over the objects and over stable / semi-stable / unstable (each
        (object, stability) pair occurs once `n_grasps` >= 3 * n_objects).
    n_objects : int, default=5
        How many of the five parts (cube, bolt, bar, nut, rhomb, in that order) are used.
    window : (int, int), default=(81, 59)
        Window size as (width, height) in pixels.  The scene is laid out in the units of the
        81 x 59 window; other sizes sample the same scene more finely or coarsely.
    random_state : int, numpy Generator, RandomState, SeedSequence or None, default=None
        Seed.  The same int gives a bit-identical set (on the same platform); every window is
        drawn from its own child stream, so a smaller set with the same seed is a prefix of a
        larger one in each domain.

    Returns
    -------
    SyntheticSet
        ``images`` (n, height, width) float32 in [0, 1]; ``X`` (n, height * width), a view of
        ``images``; ``targets`` (n, 3) object array of str (gesture, object, stability; ``""``
        where not applicable); ``params`` per-image scene parameters.  Gesture windows come
        first, then object windows.

    Notes
    -----
    Camera and scene.  The camera sits in the palm of the robot hand and looks down between
    the three fingers, which stand in an equilateral triangle (one finger at the top of the
    image, two at the lower corners).  The table is homogeneous grey under diffuse light
    from the upper left (gain +-5 %, direction +-10 deg), with lens vignetting, Gaussian
    sensor noise (sigma 0.012) and 8-bit quantisation.

    Gesture windows.  The robot hand is open (stretched), so only its three fingertips show,
    at fixed places on the image borders.  The instructor's right hand is held under it,
    roughly centred (+-3.5 px sideways, +-2.5 px up or down), of the trained size (+-10 %)
    and turned by a few degrees (sd 7 deg); the forearm (skin, then a sleeve) leaves towards
    the user at the bottom of the image.  *left*, *right*, *away*: back of the hand up, the
    index finger extended in that direction (finger sd 5 deg).  *come*: beckoning, palm up
    (so the thumb is on the other side, the palm shows its creases and the curled
    fingertips), the index hooked towards the user and seen as a short bent stub.  *up*: back
    up, the index points up at the camera and is seen as a short, foreshortened stub with a
    large near tip -- it looks similar to *come*.  *down*: back up, the index points down at
    the table and is hidden under the hand; at most its tip peeks out in front of the fist.
    Thumb pose, the curl of the other fingers, finger length, sleeve position, skin tone and
    the hand's shadow vary.

    Object windows and the stability rule.  The robot hand is turned into the grasping
    position for the part's type and closed on it, so the part lies in a canonical
    orientation (sd 1 deg; the bolt lies head left or head right).  Each finger closes along
    its ray until its tip touches the part, so the finger bars reach in from the image
    borders to the part's outline.  One finger (nine times in ten the lone top finger, which
    works against the pair at the bottom) presses harder and pushes the part off the grip
    centre by ``rho`` pixels and tilts it by ``tau`` degrees, both away from that finger (sd 8
    deg); the tilt foreshortens the top face, shows a side face (clearly for the tall cube,
    hardly for the thin plates) and changes the shading.  With the instability score::

        q = rho / 10 + tau / 32

    a grasp is *stable* for ``q < 0.5``, *semi-stable* for ``0.5 <= q < 1`` and *unstable*
    for ``q >= 1`` (up to 1.6).  ``q`` is drawn uniformly within the label's band and split
    between offset (30-45 %) and tilt, so grasps near a band edge are genuinely ambiguous,
    as the paper says of its Fig. 7.  ``params`` records ``rho`` (``offset_px``), ``tau``
    (``tilt_deg``), ``q`` (``instability``) and the pushing finger (``pusher``).

    The nuisance magnitudes were set so that the set is neither trivial nor hopeless: over
    seeds 0-2, leave-one-out gave 85-90 % gesture + object and 70-87 % stability for
    ``HandCameraClassifier(12, 8, 20)``, 73-83 % and 52-65 % for plain PCA (N_VQ = 1), and
    about 94-98 % gesture + object for an RBF-SVM on 50 principal components (vplnet 0.1.0,
    scikit-learn 1.9); most errors are among the symbolic gestures *come*, *up* and *down*.
    At this size the seed matters: one window is 0.5 %.

    Examples
    --------
    >>> from vplnet.data import make_hand_camera_set
    >>> data = make_hand_camera_set(random_state=0)
    >>> data.X.shape, data.images.shape
    ((190, 4779), (190, 59, 81))
    >>> tuple(data.targets[0]), tuple(data.targets[130])
    (('left', '', ''), ('', 'cube', 'stable'))
    """
    n_gestures = _check_count("n_gestures", n_gestures, len(GESTURE_CLASSES))
    if (not isinstance(n_objects, numbers.Integral) or isinstance(n_objects, bool)
            or not 1 <= n_objects <= len(OBJECT_CLASSES)):
        raise ValueError(
            f"n_objects={n_objects!r} should be an integer in [1, {len(OBJECT_CLASSES)}].")
    n_objects = int(n_objects)
    n_grasps = _check_count(
        "n_grasps", n_grasps, max(len(STABILITY_CLASSES), n_objects),
        f" (max(3, n_objects={n_objects}))")
    if n_gestures + n_grasps == 0:
        raise ValueError("n_gestures=0 and n_grasps=0: the set would be empty; ask for at "
                         "least 6 gestures or 3 grasps.")
    try:
        width, height = (int(w) for w in window)
        ok = width == window[0] and height == window[1] and min(width, height) >= 8
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValueError(
            f"window={window!r} should be (width, height), two integers >= 8, such as "
            "(81, 59).")
    rng = _as_generator(random_state)
    gesture_stream, grasp_stream = rng.spawn(2)
    cv = _Canvas(width, height)
    n = n_gestures + n_grasps
    images = np.empty((n, height, width), dtype=np.float32)
    targets = np.full((n, 3), "", dtype=object)
    params: list[dict[str, Any]] = []
    for i, child in enumerate(gesture_stream.spawn(n_gestures) if n_gestures else []):
        gesture = GESTURE_CLASSES[i % len(GESTURE_CLASSES)]
        images[i], p = _render_gesture(cv, gesture, child)
        targets[i, 0] = gesture
        params.append(p)
    objects = OBJECT_CLASSES[:n_objects]
    for j, child in enumerate(grasp_stream.spawn(n_grasps) if n_grasps else []):
        o, r = j % n_objects, j // n_objects
        name, stability = objects[o], STABILITY_CLASSES[(o + r) % 3]
        images[n_gestures + j], p = _render_grasp(cv, name, stability, child)
        targets[n_gestures + j, 1:] = name, stability
        params.append(p)
    X = images.reshape(n, height * width)
    return SyntheticSet(images=images, X=X, targets=targets, params=tuple(params))

