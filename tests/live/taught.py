"""A set of four gestures with its trained model, and frames of a fifth to teach: what the
teaching tests (test_teach_warm.py, test_hostile_teach.py) start from."""

import shutil

import numpy as np

from vplnet import HandCameraClassifier
from vplnet.data import SetAppender, Window, load_image_set, make_hand_camera_set
from vplnet.io import save_model

KNOWN = ["left", "right", "come", "away"]
NEW = "up"


class Frame:
    """A frame as the teacher sees it: image, index, stamp (30 frames a second)."""

    def __init__(self, image, index):
        self.image, self.index, self.t_ns = image, index, index * 33_000_000


def four_gestures(root, n):
    """``(root, n0, ups)``: ``root/set`` of the four known gestures of a synthetic set of
    ``n`` gestures (seed 0; 59 x 81 frames: the window is the frame), the paper's model
    trained on it in ``root/hands.npz``, its row count, and the frames of the fifth gesture
    of a second set (seed 1)."""
    d = make_hand_camera_set(n, 0, random_state=0)
    frames = np.round(d.images * 255).astype(np.uint8)
    with SetAppender(root / "set", window=Window()) as app:
        for im, g in zip(frames, d.targets[:, 0]):
            if g in KNOWN:
                app.append(im, gesture=g)
        n0 = app.n_rows
    data = load_image_set(root / "set")
    model = HandCameraClassifier(12, 8, 20, random_state=0).fit(data.windows(Window()),
                                                                 data.targets)
    save_model(model, root / "hands.npz", window=Window())
    d1 = make_hand_camera_set(n, 0, random_state=1)
    ups = np.round(d1.images[d1.targets[:, 0] == NEW] * 255).astype(np.uint8)
    return root, n0, ups


def copy_of(known, tmp_path):
    """``(n0, ups)``, the set and model of ``known`` copied into ``tmp_path``."""
    root, n0, ups = known
    shutil.copytree(root / "set", tmp_path / "set")
    shutil.copy(root / "hands.npz", tmp_path / "hands.npz")
    return n0, ups
