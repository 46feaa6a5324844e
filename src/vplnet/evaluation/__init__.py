"""Evaluation: the paper's protocols, its results table, baselines, tuning and sweeps.

:func:`cross_validate_predict` runs every protocol -- leave-one-out (``protocol="loo"``, the
paper's; :func:`leave_one_out_predict` for short), stratified k-fold, group k-fold and a view
split (:func:`make_splitter`) -- on one fold runner (joblib, one BLAS thread per fit).
:func:`task_report` scores a prediction per task, per class and per error kind, and
:class:`ResultRow` is the row of every table of results: :func:`paper_table` (the paper's two
configurations, VPL with N_VQ = 12 and plain PCA, N_VQ = 1, printed by :func:`format_table`
next to the figures of Heidemann & Ritter 2003), :func:`sweep` (a grid such as the paper's
Fig. 8, locally or on Dask, in a resumable :class:`SweepResult` file) and the report.
:func:`baselines` gives plain PCA, eigenspace 1-NN, raw-pixel 1-NN and PCA + SVM as
estimators of the same target table (:class:`TableClassifier`);
:func:`nested_cross_validate` chooses the configuration per fold.
"""

from vplnet.evaluation._baselines import TableClassifier, baselines
from vplnet.evaluation._checks import target_table
from vplnet.evaluation._metrics import TaskReport, scene_labels, task_report
from vplnet.evaluation._paper import (
    PAPER_RESULTS,
    PaperResult,
    format_table,
    paper_estimators,
    paper_result_of,
    paper_table,
)
from vplnet.evaluation._plan import FIG8_GRID
from vplnet.evaluation._progress import SweepProgress
from vplnet.evaluation._protocols import (
    PROTOCOLS,
    AbsentClassWarning,
    ProtocolError,
    SceneStratifiedKFold,
    make_splitter,
)
from vplnet.evaluation._results import (
    PLAIN_PCA,
    ResultRow,
    SweepResult,
    check_writable,
)
from vplnet.evaluation._runner import cross_validate_predict, leave_one_out_predict
from vplnet.evaluation._sweep import sweep
from vplnet.evaluation._tune import TUNE_GRID, TuneResult, nested_cross_validate, tune_grid

__all__ = [
    "AbsentClassWarning",
    "FIG8_GRID",
    "PAPER_RESULTS",
    "PLAIN_PCA",
    "PROTOCOLS",
    "PaperResult",
    "ProtocolError",
    "ResultRow",
    "SceneStratifiedKFold",
    "SweepProgress",
    "SweepResult",
    "TUNE_GRID",
    "TableClassifier",
    "TaskReport",
    "TuneResult",
    "baselines",
    "check_writable",
    "cross_validate_predict",
    "format_table",
    "leave_one_out_predict",
    "make_splitter",
    "nested_cross_validate",
    "paper_estimators",
    "paper_result_of",
    "paper_table",
    "scene_labels",
    "sweep",
    "target_table",
    "task_report",
    "tune_grid",
]
