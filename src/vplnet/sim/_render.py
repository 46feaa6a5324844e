"""Importing MuJoCo with an offscreen OpenGL backend, with clear messages when it fails.

MuJoCo reads ``MUJOCO_GL`` when it is imported, so the backend is chosen before the first
``import mujoco``: the user's ``MUJOCO_GL`` if set, else ``egl`` (headless, works on machines
with libEGL: Mesa's llvmpipe on the CPU or a GPU driver).  If the context cannot be made,
:func:`make_renderer` raises :class:`SimUnavailable` naming the backends to try and the
packages that provide them.
"""

from __future__ import annotations

import os
import sys

__all__ = ["SimUnavailable", "import_mujoco", "make_renderer"]

_INSTALL = 'pip install "vplnet[sim]"'
_GL_HINT = ("set MUJOCO_GL=egl (needs libEGL: apt-get install libegl1) or MUJOCO_GL=osmesa "
            "(software rendering: apt-get install libosmesa6), then run again")


class SimUnavailable(RuntimeError):
    """MuJoCo or an offscreen OpenGL context is not available; the message says what to do."""


_LATE = []  # set when mujoco was imported (by someone else) before MUJOCO_GL was set


def import_mujoco():
    """Import and return :mod:`mujoco`, choosing ``MUJOCO_GL=egl`` unless already set."""
    if "mujoco" in sys.modules and "MUJOCO_GL" not in os.environ:
        _LATE.append(True)
    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        import mujoco
    except ModuleNotFoundError as exc:
        if exc.name != "mujoco":
            raise
        raise SimUnavailable(
            f"the simulated hand camera needs MuJoCo: {_INSTALL}") from None
    except (ImportError, RuntimeError, OSError) as exc:  # a backend that cannot load
        raise SimUnavailable(
            f"MuJoCo could not load the OpenGL backend MUJOCO_GL="
            f"{os.environ.get('MUJOCO_GL')!r} ({type(exc).__name__}: {exc}); "
            f"{_GL_HINT}") from None
    return mujoco


def make_renderer(mujoco, model, height, width):
    """A :class:`mujoco.Renderer`, or :class:`SimUnavailable` naming what to install."""
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except ValueError as exc:  # the framebuffer is too small for the size asked
        raise ValueError(f"image size {width} x {height}: {exc}") from None
    except Exception as exc:  # noqa: BLE001 - no GL context: FatalError, RuntimeError, OSError
        if _LATE:
            raise SimUnavailable(
                "mujoco was imported before MUJOCO_GL was set, so it chose its default "
                "(windowed) OpenGL backend; set MUJOCO_GL=egl in the environment, or import "
                f"vplnet.sim before mujoco ({type(exc).__name__}: {exc})") from None
        raise SimUnavailable(
            f"no offscreen OpenGL context for MUJOCO_GL="
            f"{os.environ.get('MUJOCO_GL')!r} ({type(exc).__name__}: {exc}); "
            f"{_GL_HINT}") from None
