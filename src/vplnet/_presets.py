"""Named configurations of the hand-camera classifier: the paper's, and the recommended one.

``"paper"`` is Heidemann & Ritter's (2003) configuration: the grey values of the 81 x 59
window, N_VQ = 12 cells, N_PCA = 8 components, N_LLM = 20 winner-take-all nodes, each window
in the cell of its best-match reference vector.  ``"recommended"`` is the configuration that
won across this project's test beds (docs/benchmarks.md, "Descriptors"): gradient-orientation
features (HOG) before the same VQ -> local PCA -> LLM chain, with the settings measured there.
Both use the closed-form solvers (``pca_solver="auto"``, ``llm_solver="lstsq"``), which give the
nets the paper's online rules converge to.
"""

from __future__ import annotations

from vplnet.features import descriptor_param
from vplnet.nets import HandCameraClassifier

__all__ = ["PRESETS", "make_classifier", "preset_params"]

# the parameters of each preset; "descriptor" is a parse_descriptor text, made for the window
PRESETS = {
    "paper": {"descriptor": "raw", "n_vq": 12, "n_pca": 8, "n_llm": 20, "llm_mode": "wta",
              "cell_assignment": "nearest"},
    "recommended": {"descriptor": "hog:power=0.5", "n_vq": 12, "n_pca": 32, "n_llm": 3,
                    "llm_mode": "soft", "cell_assignment": "soft"},
}


def preset_params(preset="recommended", *, window_shape=(59, 81)):
    """The classifier parameters of a preset, the descriptor built for ``window_shape``.

    Parameters
    ----------
    preset : {"recommended", "paper"}, default="recommended"
    window_shape : (int, int), default=(59, 81)
        ``(height, width)`` of the windows (:attr:`vplnet.data.Window.shape`).

    Returns
    -------
    params : dict
        Keyword arguments of :class:`vplnet.HandCameraClassifier` (``descriptor`` is
        ``None`` for raw windows).
    """
    if preset not in PRESETS:
        raise ValueError(f"preset={preset!r} is not known; expected one of {sorted(PRESETS)}.")
    params = dict(PRESETS[preset])
    params["descriptor"] = descriptor_param(params["descriptor"], window_shape=window_shape)
    return params


def make_classifier(preset="recommended", *, window_shape=(59, 81), **params):
    """A :class:`vplnet.HandCameraClassifier` in a preset configuration.

    Parameters
    ----------
    preset : {"recommended", "paper"}, default="recommended"
    window_shape : (int, int), default=(59, 81)
        ``(height, width)`` of the windows, for the descriptor.
    **params
        Any other :class:`~vplnet.HandCameraClassifier` parameter (e.g. ``random_state``),
        overriding the preset's.

    Returns
    -------
    classifier : HandCameraClassifier
        Unfitted.

    Examples
    --------
    >>> from vplnet import make_classifier
    >>> make_classifier("paper", random_state=0).get_params()["n_vq"]
    12
    """
    return HandCameraClassifier(**{**preset_params(preset, window_shape=window_shape),
                                   **params})
