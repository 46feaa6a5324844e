"""One grasp episode: the paper's configuration label and the physical outcome.

The episode (simulated physics, timestep 2 ms, 900 steps = 1.8 s in all):

1. the part lies on the table at the origin, turned by its pose yaw;
2. the stretched hand hovers 5 cm above it, shifted by the grasp *offset* (in the part's
   grasp frame) and turned by the *yaw error* relative to the part's grasp orientation;
3. it is lowered in 0.3 s until the fingertips clear the table by 1.5 mm (150 steps);
4. the fingers close in 0.3 s and settle for 0.1 s (200 steps): the base joints bend
   towards a target beyond the part (so each finger that touches presses with up to
   0.6 N m), the coupled joints curl by 0.15 rad.  **The training image is taken here**,
   closed and before lifting, as in the paper;
5. the hand lifts by 8 cm in 0.3 s (150 steps), then shakes: +-12 mm sideways and
   +-8 mm up and down at 3 Hz for 0.5 s (250 steps), and holds still for 0.1 s (50 steps).

Two labels come out of it.  The **configuration** (the paper's stability label, the
``stability`` column of a generated set) judges how the fingers sit on the part when the
picture is taken, from the contacts: see :mod:`vplnet.sim._configuration`.  The **outcome**
(``GraspOutcome.label``, the ``outcome`` column) is what lifting and shaking did; it compares
the part's pose in the hand's frame before lifting and after shaking:

* **unstable** -- the part is lost: its centre is less than 3 cm above the table at the end
  (a part carried 8 cm up would be at least 8 cm up);
* **semi-stable** -- held, but it moved in the grip by more than ``SLIP_MM`` = 3 mm or turned
  by more than ``TILT_DEG`` = 8 deg;
* **stable** -- held and it stayed put (both below the thresholds).

The thresholds were set from the distribution of slip and tilt of the held parts (seed 0,
60 grasps: slip 0.6-3 mm and tilt 1-7 deg for most, a tail up to 22 mm / 55 deg, mostly the
round bolt rolling in the grip), so that all three classes occur with the default offset
distribution; see docs/sim.md for the measured label distribution.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from vplnet.sim._configuration import grasp_configuration
from vplnet.sim._objects import OBJECTS
from vplnet.sim._scene import FINGER_RADIUS, TIP_DEPTH

__all__ = ["LOST_HEIGHT", "SLIP_MM", "TILT_DEG", "GraspOutcome", "draw_grasp", "run_grasp"]

SLIP_MM = 3.0
TILT_DEG = 8.0
LOST_HEIGHT = 0.03
LIFT = 0.08
PRESHAPE_GAP = 0.007  # tips this far outside the part before lowering (m)
SQUEEZE = 0.010  # closing target this far inside the part's outline, so the fingers press
CLOSE_MID = 0.10
TIP_CLEARANCE = 0.0008
_ARM = TIP_DEPTH - 0.012  # base joint to fingertip centre (m)


def _per_finger(grip):
    lone, pair = grip
    return (lone, pair, pair)


def _base_angle(radius):
    """Base-joint angle that brings a stretched finger's tip to ``radius`` from the axis."""

    return math.asin(float(np.clip((FINGER_RADIUS - radius) / _ARM, -0.3, 0.9)))

# the grasp offset distribution (m): a centred grasp is stable, a far-off one loses the part
OFFSET_SD = 0.010
YAW_SD_DEG = 12.0


@dataclass
class GraspOutcome:
    """What one grasp episode gave.

    Attributes
    ----------
    label : str
        The physical outcome: ``stable``, ``semi-stable`` or ``unstable`` (lifting and
        shaking; the ``outcome`` column of a generated set).
    image : ndarray (height, width, 3) uint8
        The hand camera after closing, before lifting.
    slip_mm, tilt_deg : float
        How far the part moved / turned in the hand's frame between image and end.
    height : float
        The part's centre above the table at the end (m).
    contacts : int
        Fingertips (or finger links) touching the part when the image was taken.
    params : dict
        The episode's parameters (object, offset, yaw error, pose yaw).
    configuration : str
        The paper's label, judged from the grasp's configuration when the image was taken
        (:func:`vplnet.sim._configuration.grasp_configuration`; the ``stability`` column of
        a generated set).
    grips : tuple of 3 (str or None)
        Per finger (lone finger first) the grip face it gripped at the image, or None.
    grip_reasons : tuple of 3 str
        Per finger ``"grips"`` or why it did not (``"no contact"``, ``"on top"``, ...).
    """

    label: str
    image: np.ndarray
    slip_mm: float
    tilt_deg: float
    height: float
    contacts: int
    params: dict = field(default_factory=dict)
    configuration: str = ""
    grips: tuple = ()
    grip_reasons: tuple = ()


def draw_grasp(name, rng):
    """Draw the parameters of one grasp of part ``name``.

    The offset (dx, dy) of the hand from the part's grasp centre, in the part's frame, is
    normal with sd 10 mm in each direction; the yaw error is normal with sd 12 deg; the part
    lies turned by a uniform pose yaw (any for cube and nut; for the others the hand turns
    with it, so only the error matters).
    """
    if name not in OBJECTS:
        raise ValueError(f"object {name!r} is not one of {', '.join(OBJECTS)}")
    return {"object": name,
            "dx": float(rng.normal(0.0, OFFSET_SD)),
            "dy": float(rng.normal(0.0, OFFSET_SD)),
            "yaw_error": float(rng.normal(0.0, YAW_SD_DEG)),
            "pose_yaw": float(rng.uniform(-180.0, 180.0))}


def _relative(scene):
    p_h, r_h = scene.hand_pose()
    p_o, r_o = scene.object_pose()
    return r_h.T @ (p_o - p_h), r_h.T @ r_o


def _contacts(scene):
    """How many of the three fingers touch the part now."""
    d = scene.data
    obj = set(scene.object_geom_ids())
    finger = {g: i for i in range(3) for g in scene.geom_ids(f"f{i}_")}
    touching = set()
    for c in d.contact[:d.ncon]:
        g1, g2 = int(c.geom1), int(c.geom2)
        if g1 in obj and g2 in finger:
            touching.add(finger[g2])
        elif g2 in obj and g1 in finger:
            touching.add(finger[g1])
    return len(touching)


def run_grasp(scene, params, *, render=True, light_factors=None):
    """Run one grasp episode on ``scene`` with ``params`` from :func:`draw_grasp`.

    ``light_factors`` (one per light) scale the lights for the picture.  Returns a
    :class:`GraspOutcome`.
    """
    name = params["object"]
    spec = OBJECTS[name]
    scene.reset()
    if light_factors is not None:
        scene.set_light_factors(light_factors)
    pose_yaw = params["pose_yaw"]
    scene.place_object(name, 0.0, 0.0, pose_yaw)
    a = math.radians(pose_yaw)
    c, s = math.cos(a), math.sin(a)
    x = c * params["dx"] - s * params["dy"]
    y = s * params["dx"] + c * params["dy"]
    yaw = pose_yaw + params["yaw_error"]
    # pre-shape in the air for the part's type: each tip PRESHAPE_GAP outside its contact
    # radius; then lower until the lowest tip clears the table by TIP_CLEARANCE
    pre = np.array([_base_angle(r + PRESHAPE_GAP) for r in _per_finger(spec.grip)])
    close = np.array([_base_angle(r - SQUEEZE) for r in _per_finger(spec.grip)])
    z_hover = TIP_DEPTH + 2 * spec.rest_z + 0.05
    scene.set_base(x, y, z_hover, yaw)
    scene.set_fingers(pre, 0.0)
    scene.step(0.15)
    drop = float(scene.tip_heights().min()) - TIP_CLEARANCE
    scene.move_base(dz=-drop, duration=0.3)
    scene.set_fingers(close, CLOSE_MID)
    scene.step(0.4)
    image = scene.render() if render else None
    contacts = _contacts(scene)
    config = grasp_configuration(scene)
    p0, r0 = _relative(scene)
    scene.move_base(dz=LIFT, duration=0.3)
    x0, y0, z0, yaw0 = scene.base_target
    n = round(0.5 / scene.model.opt.timestep)
    dt = scene.model.opt.timestep
    mj = scene._mj
    for k in range(1, n + 1):
        t = k * dt
        env = math.sin(math.pi * k / n)  # fade in and out
        scene.drive_base(x0 + 0.012 * env * math.sin(2 * math.pi * 3 * t), y0,
                         z0 + 0.008 * env * math.sin(2 * math.pi * 3 * t + 1.0), yaw0)
        mj.mj_step(scene.model, scene.data)
    scene.step(0.1)
    p1, r1 = _relative(scene)
    slip = 1000.0 * float(np.linalg.norm(p1 - p0))
    cos_t = (np.trace(r0.T @ r1) - 1.0) / 2.0
    tilt = math.degrees(math.acos(float(np.clip(cos_t, -1.0, 1.0))))
    height = float(scene.object_pose()[0][2])
    if height < LOST_HEIGHT:
        label = "unstable"
    elif slip > SLIP_MM or tilt > TILT_DEG:
        label = "semi-stable"
    else:
        label = "stable"
    return GraspOutcome(label=label, image=image, slip_mm=slip, tilt_deg=tilt, height=height,
                        contacts=contacts, params=dict(params),
                        configuration=config.label, grips=config.grips,
                        grip_reasons=config.reasons)
