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
from vplnet.features import HOG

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
    # windows of 1 x 3 pixels, one-pixel cells (most checks feed 3 features)
    HOG(pixels_per_cell=(1, 1), cells_per_block=(1, 1), window_shape=(1, 3)),
    HOG(pixels_per_cell=(1, 1), cells_per_block=(1, 1), transform_sqrt=True,
        block_norm="L1", window_shape=(1, 3)),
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


# HOG's window_shape fixes the window length; these checks feed windows of another length
# and run in tests/features/test_hog.py with a HOG built for theirs.
_OTHER_LENGTH_CHECKS = {
    check: "feeds windows of another length than window_shape; see tests/features/test_hog.py"
    for check in ("check_estimators_overwrite_params", "check_estimators_fit_returns_self",
                  "check_readonly_memmap_input", "check_fit_idempotent",
                  "check_fit_check_is_fitted", "check_n_features_in",
                  "check_n_features_in_after_fitting", "check_positive_only_tag_during_fit",
                  "check_estimators_dtypes", "check_dtype_object", "check_fit2d_1sample",
                  "check_fit2d_1feature")
}


def _expected_failures(estimator):
    if isinstance(estimator, HOG):
        return _OTHER_LENGTH_CHECKS
    if isinstance(estimator, HandCameraClassifier):
        return _NUMERIC_OUTPUT_CHECKS
    if isinstance(estimator, TableClassifier):
        return _TABLE_OUTPUT_CHECKS
    return {}


@parametrize_with_checks(ESTIMATORS, expected_failed_checks=_expected_failures)
def test_sklearn_estimator_checks(estimator, check):
    check(estimator)
