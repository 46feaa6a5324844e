"""vplnet: view-based recognition for robot hand cameras.

The VPL classifier of Heidemann & Ritter (2003) -- vector quantisation with
activity equalisation, local PCA nets trained by Sanger's rule, and Local
Linear Map experts -- as scikit-learn estimators, with the paper's three-task
output layout (gestures, objects in the grip, grasp stability).
"""

from ._presets import PRESETS, make_classifier
from ._version import __version__
from .nets import (
    AEVQuantizer,
    HandCameraClassifier,
    LocalLinearMap,
    Recognition,
    SangerPCA,
    VPLClassifier,
    parse_targets,
    scene_accuracy,
    stability_accuracy,
)

__all__ = [
    "AEVQuantizer",
    "HandCameraClassifier",
    "LocalLinearMap",
    "PRESETS",
    "Recognition",
    "SangerPCA",
    "VPLClassifier",
    "__version__",
    "make_classifier",
    "parse_targets",
    "scene_accuracy",
    "stability_accuracy",
]
