"""Model files: a fitted classifier as numpy arrays plus JSON metadata, without pickle.

:func:`save_model` writes a fitted :class:`~vplnet.VPLClassifier` or
:class:`~vplnet.HandCameraClassifier` atomically to one ``.npz`` archive; :func:`load_model`
rebuilds it without executing code from the file; :func:`model_info` reads the metadata
alone (what ``vplnet inspect`` prints); :func:`data_checksum` fingerprints training data.
"""

from vplnet.io._model_file import (
    ModelFileError,
    data_checksum,
    load_model,
    model_info,
    save_model,
)

__all__ = ["ModelFileError", "data_checksum", "load_model", "model_info", "save_model"]
