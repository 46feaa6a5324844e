"""Pictures of a fitted VPL and of its predictions, as scikit-learn-style Display objects.

Each Display has ``from_estimator`` / ``from_predictions`` class methods and ``plot(ax=None)``
returning itself, with the matplotlib ``figure_`` and ``ax_`` / ``axes_`` as attributes (like
:class:`sklearn.metrics.ConfusionMatrixDisplay`), and ``save(path, *, dpi=120, tight=False,
close=False)``, which writes the figure atomically to a ``.png``, ``.svg`` or ``.pdf``
file.  Matplotlib is imported only when a picture is drawn (``pip install "vplnet[plot]"``).
"""

from vplnet.plots._codebook import CodebookDisplay, CodebookUseDisplay
from vplnet.plots._common import SAVE_SUFFIXES
from vplnet.plots._components import LocalComponentsDisplay
from vplnet.plots._confusion import TaskConfusionDisplay
from vplnet.plots._errors import ErrorExamplesDisplay
from vplnet.plots._sweep import SweepDisplay

__all__ = [
    "CodebookDisplay",
    "CodebookUseDisplay",
    "ErrorExamplesDisplay",
    "LocalComponentsDisplay",
    "SAVE_SUFFIXES",
    "SweepDisplay",
    "TaskConfusionDisplay",
]
