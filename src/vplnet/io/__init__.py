"""Model files: a fitted classifier as numpy arrays plus JSON metadata, without pickle.

:func:`save_model` writes a fitted :class:`~vplnet.VPLClassifier` or
:class:`~vplnet.HandCameraClassifier` atomically to one ``.npz`` archive; :func:`load_model`
rebuilds it without executing code from the file; :func:`model_info` reads the metadata
alone (what ``vplnet inspect`` prints).  The training data's fingerprint that a model file
keeps is :func:`vplnet.data.data_checksum`.
"""

from vplnet.io._model_file import load_model, model_info, save_model
from vplnet.io._reader import ModelFileError

__all__ = ["ModelFileError", "load_model", "model_info", "save_model"]
