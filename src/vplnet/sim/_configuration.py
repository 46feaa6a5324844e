"""The paper's stability label: a judgement of the grasp *configuration* when the picture is
taken (after closing, before lifting), from the fingertips' contacts with the part.

Heidemann & Ritter (2003) define the stability classes per object by how the fingers sit on
it (Fig. 4, a Baufix cube: *stable* when all fingers grip into a hole, *semi-stable* when one
finger has lost its grip; Fig. 7: *stable* since the fingers are in the holes, *unstable*
because one finger pushes the part out of the other two).  That is a person's judgement of
the configuration, not the result of a lift.  Here it is computed from MuJoCo's contacts:

* a finger **grips** when its distal phalanx (the fingertip ball or the distal link) touches
  the part on one of the part's **grip faces** (:data:`GRIP_FACES`) -- squarely (the contact
  normal within :data:`FACE_TOL_DEG` of the face's normal; for a round face, within
  :data:`ROUND_TOL_DEG` of perpendicular to its axis, which leaves out end caps), inside the
  face's **zone** (for the cube: over the face's hole; for the bar: not past its end), with
  the face turned towards the finger (its normal within :data:`PRESS_TOL_DEG` of the
  direction the finger closes from: the finger presses on it, it does not rub along it) and
  standing (the normal within :data:`LEVEL_TOL_DEG` of horizontal: a finger on top of the
  part pushes it down, it does not hold it);
* **stable**: all three fingers grip; **semi-stable**: two do (one has lost its grip, Fig.
  4 middle and right); **unstable**: one or none (two or more have lost it, so the part is
  pushed out of or hangs in the rest of the grip, Fig. 7 (2)).

The grip faces follow the parts' shapes (``_objects.py``) and where a centred, aligned grasp
puts the fingers (so such a grasp of every part is stable, ``tests/sim/test_configuration.py``).
The parts' holes are painted (visual geoms, no contacts) and our fingers close at the height
of the table, below the cube's side holes, so "into a hole" is read across the hole's width:
the fingertip's horizontal offset from the hole's centre line is at most the hole's radius
plus the tip's (5.5 + 6 mm), i.e. the tip is over the hole.  See docs/sim.md for the table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vplnet.sim._scene import FINGER_ANGLES_DEG, TIP_RADIUS

__all__ = ["CONFIGURATION_LABELS", "FACE_TOL_DEG", "GRIP_FACES", "GripFace",
           "LEVEL_TOL_DEG", "PRESS_TOL_DEG", "ROUND_TOL_DEG", "GraspConfiguration",
           "configuration_label", "grasp_configuration"]

FACE_TOL_DEG = 20.0  # contact normal to a flat grip face's normal (corners and edges: more)
ROUND_TOL_DEG = 30.0  # contact normal to the plane perpendicular to a round face's axis
PRESS_TOL_DEG = 75.0  # face normal to the finger's outward direction (by design up to 60)
LEVEL_TOL_DEG = 45.0  # contact normal to the horizontal
CUBE_HOLE_RADIUS = 0.0055
HOLE_REACH = CUBE_HOLE_RADIUS + TIP_RADIUS  # the tip over the hole: 11.5 mm

#: how many fingers grip -> the label
CONFIGURATION_LABELS = {3: "stable", 2: "semi-stable", 1: "unstable", 0: "unstable"}


@dataclass(frozen=True)
class GripFace:
    """A face of a part that a fingertip can grip (part frame, metres).

    Attributes
    ----------
    name : str
        What it is, e.g. ``"+x hole"`` (stored per finger in ``scene.jsonl``).
    geom : str
        The part's geom it lies on.
    normal : tuple of 3 floats
        Outward unit normal; for a round face (``round=True``) its axis instead.
    round : bool
        A round face (the bolt's shaft and head): any normal perpendicular to ``normal``.
    centre : tuple of 3 floats
        Centre of the face's zone.
    half_width : float
        The zone: the contact's offset from ``centre`` along the face's horizontal
        direction (for a round face: along its axis) is at most this; ``inf``: the whole
        face.
    """

    name: str
    geom: str
    normal: tuple
    round: bool = False
    centre: tuple = (0.0, 0.0, 0.0)
    half_width: float = math.inf


def _cube():
    s = 0.015
    faces = []
    for name, n in (("+x", (1, 0, 0)), ("-x", (-1, 0, 0)), ("+y", (0, 1, 0)),
                    ("-y", (0, -1, 0)), ("+z", (0, 0, 1))):  # the five faces with a hole
        faces.append(GripFace(f"{name} hole", "cube_body", n,
                              centre=tuple(s * v for v in n), half_width=HOLE_REACH))
    return tuple(faces)


def _nut():
    return tuple(GripFace(f"flat {a}", "nut_body",
                          (math.cos(math.radians(a)), math.sin(math.radians(a)), 0.0))
                 for a in range(30, 360, 60))


def _rhomb():
    a, b = 0.032, 0.018
    h = math.hypot(a, b)
    return tuple(GripFace(f"edge {'+' if sx > 0 else '-'}x{'+' if sy > 0 else '-'}y",
                          "rhomb_body", (sx * b / h, sy * a / h, 0.0))
                 for sx in (1, -1) for sy in (1, -1))


#: the grip faces of each part (see docs/sim.md)
GRIP_FACES: dict[str, tuple[GripFace, ...]] = {
    # a hole in each side face and the top: the tip over the hole (Fig. 4)
    "cube": _cube(),
    # the shaft's cylinder (not its rounded end), the head's six flats, behind the head
    "bolt": (GripFace("shaft", "bolt_shaft", (1.0, 0.0, 0.0), round=True,
                      centre=(0.006, 0.0, -0.0055), half_width=0.021),
             GripFace("head side", "bolt_head", (1.0, 0.0, 0.0), round=True),
             GripFace("head end", "bolt_head", (-1.0, 0.0, 0.0))),
    # the two long sides, the tip not past the bar's end (42 mm - the tip's radius)
    "bar": (GripFace("+y side", "bar_body", (0.0, 1.0, 0.0), centre=(0.0, 0.008, 0.0),
                     half_width=0.042 - TIP_RADIUS),
            GripFace("-y side", "bar_body", (0.0, -1.0, 0.0), centre=(0.0, -0.008, 0.0),
                     half_width=0.042 - TIP_RADIUS)),
    # the six flats (a corner gives a normal between two flats, 30 deg from each)
    "nut": _nut(),
    # the four edges (the acute corners give normals 30 deg or more from an edge's)
    "rhomb": _rhomb(),
}


@dataclass(frozen=True)
class GraspConfiguration:
    """The grasp's configuration when the picture is taken.

    Attributes
    ----------
    label : str
        ``stable``, ``semi-stable`` or ``unstable`` (:data:`CONFIGURATION_LABELS`).
    grips : tuple of 3 (str or None)
        Per finger (the lone finger first, then the pair), the grip face it grips, or None.
    reasons : tuple of 3 str
        Per finger, ``"grips"`` or why not: ``"no contact"`` (the fingertip does not touch
        the part), ``"on top"`` (it touches only from above), ``"off the face"`` (on a
        corner, an edge, an end cap or a face that is not a grip face), ``"off the zone"``
        (on a grip face, but not over its hole / past the bar's end), ``"not facing"`` (the
        face does not face the finger).
    """

    label: str
    grips: tuple
    reasons: tuple

    @property
    def n_grips(self):
        return sum(g is not None for g in self.grips)


def configuration_label(n_grips):
    """The label for ``n_grips`` fingers that grip (0-3)."""
    return CONFIGURATION_LABELS[int(n_grips)]


# the order in which a finger's best failure is reported (later: closer to a grip)
_REASONS = ("no contact", "on top", "off the face", "not facing", "off the zone")


def _judge(face, pos, n_part, n_world, r_o, p_o, outward):
    """Why the contact (pos world, normal n_part / n_world) is not a grip on ``face``, or
    None when it is."""
    axis = np.asarray(face.normal, float)
    if face.round:
        off = math.degrees(math.asin(min(1.0, abs(float(n_part @ axis)))))
        if off > ROUND_TOL_DEG:
            return "off the face"
    else:
        cos = float(np.clip(n_part @ axis, -1.0, 1.0))
        if math.degrees(math.acos(cos)) > FACE_TOL_DEG:
            return "off the face"
    h = n_world[:2] / max(float(np.linalg.norm(n_world[:2])), 1e-12)
    if math.degrees(math.acos(float(np.clip(h @ outward, -1.0, 1.0)))) > PRESS_TOL_DEG:
        return "not facing"
    if math.isfinite(face.half_width):
        d = pos - (p_o + r_o @ np.asarray(face.centre, float))
        if face.round:
            t = float(d @ (r_o @ axis))
        else:
            e = np.cross(r_o @ axis, (0.0, 0.0, 1.0))
            t = float(d @ (e / max(float(np.linalg.norm(e)), 1e-12)))
        if abs(t) > face.half_width:
            return "off the zone"
    return None


def grasp_configuration(scene):
    """Judge the grasp on ``scene`` now (a part placed, the fingers closed on it).

    Returns
    -------
    GraspConfiguration
    """
    mj, m, d = scene._mj, scene.model, scene.data
    name = scene.object
    faces = GRIP_FACES[name]
    obj = set(scene.object_geom_ids())
    geom_name = {g: mj.mj_id2name(m, mj.mjtObj.mjOBJ_GEOM, g) or "" for g in obj}
    distal = {}
    for i in range(3):
        for g in scene.geom_ids(f"f{i}_tip") + scene.geom_ids(f"f{i}_link3"):
            distal[g] = i
    p_o, r_o = scene.object_pose()
    _, r_h = scene.hand_pose()
    outward = []
    for a in FINGER_ANGLES_DEG:
        u = r_h @ np.array([math.cos(math.radians(a)), math.sin(math.radians(a)), 0.0])
        outward.append(u[:2] / np.linalg.norm(u[:2]))
    grips, reasons = [None] * 3, ["no contact"] * 3
    for c in d.contact[:d.ncon]:
        g1, g2 = int(c.geom1), int(c.geom2)
        if g1 in obj and g2 in distal:
            part_geom, i, n_world = g1, distal[g2], np.array(c.frame[:3])
        elif g2 in obj and g1 in distal:  # the normal points from geom1 to geom2
            part_geom, i, n_world = g2, distal[g1], -np.array(c.frame[:3])
        else:
            continue
        if grips[i] is not None:
            continue
        n_part = r_o.T @ n_world
        pos = np.array(c.pos)
        best = "off the face"
        if abs(float(n_world[2])) > math.sin(math.radians(LEVEL_TOL_DEG)):
            best, faces_here = "on top", ()
        else:
            faces_here = faces
        for face in faces_here:
            if face.geom != geom_name[part_geom]:
                continue
            why = _judge(face, pos, n_part, n_world, r_o, p_o, outward[i])
            if why is None:
                grips[i] = face.name
                best = "grips"
                break
            if _REASONS.index(why) > _REASONS.index(best):
                best = why
        if best == "grips" or _REASONS.index(reasons[i]) < _REASONS.index(best):
            reasons[i] = best
    return GraspConfiguration(label=configuration_label(sum(g is not None for g in grips)),
                              grips=tuple(grips), reasons=tuple(reasons))
