"""Image-like windows built in code: the data-free stand-in for ../shared/data in the gold tests.

``object_views`` renders a COIL-20-like set: a few objects, each a handful of anisotropic
Gaussian blobs and a textured patch on a turntable (blobs at 3-D positions, rotated about
the vertical axis and projected, fading as they turn away), under a fixed light gradient,
with pixel noise, quantised to k / 255 like the real images.  The turntable is not an
isometry of the image, so a cell's covariance has distinct leading eigenvalues (no
degenerate pairs, as an in-plane rotation would give), which GHA-against-SVD tests need.

Everything is deterministic: the same arguments give the same windows.
"""

import numpy as np


def _objects(n_objects, rng, n_blobs=6):
    """Random objects: blobs with 3-D positions, widths, orientations and grey values."""
    objects = []
    for _ in range(n_objects):
        objects.append({
            "pos": rng.uniform(-0.3, 0.3, (n_blobs, 3)),
            "sigma": rng.uniform(0.05, 0.16, (n_blobs, 2)),
            "theta": rng.uniform(0, np.pi, n_blobs),
            "amp": rng.uniform(0.3, 0.9, n_blobs) * rng.choice([1, -0.5], n_blobs, p=[0.8, 0.2]),
            "freq": rng.uniform(6, 14),
            "wave_angle": rng.uniform(0, np.pi),
            "body": rng.uniform(0.18, 0.3, 2),
        })
    return objects


def _render(obj, phi, shape, light):
    """One view of ``obj`` turned by ``phi`` radians, as an image of ``shape`` in [0, 1]."""
    h, w = shape
    s = min(h, w)
    yy, xx = np.mgrid[0:h, 0:w]
    u = (xx - (w - 1) / 2) / s  # image coordinates, unit = the shorter side
    v = (yy - (h - 1) / 2) / s
    c, sn = np.cos(phi), np.sin(phi)
    # the body: an ellipse whose width follows the turn
    bw = obj["body"][0] * (0.7 + 0.3 * abs(c)) + obj["body"][1] * 0.3 * abs(sn)
    img = 0.35 * np.exp(-0.5 * ((u / bw) ** 2 + (v / obj["body"][1]) ** 2) ** 2)
    for (x0, y0, z0), (sa, sb), th, a in zip(obj["pos"], obj["sigma"], obj["theta"],
                                             obj["amp"]):
        x, z = x0 * c + z0 * sn, -x0 * sn + z0 * c  # turned about the vertical axis
        vis = 0.5 + 0.5 * np.tanh(6 * z + 1)  # fades as it turns away
        th2 = th + 0.6 * phi  # the blob's own orientation turns too (foreshortening)
        du, dv = u - x, v - y0
        p = du * np.cos(th2) + dv * np.sin(th2)
        q = -du * np.sin(th2) + dv * np.cos(th2)
        sa2 = sa * (0.6 + 0.4 * abs(np.cos(phi + th)))
        img = img + a * vis * np.exp(-0.5 * ((p / sa2) ** 2 + (q / sb) ** 2))
    # a textured patch on the front face: a grating under a Gaussian envelope
    wa = obj["wave_angle"] + 0.5 * phi
    env = np.exp(-0.5 * ((u - 0.15 * sn) ** 2 + v ** 2) / 0.12 ** 2) * (0.5 + 0.5 * c)
    img = img + 0.15 * env * np.sin(obj["freq"] * 2 * np.pi * (u * np.cos(wa) + v * np.sin(wa)))
    return img * light


def object_views(n_objects=20, n_poses=72, shape=(32, 32), noise=0.01, seed=20):
    """A COIL-20-like set: ``n_objects`` objects x ``n_poses`` poses (a full turn).

    Returns the dict of the ``coil20`` fixture: ``images`` (n, h, w) float32 in [0, 1]
    (grey values k / 255), ``X`` the flattened windows, ``object`` 1..n_objects and
    ``pose`` 0..n_poses-1, objects in blocks of their poses.
    """
    rng = np.random.default_rng(seed)
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w]
    light = 0.8 + 0.2 * (xx / max(w - 1, 1)) * (1 - 0.5 * yy / max(h - 1, 1))
    images = np.empty((n_objects * n_poses, h, w))
    for k, obj in enumerate(_objects(n_objects, rng)):
        for p in range(n_poses):
            images[k * n_poses + p] = _render(obj, 2 * np.pi * p / n_poses, shape, light)
    images += rng.normal(0, noise, images.shape)
    images = np.round(np.clip(images, 0, 1) * 255).astype(np.float32) / 255.0
    return {"images": images, "X": images.reshape(len(images), -1),
            "object": np.repeat(np.arange(1, n_objects + 1), n_poses),
            "pose": np.tile(np.arange(n_poses), n_objects)}


def windows(n, shape, seed=0, normalize=None):
    """``n`` flattened views of ``shape`` (height, width), of objects and poses drawn at
    random, float32 in [0, 1] (not quantised); ``normalize="zscore"`` gives every window
    zero mean and unit variance (negative grey values)."""
    rng = np.random.default_rng(seed)
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w]
    light = 0.8 + 0.2 * (xx / max(w - 1, 1)) * (1 - 0.5 * yy / max(h - 1, 1))
    objects = _objects(max(1, n // 2), rng)
    X = np.stack([_render(objects[i % len(objects)], rng.uniform(0, 2 * np.pi), shape, light)
                  for i in range(n)]).reshape(n, -1)
    X = np.clip(X + rng.normal(0, 0.01, X.shape), 0, 1)
    if normalize == "zscore":
        X = (X - X.mean(axis=1, keepdims=True)) / X.std(axis=1, keepdims=True)
    return np.ascontiguousarray(X, dtype=np.float32)
