"""The descriptor stage between the window and the nets: windows in, feature vectors out.

``Raw`` is the paper's input (the grey values themselves); ``HOG`` (compiled, equal to
``skimage.feature.hog``) the gradient-orientation histograms of the recommended
configuration.  Both are fixed functions of one window, scikit-learn transformers that a
``Pipeline`` or the classifiers' ``descriptor`` parameter puts before the VQ.

Per-window normalisation stays where it was, in :class:`vplnet.data.Window`
(``normalize="zscore"`` or ``"minmax"``): it is a step of cutting a frame into a window,
the same for every descriptor, and HOG's block normalisation makes it nearly moot (a
z-scored window has the same HOG up to the normalisation's ``eps``).  A grey image beside
HOG (block means of the window, for parts that differ in grey level) was measured and did
not earn a place (docs/benchmarks.md, "Descriptors").
"""

from ._base import Raw, WindowDescriptor
from ._hog import HOG
from ._registry import descriptor_from_dict
from ._spec import describe_descriptor, descriptor_param, parse_descriptor

__all__ = ["HOG", "Raw", "WindowDescriptor", "describe_descriptor", "descriptor_from_dict",
           "descriptor_param", "parse_descriptor"]
