"""The descriptor stage between the window and the nets: windows in, feature vectors out.

``Raw`` is the paper's input (the grey values themselves); the others are fixed functions
of one window, scikit-learn transformers that a ``Pipeline`` or the classifiers'
``descriptor`` parameter puts before the VQ.
"""

from ._base import Raw, WindowDescriptor, descriptor_from_dict
from ._hog import HOG
from ._spec import describe_descriptor, parse_descriptor

__all__ = ["HOG", "Raw", "WindowDescriptor", "describe_descriptor", "descriptor_from_dict",
           "parse_descriptor"]
