"""The processing rectangle on a few source frames: the picture of where each window is cut."""

from __future__ import annotations

import numpy as np

from vplnet.plots._common import pyplot

__all__ = ["MAX_FRAMES", "check_frames", "frames_figure"]

MAX_FRAMES = 6  # frames a report shows with the rectangle


def check_frames(frames, window):
    """``frames`` as a list of ``(image, (x0, y0, x1, y1))`` with the boxes inside the
    images, at most :data:`MAX_FRAMES` of them, and ``window`` given.

    Raises
    ------
    ValueError
        A frame that is not a 2-D or 3-D image, a box that is not four integers inside
        its frame, more than :data:`MAX_FRAMES` frames, or frames without a window.
    """
    frames = list(frames)
    if not frames:
        return []
    if window is None:
        raise ValueError("frames were given without window=; expected the Window that cut "
                         "them")
    if len(frames) > MAX_FRAMES:
        raise ValueError(f"frames holds {len(frames)} frames; expected at most {MAX_FRAMES}")
    out = []
    for i, item in enumerate(frames):
        try:
            image, box = item
        except (TypeError, ValueError):
            raise ValueError(f"frames[{i}] is not (image, (x0, y0, x1, y1))") from None
        image = np.asarray(image)
        if image.ndim not in (2, 3) or image.shape[0] < 1 or image.shape[1] < 1:
            raise ValueError(f"frames[{i}] has shape {image.shape}; expected an (H, W) or "
                             "(H, W, C) image")
        h, w = image.shape[:2]
        try:
            x0, y0, x1, y1 = (int(v) for v in box)
        except (TypeError, ValueError):
            raise ValueError(f"frames[{i}]: box {box!r} is not (x0, y0, x1, y1)") from None
        if not (0 <= x0 < x1 <= w and 0 <= y0 < y1 <= h):
            raise ValueError(f"frames[{i}]: box {(x0, y0, x1, y1)} is not inside the "
                             f"{w} x {h} frame")
        out.append((image, (x0, y0, x1, y1)))
    return out


def frames_figure(frames, window, titles=None):
    """A figure of the frames (top row) with the processing rectangle outlined in red, and
    under each the window the classifier sees (``window.apply``), in grey.

    Parameters
    ----------
    frames : list of (image, (x0, y0, x1, y1))
        From :func:`check_frames`: the pixel columns ``x0:x1`` and rows ``y0:y1`` cut.
    window : vplnet.data.Window
    titles : list of str, optional
        A title per frame (e.g. its file name).

    Returns
    -------
    fig : matplotlib.figure.Figure
    """
    plt = pyplot()
    from matplotlib.patches import Rectangle

    n = len(frames)
    fig, axes = plt.subplots(2, n, figsize=(2.6 * n, 4.4), squeeze=False)
    for k, (image, (x0, y0, x1, y1)) in enumerate(frames):
        top, bottom = axes[0][k], axes[1][k]
        if image.ndim == 2:  # grey: on its full range (uint8, uint16 or [0, 1])
            top_max = {np.dtype(np.uint8): 255, np.dtype(np.uint16): 65535}.get(
                image.dtype, 1)
            top.imshow(image, cmap="gray", vmin=0, vmax=top_max, interpolation="nearest")
        else:
            top.imshow(image, interpolation="nearest")
        top.add_patch(Rectangle((x0 - 0.5, y0 - 0.5), x1 - x0, y1 - y0, fill=False,
                                edgecolor="red", linewidth=1.5))
        h, w = image.shape[:2]
        top.set_title((titles[k] if titles else f"frame {k + 1}") + f"\n{w} x {h}",
                      fontsize=7)
        bottom.imshow(window.apply(image), cmap="gray", interpolation="nearest",
                      vmin=None if window.normalize == "zscore" else 0,
                      vmax=None if window.normalize == "zscore" else 1)
        bottom.set_title(f"window {window.size[0]} x {window.size[1]}", fontsize=7)
        for ax in (top, bottom):
            ax.set_xticks([])
            ax.set_yticks([])
    fig.tight_layout()
    return fig
