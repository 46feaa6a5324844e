"""The simulated hand camera (MuJoCo): scene, grasps, the instructor's hand, image sets.

Importing this package sets ``MUJOCO_GL=egl`` (headless OpenGL) unless ``MUJOCO_GL`` is
already set or :mod:`mujoco` is already imported; MuJoCo itself is imported lazily.
"""

import os as _os
import sys as _sys

if "mujoco" not in _sys.modules:
    _os.environ.setdefault("MUJOCO_GL", "egl")

from vplnet.sim._hand_camera import HandCameraScene
from vplnet.sim._human import GESTURES, INSTRUCTORS
from vplnet.sim._objects import OBJECTS
from vplnet.sim._render import SimUnavailable
from vplnet.sim._scene import CONDITION_PRESETS, Conditions, parse_conditions

__all__ = ["CONDITION_PRESETS", "Conditions", "GESTURES", "HandCameraScene", "INSTRUCTORS",
           "OBJECTS", "SimUnavailable", "parse_conditions"]
