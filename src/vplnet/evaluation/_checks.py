"""Argument checks shared by the evaluation modules: target tables and counts."""

from __future__ import annotations

import numbers

import numpy as np

from vplnet.nets._tasks import parse_targets

__all__ = ["check_int", "target_table"]


def target_table(Y, name="Y"):
    """A target table (see :func:`vplnet.parse_targets`) as an (n_samples, 3) object array.

    Parameters
    ----------
    Y : table
        Gesture, object and stability per window, as :func:`vplnet.parse_targets` accepts
        it (a DataFrame, a mapping of columns, or an array of up to three columns).
    name : str, default="Y"
        How the table is named in error messages.

    Returns
    -------
    ndarray of shape (n_samples, 3), dtype object
        Columns gesture, object, stability; ``""`` where a task does not apply.

    Raises
    ------
    ValueError
        An invalid table (see :func:`vplnet.parse_targets`).
    """
    return np.column_stack(parse_targets(Y, name=name)).astype(object)


def check_int(name, value, low):
    """`value` as an int, or ``ValueError`` naming `name` when it is not an int >= `low`."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < low:
        raise ValueError(f"{name}={value!r} should be an int >= {low}.")
    return int(value)
