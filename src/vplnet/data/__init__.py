"""Data: images in, windows out.

For now this holds the built-in synthetic hand-camera set (:func:`make_hand_camera_set`),
a small two-domain stand-in for the paper's 190 images until the simulated scenario exists.
"""

from vplnet.data._synthetic import (
    GESTURE_CLASSES,
    OBJECT_CLASSES,
    STABILITY_CLASSES,
    SyntheticSet,
    make_hand_camera_set,
)

__all__ = [
    "GESTURE_CLASSES",
    "OBJECT_CLASSES",
    "STABILITY_CLASSES",
    "SyntheticSet",
    "make_hand_camera_set",
]
