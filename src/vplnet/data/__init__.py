"""Data: images in, windows out.

The built-in synthetic hand-camera set (:func:`make_hand_camera_set`), a small two-domain
set drawn with numpy alone (the simulated scene is :mod:`vplnet.sim`); labelled image sets
read from folders (:func:`load_image_set`, :class:`ImageSet`) and single image files
(:func:`read_grey_image`, with the bounds every reader applies); the processing window
(:class:`Window`) that turns a frame into the classifier's input vector; and the
fingerprint of training data (:func:`data_checksum`) that model files and sweeps keep.
"""

from vplnet.data._checksum import data_checksum
from vplnet.data._imageset import (
    IMAGE_SUFFIXES,
    ImageReadError,
    ImageSet,
    SkippedImage,
    load_image_set,
    read_grey_image,
)
from vplnet.data._mix import group_by_views, mix_image_sets, write_image_set
from vplnet.data._synthetic import (
    GESTURE_CLASSES,
    OBJECT_CLASSES,
    STABILITY_CLASSES,
    SyntheticSet,
    make_hand_camera_set,
)
from vplnet.data._window import Window

__all__ = [
    "GESTURE_CLASSES",
    "IMAGE_SUFFIXES",
    "ImageReadError",
    "ImageSet",
    "OBJECT_CLASSES",
    "STABILITY_CLASSES",
    "SkippedImage",
    "SyntheticSet",
    "Window",
    "data_checksum",
    "group_by_views",
    "load_image_set",
    "make_hand_camera_set",
    "mix_image_sets",
    "read_grey_image",
    "write_image_set",
]
