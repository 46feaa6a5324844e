"""Fixtures of the live tests: a model on the built-in synthetic set, its calibration, frames."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))  # rosbridge_server


@pytest.fixture(scope="session")
def trained():
    """A HandCameraClassifier on the synthetic set (seed 0), calibrated out-of-fold."""
    from vplnet import HandCameraClassifier
    from vplnet.data import make_hand_camera_set
    from vplnet.live import calibrate

    data = make_hand_camera_set(130, 60, random_state=0)
    model = HandCameraClassifier(12, 8, 20, random_state=0).fit(data.X, data.targets)
    cal = calibrate(model, data.X, data.targets)
    return {"data": data, "model": model, "calibration": cal}


@pytest.fixture(scope="session")
def held_out(trained):
    """Windows of a second synthetic set (seed 1) that the model recognises correctly.

    Returns a dict: class name ("gesture:left", "object:cube", ...) -> list of uint8 frames
    (59 x 81, the window's own size, so the window is the frame), plus "stability" ->
    list of (frame, object, stability) for correctly recognised grasps.
    """
    from vplnet.data import make_hand_camera_set

    data = make_hand_camera_set(60, 30, random_state=1)
    model = trained["model"]
    r = model.recognise(data.X)
    pred = r.table()
    out, stab = {}, []
    for i in range(len(data.X)):
        if not (pred[i] == data.targets[i]).all():
            continue
        frame = np.round(data.images[i] * 255).astype(np.uint8)
        g, o, s = data.targets[i]
        out.setdefault(f"gesture:{g}" if g else f"object:{o}", []).append(frame)
        if o:
            stab.append((frame, o, s))
    out["stability"] = stab
    return out


@pytest.fixture(scope="session")
def blank_frame():
    """The empty table: uniform grey 0.44 (the synthetic table's albedo)."""
    return np.full((59, 81), round(0.44 * 255), dtype=np.uint8)
