"""The live loop on the simulated hand camera (:mod:`vplnet.sim`): a source, a robot, a scenario.

* :class:`SimSource` -- frames are the palm camera's pictures (``HandCameraScene.render``),
  stamped with the *simulated* clock, one every ``frame_period`` simulated seconds; before
  each frame a ``before_frame`` callback (the scripted instructor) may change the scene or
  end the source; ``noise_sd`` adds a camera's sensor noise to every frame.
* :class:`SimRobot` -- the hand base moves by the commands: a tool-frame velocity for ``dt``
  seconds becomes ``HandCameraScene.move_base`` over ``dt`` of simulated time.  Tool frame
  to the scene's world frame (yaw 0): tool ``x`` (away from the user) is world ``+y``, tool
  ``y`` (the user's left) is world ``-x``, tool ``z`` is world ``+z``.  ``grasp`` runs the
  simulator's grasp episode (:func:`vplnet.sim.run_grasp`: lower, close, take the picture,
  lift and shake, judge the outcome) at the hand's offset from the part; ``release`` opens
  the hand over the part again.

The ``approach`` scenario is in :mod:`vplnet.live._scenario`.
"""

from __future__ import annotations

import math

import numpy as np

from vplnet.sim import run_grasp

from ._robots import Robot
from ._sources import FrameSource

__all__ = ["CAMERA_NOISE_SD", "SimRobot", "SimSource", "TOOL_TO_WORLD", "camera_noise"]

# the simulated camera's sensor noise in the scenario (grey levels; the grip frames had it
# from the start, issue 21 gave it to every frame and to the training pictures)
CAMERA_NOISE_SD = 1.5

# columns: the tool axes (x away, y left, z up) in the scene's world frame (+x right, +y away)
TOOL_TO_WORLD = np.array([[0.0, -1.0, 0.0],
                          [1.0, 0.0, 0.0],
                          [0.0, 0.0, 1.0]])


class SimSource(FrameSource):
    """The simulated palm camera.

    Parameters
    ----------
    scene : vplnet.sim.HandCameraScene
    frame_period : float, default 1/30
        Simulated seconds between frames.
    before_frame : callable, optional
        ``before_frame(k, t_s)`` before frame ``k`` at simulated time ``t_s``; it returns
        False to end the source (with ``end_reason`` set to its ``reason`` attribute, if
        any), or an image to deliver instead of a fresh render (e.g. the picture taken by a
        grasp episode).
    max_frames : int, optional
    noise_sd : float, default 0
        Camera noise: every frame delivered (rendered or given) gets independent Gaussian
        noise of this sd in grey levels (rounded, clipped to 0..255), as a real camera's
        sensor adds; the renderer's pictures are noise-free.  ``CAMERA_NOISE_SD`` is the
        scenario's.
    rng : numpy.random.Generator, optional
        Draws the noise.
    """

    name = "simulated hand camera"

    def __init__(self, scene, *, frame_period=1 / 30, before_frame=None, max_frames=None,
                 noise_sd=0.0, rng=None):
        super().__init__()
        if not (isinstance(noise_sd, (int, float)) and not isinstance(noise_sd, bool)
                and 0 <= noise_sd <= 64):
            raise ValueError(f"noise_sd={noise_sd!r} should be a number in [0, 64] "
                             "(grey levels)")
        self.scene = scene
        self.frame_period = float(frame_period)
        self.before_frame = before_frame
        self.max_frames = max_frames
        self.noise_sd = float(noise_sd)
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self._k = 0

    @property
    def t_s(self):
        """The simulated time of the next frame."""
        return self._k * self.frame_period

    def _timestamp(self):
        return int(round((self._k - 1) * self.frame_period * 1e9))  # the frame just read

    def _read(self):
        if self.max_frames is not None and self._k >= self.max_frames:
            self.end_reason = f"{self.name}: {self.max_frames} frames"
            return None
        image = None
        if self.before_frame is not None:
            r = self.before_frame(self._k, self.t_s)
            if r is False:
                self.end_reason = getattr(self.before_frame, "reason", None) or \
                    f"{self.name}: the scenario ended"
                return None
            if isinstance(r, np.ndarray):
                image = r
        if image is None:
            image = self.scene.render()
        if self.noise_sd:
            image = camera_noise(image, self.noise_sd, self.rng)
        self._k += 1
        return image


def camera_noise(image, sd, rng):
    """``image`` (uint8) with Gaussian sensor noise of ``sd`` grey levels, rounded and
    clipped: what :class:`SimSource` delivers, and what the scenario trains on."""
    noisy = image.astype(np.int16) + rng.normal(0.0, sd, image.shape).round().astype(np.int16)
    return np.clip(noisy, 0, 255).astype(np.uint8)


class SimRobot(Robot):
    """The simulated hand base, moved by the commands.

    Parameters
    ----------
    scene : vplnet.sim.HandCameraScene
    regrasp_centring : float, default 0.3
        A re-grasp starts from this fraction of the previous grasp's offset from the part:
        the model of a robot that re-centres on the part by where its fingers touched it
        (the loop only says "re-grasp"; how a robot re-centres is its own business).
    rng : numpy.random.Generator, optional
        Draws the light jitter of the grasp picture.

    Attributes
    ----------
    outcomes : list of GraspOutcome
        Every grasp episode, in order (the ground truth of the scenario).
    path : list of (x, y, z)
        Base positions after every motion command.
    """

    name = "simulated hand"

    def __init__(self, scene, *, regrasp_centring=0.3, rng=None):
        super().__init__()
        self.scene = scene
        self.regrasp_centring = float(regrasp_centring)
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.outcomes = []
        self.path = []
        self.last_image = None
        self._offset = None  # the last grasp's offset (part frame) and yaw error
        self.frame_k = 0  # the frame being processed (set by the scenario, for its records)

    def new_episode(self):
        """Forget the last grasp (the next one is a first grasp, not a re-grasp)."""
        self._offset = None

    def _send(self, twist, dt):
        if twist.is_zero:
            return True
        dt = 1 / 30 if dt is None else float(dt)
        d = TOOL_TO_WORLD @ (np.asarray(twist.linear, float) * dt)
        self.scene.move_base(dx=float(d[0]), dy=float(d[1]), dz=float(d[2]),
                             duration=dt, settle=0.0)
        self.path.append(tuple(self.scene.base[:3]))
        return True

    def _action(self, message):
        if message["type"] == "release":
            self.scene.open_hand()
            return True
        obj = message["object"]
        pose = message["pose"]
        scene = self.scene
        truth = scene.object
        if self._offset is None:  # the first grasp of this part
            x, y, _, yaw = scene.base
            p, R = scene.object_pose(truth)
            part_yaw = math.degrees(math.atan2(R[1, 0], R[0, 0]))
            # the hand's offset from the part's centre plus the type's approach offset
            # (tool frame -> world), turned into the part's frame
            off_w = np.array([x - p[0], y - p[1]])
            off_w = off_w + (TOOL_TO_WORLD @ np.asarray(pose["offset"], float))[:2]
            c, s = math.cos(math.radians(part_yaw)), math.sin(math.radians(part_yaw))
            dx, dy = c * off_w[0] + s * off_w[1], -s * off_w[0] + c * off_w[1]
            yaw_error = yaw + pose["yaw_deg"] - part_yaw
        else:  # a re-grasp: re-centred on the part
            dx, dy, yaw_error, part_yaw = self._offset
            k = self.regrasp_centring
            dx, dy, yaw_error = dx * k, dy * k, yaw_error * k
        self._offset = (dx, dy, yaw_error, part_yaw)
        params = {"object": truth, "dx": float(dx), "dy": float(dy),
                  "yaw_error": float(yaw_error), "pose_yaw": float(part_yaw)}
        lights = np.clip(1.0 + self.rng.normal(0.0, scene.conditions.jitter,
                                               size=scene.model.nlight), 0.5, 1.5)
        outcome = run_grasp(scene, params, light_factors=lights)
        outcome.params["asked_for"] = obj
        self.outcomes.append(outcome)
        self.last_image = outcome.image
        return True
