"""Every estimator passes scikit-learn's estimator checks.

The instances use small sizes because the checks fit on a few dozen samples.
"""

from sklearn.neighbors import KNeighborsClassifier
from sklearn.tree import DecisionTreeClassifier
from sklearn.utils.estimator_checks import parametrize_with_checks

from vplnet import (
    AEVQuantizer,
    HandCameraClassifier,
    LocalLinearMap,
    SangerPCA,
    VPLClassifier,
)
from vplnet.evaluation import TableClassifier, baselines
from vplnet.evaluation._baselines import _PCAUpTo

ESTIMATORS = [
    AEVQuantizer(n_nodes=3, random_state=0),
    AEVQuantizer(n_nodes=3, algorithm="fscl", random_state=0),
    SangerPCA(n_components=2, random_state=0),
    SangerPCA(n_components=2, solver="exact"),
    LocalLinearMap(n_nodes=4, random_state=0),
    LocalLinearMap(n_nodes=4, mode="soft", solver="online", random_state=0),
    VPLClassifier(n_vq=3, n_pca=2, n_llm=4, random_state=0),
    VPLClassifier(n_vq=2, n_pca=2, n_llm=3, pca_solver="gha", llm_solver="online",
                  llm_mode="soft", random_state=0),
    HandCameraClassifier(n_vq=3, n_pca=2, n_llm=4, random_state=0),
    # the baselines' table classifiers as evaluated: 1-NN, PCA + 1-NN, PCA + RBF-SVM
    *(baselines(random_state=0)[name] for name in (
        "raw-pixel 1-NN", "PCA-20 + 1-NN (eigenspace)", "PCA-50 + RBF-SVM")),
    TableClassifier(KNeighborsClassifier(1), DecisionTreeClassifier(random_state=0)),
    _PCAUpTo(n_components=2, random_state=0),
]

# HandCameraClassifier predicts a table of strings (gesture, object, stability);
# these checks subtract predictions from each other, which only works for numbers.
# Its invariances are tested on string tables in tests/nets/test_tasks.py.
_NUMERIC_OUTPUT_CHECKS = {
    "check_estimators_pickle": "predictions are string tables; see test_tasks.py",
    "check_methods_sample_order_invariance": "predictions are string tables; see test_tasks.py",
    "check_methods_subset_invariance": "predictions are string tables; see test_tasks.py",
    "check_fit_idempotent": "predictions are string tables; see test_tasks.py",
}


# TableClassifier predicts the same string tables; its invariances are tested in
# tests/evaluation/test_eval_baselines.py.
_TABLE_OUTPUT_CHECKS = {
    check: "predictions are string tables; see tests/evaluation/test_eval_baselines.py"
    for check in _NUMERIC_OUTPUT_CHECKS
}


def _expected_failures(estimator):
    if isinstance(estimator, HandCameraClassifier):
        return _NUMERIC_OUTPUT_CHECKS
    if isinstance(estimator, TableClassifier):
        return _TABLE_OUTPUT_CHECKS
    return {}


@parametrize_with_checks(ESTIMATORS, expected_failed_checks=_expected_failures)
def test_sklearn_estimator_checks(estimator, check):
    check(estimator)
