"""Evaluation: the paper's protocols and its results table.

:func:`leave_one_out_predict` is the paper's leave-one-out protocol; :func:`paper_table`
runs it for the paper's two configurations (VPL with N_VQ = 12 and plain PCA, N_VQ = 1) and
:func:`format_table` prints the result next to the figures of Heidemann & Ritter (2003).
"""

from vplnet.evaluation._protocols import leave_one_out_predict
from vplnet.evaluation._table import (
    PAPER_RESULTS,
    PaperResult,
    TableRow,
    format_table,
    paper_estimators,
    paper_table,
    table_row,
)

__all__ = [
    "PAPER_RESULTS",
    "PaperResult",
    "TableRow",
    "format_table",
    "leave_one_out_predict",
    "paper_estimators",
    "paper_table",
    "table_row",
]
