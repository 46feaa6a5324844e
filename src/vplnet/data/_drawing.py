"""Drawing the synthetic hand-camera scene: signed distance fields, the pixel grid, the camera.

The shapes of :mod:`vplnet.data._synthetic` are signed distance fields (negative inside),
vectorised over the pixel centres of a :class:`Canvas`, painted with anti-aliased coverage,
lit by a diffuse light with vignetting and finished by an 8-bit camera with Gaussian noise.
Everything is laid out in the pixel units of the paper's 81 x 59 window ("reference pixels");
other window sizes sample the same scene on a finer or coarser grid.
"""

import math

import numpy as np

REF_W, REF_H = 81, 59
CX, CY = (REF_W - 1) / 2.0, (REF_H - 1) / 2.0

NOISE_SIGMA = 0.012  # the camera's Gaussian noise (grey values in [0, 1])
# Lighting jitter between windows: relative gain, direction of the gradient (degrees).
LIGHT_JITTER = {"gain": 0.05, "turn_sd": 10.0}


# ----------------------------------------------------------------------------------------
# signed distance fields (negative inside), vectorised over arrays of points


def norm(a, b):
    # sqrt(a^2 + b^2): several times faster than np.hypot, and safe at these magnitudes
    return np.sqrt(a * a + b * b)


def frame_coords(x, y, ox, oy, angle_deg):
    """Coordinates of (x, y) in a frame at (ox, oy) whose u axis points at `angle_deg`."""
    c, s = unit(angle_deg)
    dx, dy = x - ox, y - oy
    return dx * c + dy * s, -dx * s + dy * c


def sd_circle(u, v, r):
    return norm(u, v) - r


def sd_ellipse(u, v, a, b):
    # Quilez's first-order approximation, exact on the boundary.
    k0 = norm(u / a, v / b)
    k1 = norm(u / (a * a), v / (b * b)) + 1e-9
    return k0 * (k0 - 1.0) / k1


def sd_box(u, v, hu, hv, r=0.0):
    qu = np.abs(u) - hu + r
    qv = np.abs(v) - hv + r
    outside = norm(np.maximum(qu, 0.0), np.maximum(qv, 0.0))
    return outside + np.minimum(np.maximum(qu, qv), 0.0) - r


def sd_capsule(x, y, ax, ay, bx, by, r0, r1=None):
    """Capsule from a (radius r0) to b (radius r1); a tapered one if r1 differs."""
    r1 = r0 if r1 is None else r1
    pax, pay = x - ax, y - ay
    bax, bay = bx - ax, by - ay
    h = np.clip((pax * bax + pay * bay) / (bax * bax + bay * bay), 0.0, 1.0)
    return norm(pax - bax * h, pay - bay * h) - (r0 + (r1 - r0) * h)


def sd_polygon(u, v, verts):
    """Exact signed distance to a simple polygon (Quilez)."""
    verts = [(float(a), float(b)) for a, b in verts]
    d = (u - verts[0][0]) ** 2 + (v - verts[0][1]) ** 2
    sign = np.ones_like(u)
    n = len(verts)
    for i in range(n):
        (xi, yi), (xj, yj) = verts[i], verts[i - 1]
        ex, ey = xj - xi, yj - yi
        wx, wy = u - xi, v - yi
        h = np.clip((wx * ex + wy * ey) / (ex * ex + ey * ey), 0.0, 1.0)
        d = np.minimum(d, (wx - ex * h) ** 2 + (wy - ey * h) ** 2)
        c1 = v >= yi
        c2 = v < yj
        c3 = ex * wy > ey * wx
        flip = (c1 & c2 & c3) | (~c1 & ~c2 & ~c3)
        sign = np.where(flip, -sign, sign)
    return sign * np.sqrt(d)


def regular_polygon(n, r, phase_deg=0.0):
    a = np.deg2rad(phase_deg) + 2.0 * np.pi * np.arange(n) / n
    return np.stack([r * np.cos(a), r * np.sin(a)], axis=1)


def unit(angle_deg):
    # Python floats, so that float32 fields stay float32 (NEP 50)
    a = math.radians(angle_deg)
    return math.cos(a), math.sin(a)


# ----------------------------------------------------------------------------------------
# painting


class Canvas:
    """Pixel-centre grid of one window size, in reference-pixel coordinates."""

    def __init__(self, width: int, height: int):
        sx, sy = REF_W / width, REF_H / height
        xs = (np.arange(width) + 0.5) * sx - 0.5
        ys = (np.arange(height) + 0.5) * sy - 0.5
        # float32 halves the memory traffic of every field evaluation
        self.x, self.y = (g.astype(np.float32) for g in np.meshgrid(xs, ys))
        self.shape = (height, width)
        self.scale = (sx, sy)
        # width of the anti-aliased edge: one output pixel, in reference pixels
        self.aa = float(max(sx, sy))
        xn = (self.x - CX) / (REF_W / 2.0)
        yn = (self.y - CY) / (REF_H / 2.0)
        self.xn, self.yn = xn, yn
        self.vignette = 1.0 - 0.16 * (xn * xn + yn * yn) / 2.0

    def shift(self, a, dx, dy):
        """`a` moved by (dx, dy) reference pixels, rounded to whole output pixels."""
        jx = int(round(dx / self.scale[0]))
        jy = int(round(dy / self.scale[1]))
        h, w = self.shape
        padded = np.pad(a, ((max(jy, 0), max(-jy, 0)), (max(jx, 0), max(-jx, 0))), mode="edge")
        y0, x0 = max(-jy, 0), max(-jx, 0)
        return padded[y0:y0 + h, x0:x0 + w]

    def coverage(self, d, soft=0.0):
        """Anti-aliased coverage of the shape ``d <= 0``; `soft` widens the edge."""
        w = self.aa + soft
        return np.clip(0.5 - d / w, 0.0, 1.0)


def paint(img, cover, colour):
    img += (colour - img) * cover


def rim(d, colour, depth=0.3, width=1.6):
    """Darken `colour` towards the inside edge of a shape: reads as an outline / crease."""
    return colour * (1.0 - depth * np.exp(-((d / width) ** 2)))


def illumination(cv, rng):
    """Diffuse light: gain jitter, a soft gradient from the upper left, lens vignetting."""
    gain = 1.0 + rng.uniform(-LIGHT_JITTER["gain"], LIGHT_JITTER["gain"])
    light_dir = rng.normal(-135.0, LIGHT_JITTER["turn_sd"])  # from the upper left
    lx, ly = unit(light_dir)
    grad = 1.0 + 0.08 * (cv.xn * lx + cv.yn * ly)
    params = {"light_gain": float(gain), "light_dir_deg": float(light_dir)}
    return gain * grad * cv.vignette, params


def finish(cv, albedo, light, rng):
    img = albedo * light + rng.normal(0.0, NOISE_SIGMA, size=cv.shape).astype(np.float32)
    # 8-bit camera: clip and quantise to 256 grey levels
    return np.round(np.clip(img, 0.0, 1.0) * 255.0) / np.float32(255.0)
