"""The five graspable parts, in the spirit of the paper's Baufix toy parts.

Each part is one free body built from MuJoCo primitives (and, for the two prisms, a convex
mesh) with a real mass and friction; dark *visual-only* geoms (no contact, no mass) show
holes and slots, so that the parts differ in outline, size, grey value and inner structure as
seen from the hand camera.  All sizes are in metres, masses in kilograms.

=======  ==========================================  =======  =========================
name     shape                                       mass     look (grey value)
=======  ==========================================  =======  =========================
cube     3.0 cm cube, a hole in every face           24 g     yellow (light)
bolt     shaft 1.5 x 5.6 cm + hexagon head 2.6 cm    18 g     red-orange shaft, dark head
bar      slotted bar 8.4 x 1.6 x 1.2 cm, 3 holes     14 g     blue (dark)
nut      hexagon nut 2.8 cm across, 1.4 cm high      12 g     orange, a dark bore
rhomb    rhomb plate 6.4 x 3.6 x 1.0 cm, one hole    10 g     green (mid)
=======  ==========================================  =======  =========================

The *grasp frame* of a part is its body frame: the hand grasps it best centred on the body
origin with its own x axis along the part's x axis (the long axis of bolt, bar and rhomb).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["OBJECTS", "ObjectSpec", "object_xml"]


@dataclass(frozen=True)
class ObjectSpec:
    """What the scene needs of a part: its name, resting height and the XML of its body."""

    name: str
    rest_z: float  # height of the body origin above the table when it lies still
    grip: tuple  # fingertip centres' distance from the grip centre at contact: (lone, pair)
    mass: float


def _hexagon(r, h, phase=0.0):
    pts = []
    for z in (-h, h):
        for k in range(6):
            a = phase + k * math.pi / 3
            pts.append(f"{r * math.cos(a):.5f} {r * math.sin(a):.5f} {z:.5f}")
    return " ".join(pts)


def _rhomb(a, b, h):
    pts = []
    for z in (-h, h):
        for x, y in ((a, 0), (0, b), (-a, 0), (0, -b)):
            pts.append(f"{x:.5f} {y:.5f} {z:.5f}")
    return " ".join(pts)


# the meshes the parts use, declared once in <asset>
MESH_XML = (
    f'<mesh name="nut_hex" vertex="{_hexagon(0.014, 0.007)}"/>'
    f'<mesh name="bolt_head_hex" vertex="{_hexagon(0.013, 0.005, math.pi / 6)}"/>'
    f'<mesh name="rhomb_plate" vertex="{_rhomb(0.032, 0.018, 0.005)}"/>'
)

_DARK = 'rgba="0.06 0.05 0.05 1" contype="0" conaffinity="0" density="0" group="1"'
_FRICTION = 'friction="0.9 0.01 0.0005"'

OBJECTS: dict[str, ObjectSpec] = {
    "cube": ObjectSpec("cube", 0.015, (0.021, 0.0242), 0.024),
    "bolt": ObjectSpec("bolt", 0.013, (0.0135, 0.027), 0.018),
    "bar": ObjectSpec("bar", 0.006, (0.014, 0.028), 0.014),
    "nut": ObjectSpec("nut", 0.007, (0.018, 0.019), 0.012),
    "rhomb": ObjectSpec("rhomb", 0.005, (0.024, 0.022), 0.010),
}


def _geoms(name):
    """The geoms of part ``name`` (XML) in its body frame."""
    if name == "cube":
        s = 0.015
        holes = "".join(
            f'<geom type="cylinder" size="0.0055 0.0006" pos="{p}" euler="{e}" {_DARK}/>'
            for p, e in ((f"0 0 {s}", "0 0 0"), (f"{s} 0 0", "0 1.5708 0"),
                         (f"{-s} 0 0", "0 1.5708 0"), (f"0 {s} 0", "1.5708 0 0"),
                         (f"0 {-s} 0", "1.5708 0 0")))
        return (f'<geom name="cube_body" type="box" size="{s} {s} {s}" mass="0.024" '
                f'rgba="0.93 0.80 0.18 1" {_FRICTION}/>' + holes)
    if name == "bolt":
        return ('<geom name="bolt_shaft" type="capsule" size="0.0075 0.021" euler="0 1.5708 0" '
                f'pos="0.006 0 -0.0055" mass="0.011" rgba="0.85 0.30 0.12 1" {_FRICTION}/>'
                '<geom name="bolt_head" type="mesh" mesh="bolt_head_hex" euler="0 1.5708 0" '
                f'pos="-0.021 0 0" mass="0.007" rgba="0.35 0.14 0.08 1" {_FRICTION}/>'
                '<geom type="box" size="0.0012 0.0085 0.0015" pos="-0.0262 0 0" '
                f'{_DARK}/>'
                # the thread: dark rings along the shaft
                + "".join(f'<geom type="cylinder" size="0.0077 0.0006" euler="0 1.5708 0" '
                          f'pos="{0.004 + 0.006 * k:.4f} 0 -0.0055" {_DARK}/>'
                          for k in range(5)))
    if name == "bar":
        holes = "".join(
            f'<geom type="cylinder" size="0.0045 0.0006" pos="{x} 0 0.006" {_DARK}/>'
            for x in (-0.028, 0.0, 0.028))
        return ('<geom name="bar_body" type="box" size="0.042 0.008 0.006" mass="0.014" '
                f'rgba="0.12 0.30 0.78 1" {_FRICTION}/>' + holes)
    if name == "nut":
        return ('<geom name="nut_body" type="mesh" mesh="nut_hex" mass="0.012" '
                f'rgba="0.95 0.55 0.10 1" {_FRICTION}/>'
                f'<geom type="cylinder" size="0.0065 0.0006" pos="0 0 0.007" {_DARK}/>')
    if name == "rhomb":
        return ('<geom name="rhomb_body" type="mesh" mesh="rhomb_plate" mass="0.010" '
                f'rgba="0.20 0.62 0.25 1" {_FRICTION}/>'
                f'<geom type="cylinder" size="0.005 0.0006" pos="0 0 0.005" {_DARK}/>')
    raise KeyError(name)


def parked_position(k):
    """Where part ``k`` waits, on the floor far outside every view."""
    return (3.0 + 0.3 * k, 3.0, 0.05)


def object_xml():
    """The five parts as free bodies named ``obj_<name>``, parked out of view."""
    out = []
    for k, name in enumerate(OBJECTS):
        x, y, z = parked_position(k)
        out.append(f'<body name="obj_{name}" pos="{x} {y} {z}">'
                   f'<freejoint name="obj_{name}_free"/>{_geoms(name)}</body>')
    return "".join(out)
