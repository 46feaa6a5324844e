"""The simulated hand camera (MuJoCo): scene, grasps, the instructor's hand, image sets.

* :class:`HandCameraScene` -- the scene, usable step by step (``reset``, ``set_base``,
  ``move_base``, ``render``, ``segmentation``, ``place_object``, ``show_gesture``,
  ``grasp``), and :data:`GESTURE_HEIGHT`, the hand base's height for a gesture view;
* :func:`draw_grasp`, :func:`run_grasp`, :class:`GraspOutcome` -- one grasp episode, its
  configuration (the paper's stability label: :func:`grasp_configuration`, the grip faces
  :data:`GRIP_FACES`) and its physical outcome (thresholds :data:`SLIP_MM`,
  :data:`TILT_DEG`, :data:`LOST_HEIGHT`);
* :func:`generate_set` -- a labelled image set (``vplnet sim generate``);
* :func:`cached_set`, :class:`CachedSet`, :func:`default_cache_dir` -- a set generated once
  and kept in the user cache folder (``vplnet demo``'s scene);
* :class:`Conditions`, :func:`parse_conditions`, :data:`CONDITION_PRESETS` -- background and
  lighting.  See docs/sim.md.

Importing this package sets ``MUJOCO_GL=egl`` (headless OpenGL) unless ``MUJOCO_GL`` is
already set or :mod:`mujoco` is already imported; MuJoCo itself is imported lazily.
"""

import os as _os
import sys as _sys

if "mujoco" not in _sys.modules:
    _os.environ.setdefault("MUJOCO_GL", "egl")

from vplnet.sim._cache import CachedSet, cached_set, default_cache_dir
from vplnet.sim._configuration import (
    GRIP_FACES,
    GraspConfiguration,
    GripFace,
    grasp_configuration,
)
from vplnet.sim._generate import GENERATOR_VERSION, generate_set
from vplnet.sim._grasp import (
    LOST_HEIGHT,
    SLIP_MM,
    TILT_DEG,
    GraspOutcome,
    draw_grasp,
    run_grasp,
)
from vplnet.sim._hand_camera import GESTURE_HEIGHT, HandCameraScene
from vplnet.sim._human import GESTURES, INSTRUCTORS
from vplnet.sim._objects import OBJECTS
from vplnet.sim._render import SimUnavailable
from vplnet.sim._scene import CONDITION_PRESETS, Conditions, parse_conditions

__all__ = [  # noqa: RUF022 - sorted(), as the project's other packages
    "CONDITION_PRESETS",
    "CachedSet",
    "Conditions",
    "GENERATOR_VERSION",
    "GESTURES",
    "GESTURE_HEIGHT",
    "GRIP_FACES",
    "GraspConfiguration",
    "GraspOutcome",
    "GripFace",
    "HandCameraScene",
    "INSTRUCTORS",
    "LOST_HEIGHT",
    "OBJECTS",
    "SLIP_MM",
    "SimUnavailable",
    "TILT_DEG",
    "cached_set",
    "default_cache_dir",
    "draw_grasp",
    "generate_set",
    "grasp_configuration",
    "parse_conditions",
    "run_grasp",
]
