"""The descriptor stage between the window and the nets: windows in, feature vectors out.

``Raw`` is the paper's input (the grey values themselves); the others are fixed functions
of one window, scikit-learn transformers that a ``Pipeline`` or the classifiers'
``descriptor`` parameter puts before the VQ.
"""

from ._base import Raw, WindowDescriptor, descriptor_from_dict

__all__ = ["Raw", "WindowDescriptor", "descriptor_from_dict"]
