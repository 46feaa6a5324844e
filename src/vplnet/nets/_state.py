"""The saved state of a fitted net: numpy arrays plus JSON values, without pickle.

Every net that a model file holds has the pair

* ``net._get_state() -> (arrays, values)``: ``arrays`` a dict of numpy arrays (plain
  numbers, bools or str), ``values`` a dict of JSON-compatible values whose ``"params"``
  entry is the net's ``get_params(deep=False)`` as JSON (:func:`json_params`);
* ``cls._from_state(arrays, values) -> net``: the fitted net again, enough for its
  inference (what it learned from the training data alone, such as ``labels_``, is not
  kept), with bit-identical results.

A net that holds others composes their states (:class:`~vplnet.nets.VPLClassifier` keeps
its quantiser's, its PCA nets' and its LLM experts' values, and its own packed arrays).
:mod:`vplnet.io` keeps the container: the archive, the bounds and the validation of every
array before it is read.  ``_from_state`` raises :class:`StateError` for a value whose
message names the field, and ``ValueError``, ``KeyError``, ``TypeError`` or
``AttributeError`` for a state that is otherwise inconsistent.
"""

import numpy as np

__all__ = ["StateError", "json_params", "json_value", "memory_order", "params_from_json"]


class StateError(ValueError):
    """A state that cannot be saved or restored; the message names the field and the value."""


def json_value(v):
    """``v`` as JSON (tuples as lists), or raise TypeError."""
    if v is None or isinstance(v, (bool, str)):
        return v
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v)
    if isinstance(v, (list, tuple)):
        return [json_value(x) for x in v]
    raise TypeError(type(v).__name__)


def json_params(est):
    """``(params, not_stored)``: ``est.get_params(deep=False)`` as JSON, sorted by name;
    a value that is not JSON (an estimator, a RandomState) becomes None and its name is
    listed in ``not_stored``."""
    out, skipped = {}, []
    for k, v in sorted(est.get_params(deep=False).items()):
        try:
            out[k] = json_value(v)
        except TypeError:
            out[k], skipped = None, skipped + [k]
    return out, skipped


def params_from_json(params):
    """Constructor keywords from :func:`json_params`' JSON (lists back to tuples)."""
    return {k: tuple(v) if isinstance(v, list) else v for k, v in params.items()}


def memory_order(a):
    """The memory order of ``a`` (``"F"`` or ``"C"``): a product's rounding depends on it."""
    return "F" if a.flags.f_contiguous and not a.flags.c_contiguous else "C"
