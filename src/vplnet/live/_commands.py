"""Commands: a gesture becomes a Cartesian motion of the end-effector; grasps and stability.

**Tool frame** (right-handed, as the palm camera sees the scene from above): ``x`` away from
the user (towards the top of the camera image), ``y`` to the user's left (the image's left),
``z`` up (out of the palm, away from the table).  The six gestures of the paper map to unit
directions::

    left -> +y   right -> -y   away -> +x   come -> -x   up -> +z   down -> -z

(:data:`GESTURE_DIRECTIONS`; a different mapping can be given.)  A
:class:`MotionController` turns the active gesture into a :class:`Twist` -- a linear
velocity in the tool frame, no rotation -- in one of two modes:

* ``"velocity"``: move at ``speed`` (m/s) while the gesture is shown;
* ``"step"``: each command moves ``step`` metres, as a velocity ``step / dt`` over the
  command period ``dt``;

never faster than ``speed_limit``, and never out of the **workspace box** (``lo``, ``hi``
corners in the robot's base frame): the controller integrates the commanded motion from the
start position (or from the robot's reported position) and cuts every component that would
leave the box.

A :class:`GraspConfig` holds, per object type, the grasp approach (offset of the grasp point
from the hand's centre in the tool frame, the hand's turn about ``z`` and how far to
descend), read from JSON; a :class:`StabilityPolicy` turns the judged grasp stability into
*accept*, *re-grasp* or *abort*.  Grasp poses are bounded too: a file with an offset or a
descent beyond :data:`MAX_GRASP_REACH` metres (or a turn beyond 360 degrees) is refused, a
pose that cannot fit the workspace box is refused at start
(:meth:`MotionController.check_grasps`), and every grasp sent is cut to the box from the
tool's position then (:meth:`MotionController.clamp_grasp`).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vplnet._files import read_bounded

__all__ = ["GESTURE_DIRECTIONS", "GraspConfig", "GraspPose", "MAX_GRASP_REACH",
           "MotionController", "StabilityPolicy", "Twist", "Workspace"]

# A grasp offset is the distance from the hand's centre to the grasp point in the palm
# camera's view, a descent how far the hand lowers before closing: centimetres.  A file
# asking for more than this (per axis, metres) is a mistake, not a grasp.
MAX_GRASP_REACH = 1.0

GESTURE_DIRECTIONS = {
    "left": (0.0, 1.0, 0.0), "right": (0.0, -1.0, 0.0),
    "away": (1.0, 0.0, 0.0), "come": (-1.0, 0.0, 0.0),
    "up": (0.0, 0.0, 1.0), "down": (0.0, 0.0, -1.0),
}


@dataclass(frozen=True)
class Twist:
    """A velocity of the end-effector: linear (m/s) and angular (rad/s), in ``frame``."""

    linear: tuple = (0.0, 0.0, 0.0)
    angular: tuple = (0.0, 0.0, 0.0)
    frame: str = "tool"

    @property
    def is_zero(self):
        return not any(self.linear) and not any(self.angular)

    def to_dict(self):
        return {"frame": self.frame, "linear": [float(v) for v in self.linear],
                "angular": [float(v) for v in self.angular]}


STOP = Twist()


def _positive(name, v):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
        raise ValueError(f"{name}={v!r} should be a positive number")
    return float(v)


@dataclass(frozen=True)
class Workspace:
    """An axis-aligned box in the robot's base frame (metres)."""

    lo: tuple
    hi: tuple

    def __post_init__(self):
        lo, hi = np.asarray(self.lo, float), np.asarray(self.hi, float)
        if lo.shape != (3,) or hi.shape != (3,) or not (np.isfinite(lo).all()
                                                         and np.isfinite(hi).all()):
            raise ValueError(f"workspace lo={self.lo!r}, hi={self.hi!r}: expected two "
                             "triples of finite numbers (x, y, z)")
        if (lo > hi).any():
            raise ValueError(f"workspace lo={tuple(lo)} is not below hi={tuple(hi)} in "
                             "every axis")
        object.__setattr__(self, "lo", tuple(lo.tolist()))
        object.__setattr__(self, "hi", tuple(hi.tolist()))

    @classmethod
    def parse(cls, text):
        """``"x0,y0,z0,x1,y1,z1"`` -> Workspace (for the command line)."""
        try:
            v = [float(t) for t in str(text).split(",")]
        except ValueError:
            v = []
        if len(v) != 6:
            raise ValueError(f"workspace {text!r} should be six numbers x0,y0,z0,x1,y1,z1 "
                             "(metres, base frame)")
        return cls(tuple(v[:3]), tuple(v[3:]))

    def contains(self, p, tol=1e-9):
        p = np.asarray(p, float)
        lo, hi = np.asarray(self.lo), np.asarray(self.hi)
        return bool((p >= lo - tol).all() and (p <= hi + tol).all())


class MotionController:
    """The active gesture -> a tool-frame :class:`Twist`, limited and kept in the workspace.

    Parameters
    ----------
    mode : {"velocity", "step"}, default "velocity"
    speed : float, default 0.02
        m/s in velocity mode.
    step : float, default 0.005
        m per command in step mode.
    speed_limit : float, default 0.05
        m/s; no command is faster.
    workspace : Workspace or None
        Motion that would leave it is cut (per axis, in the base frame).
    position : (3,) array-like, default (0, 0, 0)
        Start position of the tool in the base frame.
    rotation : (3, 3) array-like, default identity
        Tool-to-base rotation (the tool frame's axes as columns).
    directions : mapping, default GESTURE_DIRECTIONS
        Gesture -> unit direction in the tool frame.
    """

    def __init__(self, *, mode="velocity", speed=0.02, step=0.005, speed_limit=0.05,
                 workspace=None, position=(0.0, 0.0, 0.0), rotation=None, directions=None):
        if mode not in ("velocity", "step"):
            raise ValueError(f"mode={mode!r} is not known; expected 'velocity' or 'step'")
        self.mode = mode
        self.speed = _positive("speed", speed)
        self.step = _positive("step", step)
        self.speed_limit = _positive("speed_limit", speed_limit)
        self.workspace = workspace
        self.position = np.array(position, dtype=float).reshape(3)
        R = np.eye(3) if rotation is None else np.asarray(rotation, dtype=float)
        if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-6):
            raise ValueError("rotation should be a 3 x 3 rotation matrix (tool to base)")
        self.rotation = R
        dirs = dict(GESTURE_DIRECTIONS if directions is None else directions)
        self.directions = {}
        for g, v in dirs.items():
            v = np.asarray(v, dtype=float).reshape(3)
            n = np.linalg.norm(v)
            if not n > 0:
                raise ValueError(f"direction of gesture {g!r} is {tuple(v)}; expected a "
                                 "non-zero vector")
            self.directions[g] = v / n
        if workspace is not None and not workspace.contains(self.position):
            raise ValueError(f"start position {tuple(self.position)} is outside the workspace "
                             f"{workspace.lo}..{workspace.hi}")
        self.clamped = 0  # commands cut by the workspace or the speed limit

    def command(self, gesture, dt):
        """The twist for ``gesture`` (None: stop) over the next ``dt`` seconds.

        Also advances the controller's idea of the tool position by the commanded motion.
        """
        if gesture is None:
            return STOP
        if gesture not in self.directions:
            raise ValueError(f"gesture {gesture!r} has no direction; known: "
                             f"{sorted(self.directions)}")
        dt = max(float(dt), 1e-3)
        speed = self.speed if self.mode == "velocity" else self.step / dt
        cut = speed > self.speed_limit
        speed = min(speed, self.speed_limit)
        v_tool = self.directions[gesture] * speed
        v_base = self.rotation @ v_tool
        if self.workspace is not None:
            target = self.position + v_base * dt
            inside = np.clip(target, self.workspace.lo, self.workspace.hi)
            if not np.allclose(inside, target):
                cut = True
                v_base = (inside - self.position) / dt
                v_base[np.abs(v_base) < 1e-12] = 0.0
                v_tool = self.rotation.T @ v_base
        self.clamped += int(cut)
        self.position = self.position + v_base * dt
        if not np.any(np.abs(v_tool) > 1e-12):
            return STOP
        return Twist(linear=tuple(float(v) for v in v_tool))

    def check_grasps(self, config):
        """Refuse, before the run, a grasp pose that cannot fit the workspace.

        With a workspace, a pose whose offset along a base axis is longer than the box along
        that axis, or whose descent is deeper than the box is high, could be carried out
        from nowhere inside the box.

        Raises
        ------
        ValueError
            Naming the configuration, the object type and the box.
        """
        if config is None or self.workspace is None:
            return
        size = np.asarray(self.workspace.hi) - np.asarray(self.workspace.lo)
        for name, pose in config.poses.items():
            off = np.abs(self.rotation @ np.asarray(pose.offset, float))
            if (off > size + 1e-9).any() or pose.descend > size[2] + 1e-9:
                raise ValueError(
                    f"{config.source}: {name!r} offset={list(pose.offset)} descend="
                    f"{pose.descend:g} does not fit the workspace "
                    f"{self.workspace.lo}..{self.workspace.hi} (its size is "
                    f"{tuple(round(float(v), 6) for v in size)} m)")

    def clamp_grasp(self, pose):
        """``pose`` cut so that the grasp stays in the workspace; the position advances.

        The approach point (the tool's position plus the offset, turned into the base
        frame) is clipped to the box and the descent to the box's floor below it; the
        controller's position becomes the approach point (where the hand is after a grasp
        and a release).  Without a workspace the pose is returned as it is.

        Returns
        -------
        pose : GraspPose
        cut : bool
            Whether anything was cut (also counted in :attr:`clamped`).
        """
        off = np.asarray(pose.offset, float)
        if self.workspace is None:
            self.position = self.position + self.rotation @ off
            return pose, False
        lo, hi = np.asarray(self.workspace.lo), np.asarray(self.workspace.hi)
        target = np.clip(self.position + self.rotation @ off, lo, hi)
        new_off = self.rotation.T @ (target - self.position)
        new_off[np.abs(new_off) < 1e-12] = 0.0
        descend = float(min(pose.descend, max(target[2] - lo[2], 0.0)))
        cut = not np.allclose(new_off, off, rtol=0, atol=1e-9) or descend < pose.descend
        self.clamped += int(cut)
        self.position = target
        if not cut:
            return pose, False
        return GraspPose(tuple(float(v) for v in new_off), pose.yaw_deg, descend), True


@dataclass(frozen=True)
class GraspPose:
    """How to grasp one object type.

    Attributes
    ----------
    offset : (dx, dy, dz)
        Grasp point relative to the hand's centre when the object is recognised (tool
        frame, metres).
    yaw_deg : float
        Turn of the hand about the tool ``z`` axis before closing.
    descend : float
        How far to lower the hand before closing (metres).
    """

    offset: tuple = (0.0, 0.0, 0.0)
    yaw_deg: float = 0.0
    descend: float = 0.05

    def to_dict(self):
        return {"offset": list(self.offset), "yaw_deg": self.yaw_deg, "descend": self.descend}


@dataclass
class GraspConfig:
    """Grasp poses per object type, with an optional ``"default"`` for the others.

    Parameters
    ----------
    poses : mapping of str to GraspPose
    """

    poses: dict = field(default_factory=dict)
    source: str = "the grasp configuration"

    @classmethod
    def from_dict(cls, d, *, source="the grasp configuration"):
        if not isinstance(d, dict):
            raise ValueError(f"{source}: expected a JSON object of object type -> pose")
        poses = {}
        for name, p in d.items():
            if not isinstance(p, dict):
                raise ValueError(f"{source}: {name!r} should be an object with offset, "
                                 "yaw_deg, descend")
            unknown = sorted(set(p) - {"offset", "yaw_deg", "descend"})
            if unknown:
                raise ValueError(f"{source}: {name!r} has unknown field(s) {unknown}; "
                                 "expected offset, yaw_deg, descend")
            off = p.get("offset", [0.0, 0.0, 0.0])
            try:
                off = tuple(float(v) for v in off)
            except (TypeError, ValueError):
                off = ()
            if len(off) != 3 or not all(math.isfinite(v) for v in off):
                raise ValueError(f"{source}: {name!r} offset={p.get('offset')!r} should be "
                                 "three numbers (metres, tool frame)")
            if any(abs(v) > MAX_GRASP_REACH for v in off):
                raise ValueError(f"{source}: {name!r} offset={p.get('offset')!r} is out of "
                                 f"range: each component should be within "
                                 f"+-{MAX_GRASP_REACH:g} m of the hand's centre")
            yaw = p.get("yaw_deg", 0.0)
            descend = p.get("descend", 0.05)
            for key, v in (("yaw_deg", yaw), ("descend", descend)):
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                    raise ValueError(f"{source}: {name!r} {key}={v!r} should be a number")
            if not 0 <= descend <= MAX_GRASP_REACH:
                raise ValueError(f"{source}: {name!r} descend={descend!r} should be in "
                                 f"[0, {MAX_GRASP_REACH:g}] m")
            if abs(yaw) > 360:
                raise ValueError(f"{source}: {name!r} yaw_deg={yaw!r} should be in "
                                 "[-360, 360] degrees")
            poses[str(name)] = GraspPose(off, float(yaw), float(descend))
        return cls(poses, source)

    @classmethod
    def load(cls, path):
        path = Path(path)
        try:  # a regular file, at most 1 MiB
            d = json.loads(read_bounded(path, max_bytes=2**20,
                                        expected="a JSON file").decode("utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
            raise ValueError(f"grasp configuration {path}: cannot be read as JSON ({exc})") \
                from None
        return cls.from_dict(d, source=f"grasp configuration {path}")

    def pose(self, obj):
        """The pose for object type ``obj`` (or the default one)."""
        if obj in self.poses:
            return self.poses[obj]
        if "default" in self.poses:
            return self.poses["default"]
        raise KeyError(f"{self.source} has no grasp pose for object {obj!r} and no "
                       f"'default'; known: {sorted(self.poses)}")


@dataclass(frozen=True)
class StabilityPolicy:
    """The judged stability after closing -> ``"accept"``, ``"regrasp"`` or ``"abort"``.

    Parameters
    ----------
    accept : tuple of str, default ("stable",)
        Stabilities that are good enough.
    max_regrasps : int, default 2
        Re-grasps allowed before the grasp is aborted.
    """

    accept: tuple = ("stable",)
    max_regrasps: int = 2

    def decide(self, stability, regrasps_done):
        if stability in self.accept:
            return "accept"
        if regrasps_done < self.max_regrasps:
            return "regrasp"
        return "abort"
