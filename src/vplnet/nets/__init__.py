"""The learning machine: AEV vector quantisation, Sanger PCA nets, LLM experts, VPL."""

from ._aev import AEVQuantizer
from ._classifier import VPLClassifier
from ._llm import LocalLinearMap
from ._sanger import SangerPCA
from ._tasks import (
    HandCameraClassifier,
    Recognition,
    parse_targets,
    scene_accuracy,
    stability_accuracy,
)

__all__ = [
    "AEVQuantizer",
    "HandCameraClassifier",
    "LocalLinearMap",
    "Recognition",
    "SangerPCA",
    "VPLClassifier",
    "parse_targets",
    "scene_accuracy",
    "stability_accuracy",
]
