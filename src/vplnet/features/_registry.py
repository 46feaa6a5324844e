"""Every descriptor a model file may name, by class name (nothing else is ever built)."""

from ._base import Raw

DESCRIPTORS = {"Raw": Raw}
