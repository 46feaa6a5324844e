"""Hand-centring feedback: where should the instructor move the hand to be recognised?

The paper asks for the hand "roughly centred under the camera" and names acoustic feedback
for centring and recognisability as future work.  :class:`CentringSearch` looks at small
shifts of the processing window over the frame and takes the one whose window the model
explains best -- the lowest local-PCA **reconstruction error** (squared distance of the
window to its best-match cell's principal subspace; low means "looks like the training
data").  If the best shift is clearly better than no shift, the hand sits off centre by
that shift, and the cue says which way to move it.

Along an axis where the error hardly changes, the best shift's component is noise: a
descriptor's cells (HOG pools 8 x 8 pixels) make the error surface flat across the
direction the hand is really off, so the plain minimum told a hand 4 px right of centre to
move "4 px left, 1 px towards you" and got the sign of one axis wrong half the time.  So
the cue keeps a component only when the shift without it explains the window clearly
worse (its error more than ``1 + min_axis_gain`` times the best's); otherwise it gives the
smaller correction.  Measured by ``benchmarks/bench_centring.py`` (4 px shifts of 60
held-out synthetic hands, both signs right): the recommended (HOG) model 0.50-0.53 across
and 0.28-0.32 along before, 0.95 and 0.83-0.85 with the rule; the paper's raw windows
0.65 / 0.77-0.78 before, 0.87-0.90 / 0.88-0.90 with it.

For speed the search resamples the processing rectangle, grown by the largest shift on
every side, **once** at the window's scale and cuts the shifted windows out of that one
image, so shifts are whole window pixels (at 640 x 480 one window pixel is about 6-8 frame
pixels; the cue reports frame pixels).  The unshifted window cut this way equals
:meth:`~vplnet.data.Window.apply` up to the resampling of the grown rectangle (a tested
tolerance); the classification itself always uses ``apply``.

Directions are the user's, as for the gestures (image top = *away* from the user, image
left = the user's *left*): a hand found right of centre is told to move *left*, one found
low in the image (towards the user) to move *away*.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from PIL import Image

from vplnet.data import Window

__all__ = ["CentringCue", "CentringSearch"]


@dataclass(frozen=True)
class CentringCue:
    """The result of one search.

    Attributes
    ----------
    dx, dy : int
        Where the hand was found relative to the centre, in frame pixels (x right, y down).
    error, error_centre : float
        Reconstruction error of the best and of the unshifted window.
    centred : bool
        No shift was clearly better (``error > (1 - min_gain) * error_centre``).
    text : str
        The cue: ``"hand centred"`` or e.g. ``"move the hand 8 px left, 6 px away from you"``.
    """

    dx: int
    dy: int
    error: float
    error_centre: float
    centred: bool
    text: str

    def to_dict(self):
        return {"dx": self.dx, "dy": self.dy, "error": self.error,
                "error_centre": self.error_centre, "centred": self.centred, "text": self.text}


class CentringSearch:
    """Search small shifts of the window for the lowest reconstruction error.

    Parameters
    ----------
    model : fitted HandCameraClassifier
    window : Window
        The model's window.
    max_shift : int, default 3
        Largest shift, in window pixels, in each direction; ``(2 max_shift + 1)**2`` windows
        are tried.
    min_gain : float, default 0.1
        A shift must lower the error by this fraction to count as off-centre.
    min_axis_gain : float, default 0.12
        The best shift's component along x (or y) is kept only when the shift without it
        has an error above ``(1 + min_axis_gain)`` times the best's (see the module notes);
        0 keeps the plain minimum.
    """

    def __init__(self, model, window, *, max_shift=3, min_gain=0.1, min_axis_gain=0.12):
        if isinstance(max_shift, bool) or not isinstance(max_shift, int) or max_shift < 1:
            raise ValueError(f"max_shift={max_shift!r} should be a positive integer "
                             "(window pixels)")
        if not 0 <= min_gain < 1:
            raise ValueError(f"min_gain={min_gain!r} should be in [0, 1)")
        if not (isinstance(min_axis_gain, (int, float)) and not isinstance(min_axis_gain, bool)
                and 0 <= min_axis_gain < 10):
            raise ValueError(f"min_axis_gain={min_axis_gain!r} should be a number in [0, 10) "
                             "(a fraction of the best shift's error)")
        self.model, self.window = model, window
        self.max_shift, self.min_gain = max_shift, float(min_gain)
        self.min_axis_gain = float(min_axis_gain)
        self._geometry = {}
        self._neutral = Window(size=window.size, rect=None, fit="stretch", normalize=None)

    def _geom(self, height, width):
        key = (height, width)
        if key not in self._geometry:
            x0, y0, x1, y1 = self.window.crop_box(height, width)
            w, h = x1 - x0, y1 - y0
            out_w, out_h = self.window.size
            if self.window.fit == "stretch":
                sx, sy = out_w / w, out_h / h
                nw, nh = out_w, out_h
            else:
                s = min(out_w / w, out_h / h)
                sx = sy = s
                nw = min(out_w, max(1, int(math.floor(w * s + 0.5))))
                nh = min(out_h, max(1, int(math.floor(h * s + 0.5))))
            m = self.max_shift
            px, py = int(math.ceil(m / sx)), int(math.ceil(m / sy))  # frame-pixel margin
            gw = max(nw + 2 * m, int(round((w + 2 * px) * nw / w)))
            gh = max(nh + 2 * m, int(round((h + 2 * py) * nh / h)))
            self._geometry[key] = (x0, y0, w, h, nw, nh, px, py, gw, gh, sx, sy)
        return self._geometry[key]

    def windows(self, grey):
        """The shifted windows of a grey float32 frame: (shifts, X) with X (n, n_features)."""
        H, W = grey.shape
        x0, y0, w, h, nw, nh, px, py, gw, gh, sx, sy = self._geom(H, W)
        padded = np.pad(grey, ((py, py), (px, px)), mode="edge")
        region = padded[y0:y0 + h + 2 * py, x0:x0 + w + 2 * px]
        resample = (Image.Resampling.BOX if gw <= region.shape[1] and gh <= region.shape[0]
                    else Image.Resampling.BILINEAR)
        big = np.asarray(Image.fromarray(np.ascontiguousarray(region, dtype=np.float32))
                         .resize((gw, gh), resample=resample), dtype=np.float32)
        cx, cy = (gw - nw) // 2, (gh - nh) // 2  # the unshifted window's corner in `big`
        out_w, out_h = self.window.size
        ox, oy = (out_w - nw) // 2, (out_h - nh) // 2
        m = self.max_shift
        shifts, rows = [], []
        for dy in range(-m, m + 1):
            for dx in range(-m, m + 1):
                sub = big[cy + dy:cy + dy + nh, cx + dx:cx + dx + nw]
                out = np.zeros((out_h, out_w), dtype=np.float32)
                out[oy:oy + nh, ox:ox + nw] = sub
                rows.append(out)
                shifts.append((dx, dy))
        X = np.stack(rows)
        np.clip(X, 0.0, 1.0, out=X)
        if self.window.normalize == "zscore":
            mu = X.mean(axis=(1, 2), keepdims=True, dtype=np.float64)
            sd = X.std(axis=(1, 2), keepdims=True, dtype=np.float64)
            X = np.where(sd > 0, (X - mu) / np.where(sd > 0, sd, 1), 0).astype(np.float32)
        elif self.window.normalize == "minmax":
            lo = X.min(axis=(1, 2), keepdims=True)
            hi = X.max(axis=(1, 2), keepdims=True)
            X = np.where(hi > lo, (X - lo) / np.where(hi > lo, hi - lo, 1), 0).astype(np.float32)
        return shifts, X.reshape(len(X), -1), (sx, sy)

    def search(self, image):
        """One frame (any form ``Window.apply`` takes) -> :class:`CentringCue`."""
        grey = self._neutral._grey(image)
        shifts, X, (sx, sy) = self.windows(grey)
        err = self.model.reconstruction_error(X).astype(np.float64)
        (dxw, dyw), eb, e0 = self.pick(shifts, err)
        dx, dy = int(round(dxw / sx)), int(round(dyw / sy))
        centred = (dxw, dyw) == (0, 0)
        if centred:
            text = "hand centred"
        else:
            parts = []
            if dx:
                parts.append(f"{abs(dx)} px {'left' if dx > 0 else 'right'}")
            if dy:
                parts.append(f"{abs(dy)} px {'away from you' if dy > 0 else 'towards you'}")
            text = "move the hand " + ", ".join(parts)
        return CentringCue(dx, dy, eb, e0, centred, text)

    def pick(self, shifts, errors):
        """The shift the cue reports from every shift's error: ``((dx, dy), error,
        error_centre)`` in window pixels (the rule of the module notes)."""
        err = np.asarray(errors, dtype=np.float64)
        at = {s: i for i, s in enumerate(shifts)}
        e0 = float(err[at[(0, 0)]])
        best = int(np.argmin(err))
        eb = float(err[best])
        if not eb < (1.0 - self.min_gain) * e0:
            return (0, 0), e0, e0
        bx, by = shifts[best]
        if bx and by and self.min_axis_gain > 0:
            limit = (1.0 + self.min_axis_gain) * eb
            ex, ey = float(err[at[(bx, 0)]]), float(err[at[(0, by)]])  # without dy / dx
            if ex <= limit or ey <= limit:  # one component explains it: drop the other
                (bx, by), eb = ((bx, 0), ex) if ex <= ey else ((0, by), ey)
        return (bx, by), eb, e0
