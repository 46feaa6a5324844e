"""Every descriptor a model file may name, by class name (nothing else is ever built)."""

from ._base import Raw
from ._hog import HOG

DESCRIPTORS = {"HOG": HOG, "Raw": Raw}
