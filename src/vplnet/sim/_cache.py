"""Simulated sets generated once and kept in a cache folder.

Each set lives in a folder of the cache named after what decides its files: the generator
version, the MuJoCo version, the counts, the seed and the frame size, e.g.
``sim-v4-mujoco4.0.1-g130-o60-s0-162x118-paper`` (``paper``: the default conditions).  A set
made by an older generator is never reused, since its folder has another name.  The cache is
``$VPLNET_CACHE_DIR``, else ``$XDG_CACHE_HOME/vplnet``, else ``~/.cache/vplnet``.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

from vplnet.sim._generate import (
    GENERATOR_VERSION,
    check_count,
    check_size,
    generate_set,
)
from vplnet.sim._render import import_mujoco

__all__ = ["CachedSet", "cached_set", "default_cache_dir"]

CACHE_ENV = "VPLNET_CACHE_DIR"


def default_cache_dir() -> Path:
    """The user cache folder of vplnet (not created).

    Returns
    -------
    Path
        ``$VPLNET_CACHE_DIR`` when set, else ``$XDG_CACHE_HOME/vplnet``, else
        ``~/.cache/vplnet``.
    """
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    if os.environ.get("XDG_CACHE_HOME"):
        return Path(os.environ["XDG_CACHE_HOME"]) / "vplnet"
    return Path.home() / ".cache" / "vplnet"


@dataclass(frozen=True)
class CachedSet:
    """A simulated set in the cache (see :func:`cached_set`).

    Attributes
    ----------
    folder : Path
        The set's folder, readable with :func:`vplnet.data.load_image_set`.
    generated : bool
        True when this call generated it, False when it was read from the cache.
    meta : dict
        What :func:`generate_set` returned when generated (with the timing), else the
        folder's ``meta.json``.
    """

    folder: Path
    generated: bool
    meta: dict


def cached_set(n_gestures=130, n_grasps=60, *, seed=0, size=(162, 118), cache_dir=None,
               regenerate=False, n_jobs=1, progress=None, on_generate=None) -> CachedSet:
    """The simulated set of these parameters from the cache, generated into it if missing.

    Parameters
    ----------
    n_gestures, n_grasps, seed, size, n_jobs, progress
        As in :func:`generate_set` (the default conditions).
    cache_dir : str or path, optional
        The cache folder (created when needed); default :func:`default_cache_dir`.
    regenerate : bool, default False
        Generate the set again even if it is in the cache (replacing it).  A folder
        without ``labels.csv`` or a readable ``meta.json`` is generated again in any case.
    on_generate : callable, optional
        Called as ``on_generate(folder)`` just before the set is generated (not when it is
        read from the cache), e.g. to say that this takes a while.

    Returns
    -------
    CachedSet

    Raises
    ------
    ValueError
        Bad counts, seed, size or ``n_jobs`` (as :func:`generate_set`).
    OSError
        The cache folder cannot be written.
    vplnet.sim.SimUnavailable
        MuJoCo or an OpenGL context is missing.
    """
    n_gestures = check_count("n_gestures", n_gestures, 6)
    n_grasps = check_count("n_grasps", n_grasps, 5)
    width, height = check_size(size)
    mujoco = import_mujoco()
    key = (f"sim-v{GENERATOR_VERSION}-mujoco{mujoco.__version__}-g{n_gestures}"
           f"-o{n_grasps}-s{seed}-{width}x{height}-paper")
    folder = Path(default_cache_dir() if cache_dir is None else cache_dir) / key
    meta = None if regenerate else _cached_meta(folder)
    if meta is not None:
        return CachedSet(folder, False, meta)
    if on_generate is not None:
        on_generate(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    meta = generate_set(folder, n_gestures, n_grasps, seed=seed, size=(width, height),
                        overwrite=True, n_jobs=n_jobs, progress=progress)
    return CachedSet(folder, True, meta)


def _cached_meta(folder):
    """The ``meta.json`` of a complete set in ``folder`` (labels.csv and a readable
    meta.json), else None."""
    if not (folder / "labels.csv").is_file():
        return None
    try:
        meta = json.loads((folder / "meta.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return meta if isinstance(meta, dict) else None
