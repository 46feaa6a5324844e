"""Data: images in, windows out.

The built-in synthetic hand-camera set (:func:`make_hand_camera_set`), a small two-domain
set drawn with numpy alone (the simulated scene is :mod:`vplnet.sim`); labelled image sets
read from folders (:func:`load_image_set`, :class:`ImageSet`) and single image files
(:func:`read_grey_image`, with the bounds every reader applies); the processing window
(:class:`Window`) that turns a frame into the classifier's input vector, and the one a set
stores (:func:`read_set_window`, :func:`write_set_window`); a set that grows one durable
capture at a time (:class:`SetAppender`, what collecting and teaching write); and the
fingerprint of training data (:func:`data_checksum`) that model files and sweeps keep.

Robot-side data: ROS image messages (``sensor_msgs/Image``, ``CompressedImage``) to frames
and back (:func:`decode_image_message`, :func:`encode_compressed_image`), and ROS 2 bags
(MCAP; the ``bag`` extra): their image topics (:func:`bag_topics`), their frames
(:func:`read_bag_frames`) and image sets made from them (:func:`bag_to_image_set`).
"""

from vplnet.data._append import AppendedRow, SetAppender, parse_class_list
from vplnet.data._bag import (
    BagTopic,
    TruncatedBagWarning,
    bag_to_image_set,
    bag_topics,
    read_bag_frames,
)
from vplnet.data._checksum import data_checksum
from vplnet.data._images import IMAGE_SUFFIXES, ImageReadError, read_grey_image
from vplnet.data._imageset import ImageSet, SkippedImage, load_image_set
from vplnet.data._mix import group_by_views, mix_image_sets, write_image_set
from vplnet.data._ros_images import (
    ROS_IMAGE_ENCODINGS,
    StampedFrame,
    decode_image_message,
    encode_compressed_image,
)
from vplnet.data._set_window import WINDOW_FILE, read_set_window, write_set_window
from vplnet.data._synthetic import (
    GESTURE_CLASSES,
    OBJECT_CLASSES,
    STABILITY_CLASSES,
    SyntheticSet,
    make_hand_camera_set,
)
from vplnet.data._window import Window

__all__ = [
    "AppendedRow",
    "BagTopic",
    "GESTURE_CLASSES",
    "IMAGE_SUFFIXES",
    "ImageReadError",
    "ImageSet",
    "OBJECT_CLASSES",
    "ROS_IMAGE_ENCODINGS",
    "STABILITY_CLASSES",
    "SetAppender",
    "SkippedImage",
    "StampedFrame",
    "SyntheticSet",
    "TruncatedBagWarning",
    "WINDOW_FILE",
    "Window",
    "bag_to_image_set",
    "bag_topics",
    "data_checksum",
    "decode_image_message",
    "encode_compressed_image",
    "group_by_views",
    "load_image_set",
    "make_hand_camera_set",
    "mix_image_sets",
    "parse_class_list",
    "read_bag_frames",
    "read_grey_image",
    "read_set_window",
    "write_image_set",
    "write_set_window",
]
