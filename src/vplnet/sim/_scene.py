"""The scene: a table, diffuse lights, the three-fingered robot hand with its palm camera.

Everything is written as MJCF in code (:func:`scene_xml`) and compiled once per
:class:`~vplnet.sim.HandCameraScene`.  Units: metres, kilograms, seconds, radians inside
MuJoCo (degrees in the public API where noted).

The robot hand (SYSTEM.md): a palm disc on a Cartesian base (a gantry: slide joints x, y,
z and a yaw hinge, each driven by a stiff position actuator, so that the hand has real
velocities and friction acts when it carries a part), three equal fingers on a circle of radius 42 mm at 120 deg, pointing down in
parallel.  Each finger has a base joint that bends it inwards (or outwards) and a second and
third joint coupled 1:1 by an equality constraint; base and second joint are driven by
position actuators (the third follows).  The camera sits in the palm, 10.5 mm off the
centre towards the lone finger (so the triangle of fingertips is centred in the picture) and
looks straight down between the fingers; with the hand stretched the three fingertips show
at the image borders: the lone finger at the top, the pair at the lower corners.  World
axes as seen in the picture with yaw 0: +x to the right, +y up (away from the user, who
stands at the bottom of the image).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

from vplnet.sim._human import human_xml
from vplnet.sim._objects import MESH_XML, object_xml

__all__ = ["CONDITION_PRESETS", "Conditions", "parse_conditions", "scene_xml"]

# -- the robot hand's geometry ---------------------------------------------------------------

FINGER_ANGLES_DEG = (90.0, 210.0, 330.0)  # lone finger at the top of the image
FINGER_RADIUS = 0.042  # mount circle
PALM_HALF_THICKNESS = 0.012
SEGMENTS = (0.058, 0.034, 0.024)  # base, middle, distal link lengths
LINK_RADIUS = 0.0085
TIP_RADIUS = 0.006
# depth of a stretched fingertip's centre below the base origin
TIP_DEPTH = PALM_HALF_THICKNESS + sum(SEGMENTS)
CAMERA_OFFSET_Y = 0.25 * FINGER_RADIUS
CAMERA_FOVY_DEG = 36.0


# -- operating conditions --------------------------------------------------------------------

@dataclass(frozen=True)
class Conditions:
    """Background and lighting of the scene.

    The paper's operating conditions are the default: a homogeneous mid-grey table under
    diffuse light from four sources, soft shadows.  The other values show what breaks.

    Parameters
    ----------
    table : float, default 0.55
        Grey value of the table (0 black .. 1 white).
    texture : {"none", "checker", "grain"}, default "none"
        ``checker``: a 2 cm black-and-white checkerboard; ``grain``: a random speckle (both
        inhomogeneous backgrounds).
    light : float, default 1.0
        Scale of every light's intensity.
    lights : int, default 4
        How many of the four overhead lights are on (1 gives one-sided light).
    spot : bool, default False
        Replace the overhead lights by one hard spot light from the side (strong shadows).
    shadows : bool, default False
        Cast shadows (from two of the overhead lights, or from the spot light).
    jitter : float, default 0.08
        Relative sd of the per-image light intensity jitter.
    """

    table: float = 0.55
    texture: str = "none"
    light: float = 1.0
    lights: int = 4
    spot: bool = False
    shadows: bool = False
    jitter: float = 0.08

    def __post_init__(self):
        if not 0.0 <= self.table <= 1.0:
            raise ValueError(f"conditions: table={self.table!r} should be in [0, 1]")
        if self.texture not in ("none", "checker", "grain"):
            raise ValueError(f"conditions: texture={self.texture!r} should be none, "
                             "checker or grain")
        if not 0.0 < self.light <= 3.0:
            raise ValueError(f"conditions: light={self.light!r} should be in (0, 3]")
        if self.lights not in (1, 2, 3, 4):
            raise ValueError(f"conditions: lights={self.lights!r} should be 1, 2, 3 or 4")
        if not 0.0 <= self.jitter <= 0.5:
            raise ValueError(f"conditions: jitter={self.jitter!r} should be in [0, 0.5]")

    def to_dict(self):
        return asdict(self)


CONDITION_PRESETS = {
    "paper": Conditions(),
    "dark-table": Conditions(table=0.12),
    "bright-table": Conditions(table=0.9),
    "checker": Conditions(texture="checker"),
    "grain": Conditions(texture="grain"),
    "dim": Conditions(light=0.4),
    "one-light": Conditions(lights=1),
    "spot": Conditions(spot=True, shadows=True),
    "shadows": Conditions(shadows=True),
}

_BOOL = {"1": True, "true": True, "yes": True, "0": False, "false": False, "no": False}


def parse_conditions(text):
    """``"paper"``, a preset name, or ``PRESET,key=value,...`` / ``key=value,...``.

    Raises
    ------
    ValueError
        An unknown preset or key, or a bad value (named).
    """
    if isinstance(text, Conditions):
        return text
    if text is None or text == "":
        return Conditions()
    base, changes = Conditions(), {}
    names = {f for f in Conditions.__dataclass_fields__}
    for k, part in enumerate(p.strip() for p in str(text).split(",")):
        key, eq, value = part.partition("=")
        key = key.strip()
        if not eq:
            if k == 0 and key in CONDITION_PRESETS:
                base = CONDITION_PRESETS[key]
                continue
            raise ValueError(
                f"conditions: {part!r} is neither a preset ({', '.join(CONDITION_PRESETS)}) "
                "nor key=value")
        if key not in names:
            raise ValueError(f"conditions: unknown key {key!r}; expected one of "
                             f"{', '.join(sorted(names))}")
        value = value.strip()
        kind = type(getattr(base, key))
        try:
            if kind is bool:
                changes[key] = _BOOL[value.lower()]
            elif kind is int:
                changes[key] = int(value)
            elif kind is float:
                changes[key] = float(value)
            else:
                changes[key] = value
        except (KeyError, ValueError):
            raise ValueError(f"conditions: {key}={value!r} is not a valid "
                             f"{'0/1' if kind is bool else kind.__name__}") from None
    return replace(base, **changes)


# -- MJCF ---------------------------------------------------------------------------------


def _finger_xml(i, angle_deg):
    a = math.radians(angle_deg)
    x, y = FINGER_RADIUS * math.cos(a), FINGER_RADIUS * math.sin(a)
    # the tangential axis: a positive angle bends the finger towards the palm's axis
    ax, ay = -math.sin(a), math.cos(a)
    l1, l2, l3 = SEGMENTS
    metal = 'rgba="0.30 0.31 0.33 1"'
    return (
        f'<body name="f{i}_1" pos="{x:.5f} {y:.5f} {-PALM_HALF_THICKNESS}" gravcomp="1">'
        f'<joint name="f{i}_base" axis="{ax:.5f} {ay:.5f} 0" range="-0.35 1.0" '
        'damping="0.05" armature="0.001"/>'
        f'<geom name="f{i}_link1" type="capsule" fromto="0 0 0 0 0 {-l1}" '
        f'size="{LINK_RADIUS}" mass="0.03" {metal}/>'
        f'<body name="f{i}_2" pos="0 0 {-l1}" gravcomp="1">'
        f'<joint name="f{i}_mid" axis="{ax:.5f} {ay:.5f} 0" range="-0.2 1.2" '
        'damping="0.03" armature="0.001"/>'
        f'<geom name="f{i}_link2" type="capsule" fromto="0 0 0 0 0 {-l2}" '
        f'size="{LINK_RADIUS * 0.95:.5f}" mass="0.015" {metal}/>'
        f'<body name="f{i}_3" pos="0 0 {-l2}" gravcomp="1">'
        f'<joint name="f{i}_dist" axis="{ax:.5f} {ay:.5f} 0" range="-0.2 1.2" '
        'damping="0.03" armature="0.001"/>'
        f'<geom name="f{i}_link3" type="capsule" fromto="0 0 0 0 0 {-l3}" '
        f'size="{LINK_RADIUS * 0.9:.5f}" mass="0.01" {metal}/>'
        f'<geom name="f{i}_tip" type="sphere" size="{TIP_RADIUS}" pos="0 0 {-l3}" '
        'mass="0.005" rgba="0.08 0.08 0.09 1" condim="4" friction="1.2 0.02 0.001"/>'
        '</body></body></body>')


def _lights_xml(c):
    s = c.light
    if c.spot:
        return (f'<light name="light0" pos="0.6 -0.4 0.7" dir="-0.6 0.4 -0.7" '
                f'diffuse="{0.9 * s:.3f} {0.9 * s:.3f} {0.9 * s:.3f}" '
                'specular="0.1 0.1 0.1" cutoff="30" exponent="8" '
                f'castshadow="{str(c.shadows).lower()}"/>')
    out = []
    # four lights above the table, around the working area, tilted towards its centre
    for k, (x, y) in enumerate(((-0.6, 0.5), (0.6, 0.5), (-0.5, -0.6), (0.55, -0.5))):
        if k >= c.lights:
            break
        d = 0.25 * s
        shadow = str(c.shadows and k < 2).lower()
        out.append(
            f'<light name="light{k}" pos="{x} {y} 1.6" dir="{-x:.2f} {-y:.2f} -1.6" '
            f'directional="true" diffuse="{d:.3f} {d:.3f} {d:.3f}" '
            f'specular="0.03 0.03 0.03" castshadow="{shadow}"/>')
    return "".join(out)


def scene_xml(conditions=None):
    """The whole scene as an MJCF string."""
    c = parse_conditions(conditions)
    g = c.table
    if c.texture == "checker":
        texture = ('<texture name="table_tex" type="2d" builtin="checker" width="64" '
                   'height="64" rgb1="0.92 0.92 0.92" rgb2="0.08 0.08 0.08"/>'
                   '<material name="table_mat" texture="table_tex" texrepeat="50 50" '
                   'specular="0.05"/>')
    elif c.texture == "grain":
        texture = ('<texture name="table_tex" type="2d" builtin="flat" mark="random" '
                   f'random="0.25" width="512" height="512" rgb1="{g} {g} {g}" '
                   'markrgb="0.05 0.05 0.05"/>'
                   '<material name="table_mat" texture="table_tex" texrepeat="4 4" '
                   'specular="0.05"/>')
    else:
        texture = (f'<material name="table_mat" rgba="{g} {g} {g} 1" specular="0.05" '
                   'shininess="0.1"/>')
    ambient = 0.25 * c.light if not c.spot else 0.08 * c.light
    fingers = "".join(_finger_xml(i, a) for i, a in enumerate(FINGER_ANGLES_DEG))
    actuators = "".join(
        f'<position name="f{i}_base_act" joint="f{i}_base" kp="4.0" kv="0.04" '
        'ctrlrange="-0.35 1.0" forcerange="-0.5 0.5"/>'
        f'<position name="f{i}_mid_act" joint="f{i}_mid" kp="1.0" kv="0.01" '
        'ctrlrange="-0.2 1.2" forcerange="-0.4 0.4"/>' for i in range(3))
    couplings = "".join(
        f'<joint joint1="f{i}_dist" joint2="f{i}_mid" polycoef="0 1 0 0 0" '
        'solref="0.005 1"/>' for i in range(3))
    excludes = "".join(f'<exclude body1="hand_base" body2="f{i}_1"/>' for i in range(3))
    return f"""
<mujoco model="vplnet_hand_camera">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="4"/>
  <visual>
    <quality shadowsize="1024" offsamples="4"/>
    <headlight ambient="{ambient:.3f} {ambient:.3f} {ambient:.3f}" diffuse="0 0 0"
      specular="0 0 0"/>
    <map znear="0.01" zfar="40" shadowclip="0.3"/>
    <global offwidth="1024" offheight="1024"/>
  </visual>
  <asset>{texture}{MESH_XML}</asset>
  <worldbody>
    {_lights_xml(c)}
    <geom name="table" type="plane" size="3 3 0.1" material="table_mat"
      friction="0.6 0.005 0.0001"/>
    <body name="hand_base" pos="0 0 0" gravcomp="1">
      <joint name="base_x" type="slide" axis="1 0 0" armature="0.5" damping="2"/>
      <joint name="base_y" type="slide" axis="0 1 0" armature="0.5" damping="2"/>
      <joint name="base_z" type="slide" axis="0 0 1" armature="0.5" damping="2"/>
      <joint name="base_yaw" type="hinge" axis="0 0 1" armature="0.01" damping="0.05"/>
      <geom name="palm" type="cylinder" size="0.058 {PALM_HALF_THICKNESS}"
        rgba="0.55 0.56 0.58 1" contype="0" conaffinity="0" mass="0.4"/>
      <camera name="palm_camera" pos="0 {CAMERA_OFFSET_Y:.5f} {-PALM_HALF_THICKNESS - 1e-4}"
        fovy="{CAMERA_FOVY_DEG}"/>
      {fingers}
    </body>
    {object_xml()}
    {human_xml()}
  </worldbody>
  <contact>{excludes}</contact>
  <equality>{couplings}</equality>
  <actuator>
    <position name="base_x_act" joint="base_x" kp="4000" kv="150"/>
    <position name="base_y_act" joint="base_y" kp="4000" kv="150"/>
    <position name="base_z_act" joint="base_z" kp="4000" kv="150"/>
    <position name="base_yaw_act" joint="base_yaw" kp="60" kv="2"/>
    {actuators}
  </actuator>
</mujoco>
"""
