"""Reports a person can open: the paper's figures, per-task and per-class recall, where the
errors fall, the confusion matrices, the codebook pictures and a parameter sweep, in one HTML
file or Markdown + PNG files.

:func:`build_report` computes everything (cross-validated predictions of the VPL and the
baselines, one :class:`vplnet.evaluation.ResultRow` each, a VPL fitted on the whole set, the
pictures of :mod:`vplnet.plots`; with the view protocol, everything on the test windows and
the VPL trained on the training views; a sweep results file through :func:`read_sweep`, the
sweep's own reader); :func:`write_report` writes it atomically.  ``vplnet report`` is the command line.
"""

from vplnet.report._build import Report, ReportFigure, build_report, read_sweep
from vplnet.report._write import FORMATS, check_target, render, write_report

__all__ = [
    "FORMATS",
    "Report",
    "ReportFigure",
    "build_report",
    "check_target",
    "read_sweep",
    "render",
    "write_report",
]
