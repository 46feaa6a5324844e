"""Every descriptor a model file may name, by class name (nothing else is ever built), and
the descriptor that :meth:`~vplnet.features.WindowDescriptor.to_dict` wrote."""

from sklearn.utils._param_validation import InvalidParameterError

from ._base import Raw, WindowDescriptor, check_window_shape
from ._hog import HOG

__all__ = ["DESCRIPTORS", "descriptor_from_dict"]

DESCRIPTORS = {"HOG": HOG, "Raw": Raw}


def descriptor_from_dict(d, *, _depth=0):
    """The descriptor that :meth:`WindowDescriptor.to_dict` wrote (unfitted).

    Parameters
    ----------
    d : mapping
        ``{"name": <class name>, "params": {...}}``.

    Returns
    -------
    descriptor : WindowDescriptor

    Raises
    ------
    ValueError
        ``d`` is not such a mapping, names no known descriptor, or has bad parameters; the
        message names the field.
    """
    if _depth > 8:
        raise ValueError("descriptor: nested more than 8 levels deep")
    if not isinstance(d, dict) or set(d) != {"name", "params"}:
        raise ValueError(f"descriptor {d!r} should be a mapping with the keys 'name' and "
                         "'params'.")
    known = DESCRIPTORS
    name, params = d["name"], d["params"]
    if name not in known:
        raise ValueError(f"descriptor name {name!r} is not known; expected one of "
                         f"{sorted(known)}.")
    if not isinstance(params, dict):
        raise ValueError(f"descriptor {name} params {params!r} should be a mapping.")
    cls = known[name]
    allowed = set(cls._get_param_names())
    unknown = sorted(set(params) - allowed)
    if unknown:
        raise ValueError(f"descriptor {name}: unknown parameter(s) {unknown}; expected some "
                         f"of {sorted(allowed)}.")
    kwargs = {k: _from_json(v, _depth) for k, v in params.items()}
    est = cls(**kwargs)
    try:
        est._validate_params()
        if hasattr(est, "window_shape"):
            check_window_shape(est.window_shape)
    except (InvalidParameterError, ValueError, TypeError) as e:
        raise ValueError(f"descriptor {name}: {e}") from None
    return est


def _from_json(v, depth):
    if isinstance(v, dict):
        return descriptor_from_dict(v, _depth=depth + 1)
    if isinstance(v, list):
        items = [_from_json(x, depth) for x in v]
        return items if any(isinstance(x, WindowDescriptor) for x in items) else tuple(items)
    return v
