"""Evaluation: the paper's protocols and its results table.

:func:`leave_one_out_predict` is the paper's leave-one-out protocol; :func:`paper_table`
runs it for the paper's two configurations (VPL with N_VQ = 12 and plain PCA, N_VQ = 1) and
:func:`format_table` prints the result next to the figures of Heidemann & Ritter (2003).

:func:`make_splitter` and :func:`cross_validate_predict` add stratified k-fold, group
k-fold and a view split on scikit-learn's splitters; :func:`task_report` scores a
prediction per task, per class and per error kind; :func:`baselines` gives plain PCA,
eigenspace 1-NN, raw-pixel 1-NN and PCA + SVM as estimators of the same target table
(:class:`TableClassifier`).
"""

from vplnet.evaluation._baselines import TableClassifier, baselines
from vplnet.evaluation._metrics import TaskReport, scene_labels, task_report
from vplnet.evaluation._protocols import leave_one_out_predict
from vplnet.evaluation._splits import (
    PROTOCOLS,
    AbsentClassWarning,
    SceneStratifiedKFold,
    cross_validate_predict,
    make_splitter,
)
from vplnet.evaluation._sweep import FIG8_GRID, SweepProgress, SweepResult, SweepRow, sweep
from vplnet.evaluation._tune import TUNE_GRID, TuneResult, nested_cross_validate, tune_grid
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
    "AbsentClassWarning",
    "FIG8_GRID",
    "PAPER_RESULTS",
    "PROTOCOLS",
    "PaperResult",
    "SceneStratifiedKFold",
    "SweepProgress",
    "SweepResult",
    "SweepRow",
    "TUNE_GRID",
    "TableClassifier",
    "TableRow",
    "TaskReport",
    "TuneResult",
    "baselines",
    "cross_validate_predict",
    "format_table",
    "leave_one_out_predict",
    "make_splitter",
    "nested_cross_validate",
    "paper_estimators",
    "paper_table",
    "scene_labels",
    "sweep",
    "table_row",
    "task_report",
    "tune_grid",
]
