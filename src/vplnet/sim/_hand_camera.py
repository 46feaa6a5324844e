"""``HandCameraScene``: the simulated hand camera, usable step by step."""

from __future__ import annotations

import math

import numpy as np

from vplnet.sim._grasp import draw_grasp, run_grasp
from vplnet.sim._human import GESTURES, gesture_pose
from vplnet.sim._objects import OBJECTS, parked_position
from vplnet.sim._render import import_mujoco, make_renderer
from vplnet.sim._scene import (
    CAMERA_OFFSET_Y,
    PALM_HALF_THICKNESS,
    TIP_DEPTH,
    TIP_RADIUS,
    parse_conditions,
    scene_xml,
)

__all__ = ["HandCameraScene"]

# heights of the hand base (m above the table) for the two kinds of view
GESTURE_HEIGHT = 0.46  # the instructor's hand at the training distance below the camera
GESTURE_DISTANCE = 0.27  # camera to the back of the instructor's hand
TIP_CLEARANCE = 0.0008  # fingertips' lowest point above the table when grasping


def _yaw_quat(deg):
    h = math.radians(deg) / 2
    return np.array([math.cos(h), 0.0, 0.0, math.sin(h)])


class HandCameraScene:
    """The simulated robot hand with its palm camera over a table (MuJoCo).

    One object holds a compiled model, its state and an offscreen renderer.  It can be
    driven step by step (a live loop moves the base and reads the camera) or used by the
    generators (:meth:`show_gesture`, :meth:`grasp`).

    Parameters
    ----------
    width, height : int, default 162, 118
        Size of the camera image in pixels.
    conditions : Conditions or str, optional
        Background and lighting (:func:`vplnet.sim.parse_conditions`); default the paper's.

    Attributes
    ----------
    model, data : mujoco.MjModel, mujoco.MjData
        The underlying MuJoCo objects (read them; change them at your own risk).
    conditions : Conditions

    Examples
    --------
    >>> from vplnet.sim import HandCameraScene          # doctest: +SKIP
    >>> scene = HandCameraScene()
    >>> scene.place_object("cube", 0.0, 0.0)
    >>> scene.set_base(0.0, 0.0, 0.30)
    >>> scene.move_base(dx=0.01)                        # 1 cm to the right in the image
    >>> scene.render().shape
    (118, 162, 3)
    """

    def __init__(self, width=162, height=118, conditions=None):
        for name, v in (("width", width), ("height", height)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 16 <= v <= 1024:
                raise ValueError(f"{name}={v!r} should be an integer in [16, 1024] (pixels)")
        self._mj = mujoco = import_mujoco()
        self.conditions = parse_conditions(conditions)
        self.model = mujoco.MjModel.from_xml_string(scene_xml(self.conditions))
        self.data = mujoco.MjData(self.model)
        self.width, self.height = int(width), int(height)
        self._renderer = make_renderer(mujoco, self.model, self.height, self.width)
        m = self.model
        self._id = lambda kind, name: mujoco.mj_name2id(m, kind, name)
        ob = mujoco.mjtObj
        self._base_body = self._id(ob.mjOBJ_BODY, "hand_base")
        self._base_act = [self._id(ob.mjOBJ_ACTUATOR, f"base_{a}_act")
                          for a in ("x", "y", "z", "yaw")]
        self._human_mocap = m.body_mocapid[self._id(ob.mjOBJ_BODY, "instructor")]
        self._camera = self._id(ob.mjOBJ_CAMERA, "palm_camera")
        self._obj_body = {n: self._id(ob.mjOBJ_BODY, f"obj_{n}") for n in OBJECTS}
        self._obj_qadr = {n: m.jnt_qposadr[self._id(ob.mjOBJ_JOINT, f"obj_{n}_free")]
                          for n in OBJECTS}
        self._obj_vadr = {n: m.jnt_dofadr[self._id(ob.mjOBJ_JOINT, f"obj_{n}_free")]
                          for n in OBJECTS}
        self._tip_geoms = [self._id(ob.mjOBJ_GEOM, f"f{i}_tip") for i in range(3)]
        self._act = {f"f{i}_{j}": self._id(ob.mjOBJ_ACTUATOR, f"f{i}_{j}_act")
                     for i in range(3) for j in ("base", "mid")}
        # the instructor's geoms and bodies (for scaling and skin colour)
        names = [mujoco.mj_id2name(m, ob.mjOBJ_BODY, b) or "" for b in range(m.nbody)]
        root = self._id(ob.mjOBJ_BODY, "instructor")
        self._h_bodies = [b for b in range(m.nbody) if b == root or names[b].startswith("h_")]
        self._h_geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] in self._h_bodies]
        self._h_base = {"body_pos": m.body_pos[self._h_bodies].copy(),
                        "geom_pos": m.geom_pos[self._h_geoms].copy(),
                        "geom_size": m.geom_size[self._h_geoms].copy(),
                        "geom_rgba": m.geom_rgba[self._h_geoms].copy()}
        self._sleeve = self._id(ob.mjOBJ_GEOM, "h_sleeve")
        self._palm_geom = self._id(ob.mjOBJ_GEOM, "h_palm")
        self._knuckles_geom = self._id(ob.mjOBJ_GEOM, "h_palm_knuckles")
        self._light_base = m.light_diffuse.copy()
        self._joint_qadr = {mujoco.mj_id2name(m, ob.mjOBJ_JOINT, j): m.jnt_qposadr[j]
                            for j in range(m.njnt)}
        self._joint_dofadr = {mujoco.mj_id2name(m, ob.mjOBJ_JOINT, j): m.jnt_dofadr[j]
                              for j in range(m.njnt)}
        self.object = None  # the part on the table, or None
        self.reset()

    # -- state ---------------------------------------------------------------------------

    def reset(self):
        """Back to the start: hand stretched at 0.40 m, no part, no instructor's hand."""
        mj, m, d = self._mj, self.model, self.data
        mj.mj_resetData(m, d)
        # undo what the last image changed in the model, so that every episode starts from
        # the same state whatever came before (the physics is then reproducible per image)
        m.light_diffuse[:] = self._light_base
        m.body_pos[self._h_bodies] = self._h_base["body_pos"]
        m.geom_pos[self._h_geoms] = self._h_base["geom_pos"]
        m.geom_size[self._h_geoms] = self._h_base["geom_size"]
        m.geom_rgba[self._h_geoms] = self._h_base["geom_rgba"]
        self.set_base(0.0, 0.0, 0.40, 0.0)
        self.hide_instructor()
        for k, n in enumerate(OBJECTS):
            self._set_object_pose(n, parked_position(k), 0.0)
        self.object = None
        self.open_hand()
        mj.mj_forward(m, d)

    def close(self):
        """Free the renderer's OpenGL context."""
        if getattr(self, "_renderer", None) is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    @property
    def base(self):
        """The hand base now: (x, y, z) in metres and yaw in degrees."""
        q = self.data.qpos
        x, y, z, yaw = (float(q[self._joint_qadr[f"base_{a}"]]) for a in ("x", "y", "z", "yaw"))
        return x, y, z, math.degrees(yaw)

    @property
    def base_target(self):
        """Where the base is being driven to: (x, y, z) m and yaw deg."""
        c = self.data.ctrl
        x, y, z, yaw = (float(c[a]) for a in self._base_act)
        return x, y, z, math.degrees(yaw)

    def set_base(self, x, y, z, yaw=0.0):
        """Put the hand base at (x, y, z) m with ``yaw`` deg at once, at rest (no physics)."""
        vals = (x, y, z, math.radians(yaw))
        for a, act, v in zip(("x", "y", "z", "yaw"), self._base_act, vals):
            self.data.qpos[self._joint_qadr[f"base_{a}"]] = v
            self.data.qvel[self._joint_dofadr[f"base_{a}"]] = 0.0
            self.data.ctrl[act] = v
        self._mj.mj_forward(self.model, self.data)

    def move_base(self, dx=0.0, dy=0.0, dz=0.0, dyaw=0.0, *, duration=0.2, settle=0.05):
        """Move the base by (dx, dy, dz) m and ``dyaw`` deg in the world frame.

        The target moves on a smooth straight line over ``duration`` seconds of simulated
        time, then the physics runs ``settle`` seconds more (a held part moves with the
        hand).  +x is right and +y is away from the user in the picture at yaw 0; +z is up.
        """
        x, y, z, yaw = self.base_target
        self._ramp((x, y, z, yaw), (x + dx, y + dy, z + dz, yaw + dyaw), duration)
        if settle > 0:
            self.step(settle)

    def drive_base(self, x, y, z, yaw=0.0):
        """Set the base actuators' target to (x, y, z) m, ``yaw`` deg (no step)."""
        for act, v in zip(self._base_act, (x, y, z, math.radians(yaw))):
            self.data.ctrl[act] = v

    def _ramp(self, start, end, duration):
        n = max(1, round(duration / self.model.opt.timestep))
        s, e = np.asarray(start, float), np.asarray(end, float)
        for k in range(1, n + 1):
            t = k / n
            t = t * t * (3 - 2 * t)  # smooth start and stop
            self.drive_base(*(s + (e - s) * t))
            self._mj.mj_step(self.model, self.data)

    def step(self, seconds=0.02):
        """Advance the physics by ``seconds`` (the base stays where it is)."""
        n = max(1, round(seconds / self.model.opt.timestep))
        self._mj.mj_step(self.model, self.data, nstep=n)

    # -- the fingers ----------------------------------------------------------------------

    def set_fingers(self, base, mid):
        """Targets of the finger actuators: base bend (rad, + inwards), coupled curl (rad).

        ``base`` and ``mid`` are one value for all fingers or three (lone finger first).
        """
        base = np.broadcast_to(np.asarray(base, float), (3,))
        mid = np.broadcast_to(np.asarray(mid, float), (3,))
        for i in range(3):
            self.data.ctrl[self._act[f"f{i}_base"]] = base[i]
            self.data.ctrl[self._act[f"f{i}_mid"]] = mid[i]

    def pose_fingers(self, base, mid=0.0):
        """Put the finger joints at these angles at once, at rest, and make them the targets.

        ``base`` and ``mid`` as for :meth:`set_fingers` (the third joint follows the second);
        no physics is stepped, so contacts are those of the pose (for placing a grasp by
        hand, e.g. in tests).
        """
        base = np.broadcast_to(np.asarray(base, float), (3,))
        mid = np.broadcast_to(np.asarray(mid, float), (3,))
        self.set_fingers(base, mid)
        for i in range(3):
            for j, v in (("base", base[i]), ("mid", mid[i]), ("dist", mid[i])):
                self.data.qpos[self._joint_qadr[f"f{i}_{j}"]] = v
                self.data.qvel[self._joint_dofadr[f"f{i}_{j}"]] = 0.0
        self._mj.mj_forward(self.model, self.data)

    def tip_heights(self):
        """Height of each fingertip's lowest point above the table (m), lone finger first."""
        return self.data.geom_xpos[self._tip_geoms, 2] - TIP_RADIUS

    def open_hand(self):
        """Stretch the fingers (targets 0) and put the joints there at once."""
        self.set_fingers(0.0, 0.0)
        for i in range(3):
            for j in ("base", "mid", "dist"):
                self.data.qpos[self._joint_qadr[f"f{i}_{j}"]] = 0.0
        self._mj.mj_forward(self.model, self.data)

    def finger_angles(self):
        """Current (base, mid) joint angles of the three fingers, shape (3, 2), rad."""
        q = self.data.qpos
        return np.array([[q[self._joint_qadr[f"f{i}_base"]], q[self._joint_qadr[f"f{i}_mid"]]]
                         for i in range(3)])

    # -- parts ------------------------------------------------------------------------------

    def _set_object_pose(self, name, pos, yaw_deg):
        a = self._obj_qadr[name]
        self.data.qpos[a:a + 3] = pos
        self.data.qpos[a + 3:a + 7] = _yaw_quat(yaw_deg)
        v = self._obj_vadr[name]
        self.data.qvel[v:v + 6] = 0.0

    def place_object(self, name, x=0.0, y=0.0, yaw=0.0):
        """Put part ``name`` on the table at (x, y) m, turned by ``yaw`` deg; park the rest."""
        if name not in OBJECTS:
            raise ValueError(f"object {name!r} is not one of {', '.join(OBJECTS)}")
        for k, n in enumerate(OBJECTS):
            if n != name:
                self._set_object_pose(n, parked_position(k), 0.0)
        self._set_object_pose(name, (x, y, OBJECTS[name].rest_z), yaw)
        self.object = name
        self._mj.mj_forward(self.model, self.data)

    def object_pose(self, name=None):
        """Position (3,) and rotation matrix (3, 3) of a part (default the placed one)."""
        name = self.object if name is None else name
        b = self._obj_body[name]
        return self.data.xpos[b].copy(), self.data.xmat[b].reshape(3, 3).copy()

    def hand_pose(self):
        """Position (3,) and rotation matrix (3, 3) of the hand base."""
        b = self._base_body
        return self.data.xpos[b].copy(), self.data.xmat[b].reshape(3, 3).copy()

    def grasp_height(self):
        """Base height at which the stretched fingertips clear the table by 0.8 mm; the
        same for every part."""
        return TIP_DEPTH + TIP_RADIUS + TIP_CLEARANCE

    # -- the instructor's hand ------------------------------------------------------------

    def hide_instructor(self):
        """Take the instructor's hand out of the scene."""
        self.data.mocap_pos[self._human_mocap] = (0.0, -3.0, -1.0)
        self._mj.mj_forward(self.model, self.data)

    def show_gesture(self, gesture, rng=None, *, instructor=0, pose=None):
        """Hold the instructor's hand in ``gesture`` under the open robot hand.

        The robot hand is stretched and put at the gesture height over the table centre
        (unless a part is placed: then where it is); the instructor's hand is posed at the
        training distance below the camera with the variation of
        :func:`vplnet.sim._human.gesture_pose`.

        Parameters
        ----------
        gesture : str
            One of ``left, right, come, away, up, down``.
        rng : numpy.random.Generator, optional
            Draws the variation; default a fixed pose (seed 0).
        instructor : int
            Which of the five instructors (size, skin, sleeve).
        pose : dict, optional
            A pose from ``gesture_pose`` (then ``rng`` is not used).

        Returns
        -------
        dict
            The pose drawn (position, yaw, scale, joint angles, colours).
        """
        if gesture not in GESTURES:
            raise ValueError(f"gesture {gesture!r} is not one of {', '.join(GESTURES)}")
        mj, m, d = self._mj, self.model, self.data
        if pose is None:
            rng = np.random.default_rng(0) if rng is None else rng
            pose = gesture_pose(gesture, rng, instructor)
        self.open_hand()
        x, y, z, yaw = self.base
        if self.object is None:
            self.set_base(0.0, 0.0, GESTURE_HEIGHT, 0.0)
            x, y, z, yaw = self.base
        # the camera's optical centre is CAMERA_OFFSET_Y off the base along the hand's y
        c, s = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))
        cx, cy = x - s * CAMERA_OFFSET_Y, y + c * CAMERA_OFFSET_Y
        # scale the hand about its wrist; place the palm's centre under the camera
        k = pose["scale"]
        m.body_pos[self._h_bodies] = self._h_base["body_pos"] * k
        m.geom_pos[self._h_geoms] = self._h_base["geom_pos"] * k
        m.geom_size[self._h_geoms] = self._h_base["geom_size"] * k
        for g in self._h_geoms:
            if g != self._sleeve:
                m.geom_rgba[g, :3] = pose["skin"]
        m.geom_rgba[self._sleeve, :3] = pose["sleeve"]
        for j, v in pose["joints"].items():
            lo, hi = m.jnt_range[self._id(mj.mjtObj.mjOBJ_JOINT, j)]
            d.qpos[self._joint_qadr[j]] = float(np.clip(v, lo, hi))
        a = math.radians(yaw + pose["yaw"])
        hz = z - PALM_HALF_THICKNESS - GESTURE_DISTANCE - pose["dz"]
        t = math.radians(pose["tilt"]) / 2
        qy = np.array([math.cos(a / 2), 0, 0, math.sin(a / 2)])
        qt = np.array([math.cos(t), math.sin(t), 0, 0])
        q = np.empty(4)
        mj.mju_mulQuat(q, qy, qt)
        d.mocap_quat[self._human_mocap] = q
        # put the hand's centre (between the palm's centre and the knuckles, so that a
        # pointing finger shows well) under the camera, offset by (dx, dy)
        d.mocap_pos[self._human_mocap] = (cx, cy, hz)
        mj.mj_kinematics(m, d)
        palm = 0.4 * d.geom_xpos[self._palm_geom] + 0.6 * d.geom_xpos[self._knuckles_geom]
        d.mocap_pos[self._human_mocap] = (2 * cx - palm[0] + pose["dx"],
                                         2 * cy - palm[1] + pose["dy"],
                                         hz + (hz - palm[2]))
        mj.mj_forward(m, d)
        return pose

    # -- grasps ------------------------------------------------------------------------------

    def grasp(self, name, rng=None, *, render=True, **params):
        """Run one grasp episode of part ``name`` and return its outcome.

        The offset, yaw error and pose are drawn from ``rng`` (see
        :func:`vplnet.sim.draw_grasp`) unless given as keywords ``dx``, ``dy`` (m, in the
        part's frame), ``yaw_error`` and ``pose_yaw`` (deg).  The episode resets the scene.

        Returns
        -------
        GraspOutcome
            ``label`` (stable / semi-stable / unstable), ``image`` (the camera after
            closing, before lifting), ``slip_mm``, ``tilt_deg``, ``height``, ``contacts``,
            ``params``.
        """

        unknown = set(params) - {"dx", "dy", "yaw_error", "pose_yaw"}
        if unknown:
            raise TypeError(f"grasp() got unknown parameters {sorted(unknown)}; expected dx, "
                            "dy, yaw_error, pose_yaw")
        drawn = draw_grasp(name, np.random.default_rng(0) if rng is None else rng)
        drawn.update({k: float(v) for k, v in params.items()})
        return run_grasp(self, drawn, render=render)

    # -- lights -----------------------------------------------------------------------------

    def jitter_lights(self, rng):
        """Scale each light's intensity by 1 + N(0, conditions.jitter); returns the factors."""
        f = 1.0 + rng.normal(0.0, self.conditions.jitter, size=len(self._light_base))
        f = np.clip(f, 0.5, 1.5)
        self.set_light_factors(f)
        return [float(v) for v in f]

    def set_light_factors(self, factors):
        """Scale each light's diffuse intensity (one factor per light) from its base value."""
        f = np.asarray(factors, float)
        if f.shape != (len(self._light_base),):
            raise ValueError(f"light factors: {len(f)} given, the scene has "
                             f"{len(self._light_base)} lights")
        self.model.light_diffuse[:] = self._light_base * f[:, None]

    # -- the camera ---------------------------------------------------------------------------

    def render(self):
        """The palm camera's picture: uint8 array of shape (height, width, 3)."""
        self._renderer.update_scene(self.data, camera=self._camera)
        return self._renderer.render().copy()

    def segmentation(self):
        """Geom id per pixel of the palm camera's picture (-1: nothing), shape (height, width)."""
        r = self._renderer
        r.enable_segmentation_rendering()
        try:
            r.update_scene(self.data, camera=self._camera)
            seg = r.render()
        finally:
            r.disable_segmentation_rendering()
        ids = seg[..., 0].astype(np.int64)
        ids[seg[..., 1] != int(self._mj.mjtObj.mjOBJ_GEOM)] = -1
        return ids

    def geom_ids(self, prefix):
        """Ids of the geoms whose names start with ``prefix`` (e.g. ``"f0_tip"``, ``"h_"``)."""
        mj, m = self._mj, self.model
        return [g for g in range(m.ngeom)
                if (mj.mj_id2name(m, mj.mjtObj.mjOBJ_GEOM, g) or "").startswith(prefix)]

    def object_geom_ids(self, name=None):
        """Ids of all geoms of a part (default the placed one)."""
        b = self._obj_body[self.object if name is None else name]
        return [g for g in range(self.model.ngeom) if self.model.geom_bodyid[g] == b]

    @property
    def tip_geoms(self):
        """Geom ids of the three fingertips (lone finger first)."""
        return list(self._tip_geoms)

