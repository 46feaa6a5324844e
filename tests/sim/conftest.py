"""The simulated scene's tests: headless OpenGL (EGL) unless MUJOCO_GL is set, before any
import of mujoco; skipped where mujoco is not installed."""

import importlib.util
import os

os.environ.setdefault("MUJOCO_GL", "egl")

collect_ignore_glob = [] if importlib.util.find_spec("mujoco") else ["test_*.py"]
