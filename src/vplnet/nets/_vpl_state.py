"""The saved state of a fitted VPL: its packed arrays and its nets' values (see ``_state``).

A VPL keeps its nets packed for inference (:class:`~vplnet.nets._packed.PackedVPL`): the
reference vectors, every cell's mean and zero-padded components, and the products derived
from them (``vq/centres_sq``, ``pca/bias``, stored so that inference is bit-identical
whatever the summation order of ``einsum`` on the machine that loads them).  Its state holds
those arrays once, the LLM experts' arrays concatenated over the cells, and the JSON values
of its quantiser, PCA nets and LLM experts (their parameters, epochs, tie seeds); a
restored VPL gives each restored net its part of the arrays.  The nested nets are so
restored in a reduced form, enough for their inference: ``quantizer_`` has no ``labels_``;
each of ``llm_nets_`` has ``quantizer_ = None``; a PCA net's ``n_samples_seen_`` is its
cell's size (``cell_sizes_``).

The arrays (``n_cells``, ``d`` the descriptor's features, ``q_max`` the padded components,
``C`` the channels, ``L`` the LLM nodes of all cells)::

    cell_sizes (n_cells,) int64            pca/n_components (n_cells,) int64
    vq/centres (n_cells, d)                pca/explained_variance (n_cells, q_max)
    vq/centres_sq (n_cells,)               llm/n_nodes (n_cells,) int64
    vq/win_frequencies (n_cells,)          llm/centres (L, q_max)
    pca/means (n_cells, d)                 llm/outputs (L, C)
    pca/components (n_cells, q_max, d)     llm/jacobians (L, C, q_max)
    pca/bias (n_cells, q_max)              llm/sigmas (n_cells,)
    classes (C,) (VPLClassifier only: numbers, bools or str)
"""

import numpy as np

from vplnet.features import WindowDescriptor, descriptor_from_dict

from ._aev import AEVQuantizer
from ._llm import LocalLinearMap
from ._packed import PackedVPL
from ._sanger import SangerPCA
from ._state import StateError, json_params, params_from_json

__all__ = ["VPLState"]

# values of the nested nets that the VPL's state keeps elsewhere: a PCA net's samples are
# its cell's size (cell_sizes), and the LLM experts are multi-output
_PCA_ELSEWHERE = ("n_samples_seen",)
_LLM_ELSEWHERE = ("single_output",)


def _without(values, keys):
    return {k: v for k, v in values.items() if k not in keys}


def _str_list(a):
    return [str(v) for v in a]


def _descriptor_dict(d, what):
    """The JSON of a descriptor (None for none): only the descriptors of
    :mod:`vplnet.features`, whose state is their parameters, can be kept."""
    if d is None:
        return None
    if not isinstance(d, WindowDescriptor):
        raise StateError(
            f"the model's {what} {d!r} cannot be stored in a model file: only the "
            "descriptors of vplnet.features (e.g. HOG(), Raw()), whose state is "
            "their JSON parameters, can; refit with one of them.")
    try:
        return d.to_dict()
    except TypeError as e:
        raise StateError(f"the model's {what} cannot be stored: {e}.") from None


def _descriptor(d, field):
    try:
        return descriptor_from_dict(d)
    except ValueError as e:
        raise StateError(f"field {field!r}: {e}") from None


class VPLState:
    """The ``_get_state`` / ``_from_state`` pair of ``_BaseVPL`` (see :mod:`._state`).

    The values are the model file's fields of the estimator, in the file's order:
    ``params``, ``params_not_stored``, ``n_features_in``, ``feature_names_in``,
    ``descriptor`` (the fitted one), ``n_descriptor_features``, ``n_cells``, ``q_max``,
    ``classes``, ``channels``, ``n_channels``, ``n_training_windows`` and ``state`` (the
    fitted values: fit dtype, tie seed, the soft cells' temperature, the cells' total
    variances, and the nested nets').
    A subclass gives its outputs' part (``_output_state`` / ``_restore_outputs``).
    """

    def _output_state(self):
        """``(arrays, fields, state)`` of the output channels: arrays, the ``classes`` and
        ``channels`` fields, and values of ``state``."""
        raise NotImplementedError

    def _restore_outputs(self, arrays, values, state):
        """Set the output channels' attributes from :meth:`_output_state`'s parts."""
        raise NotImplementedError

    def _get_state(self):
        """``(arrays, values)`` of the fitted VPL.

        Raises
        ------
        StateError
            A part that cannot be kept without pickle (classes of other objects than str,
            a descriptor outside :mod:`vplnet.features`); the message names it.
        """
        pk = self._packed[np.dtype(np.float64)]
        n_cells, n_features = pk.means.shape
        q_max = pk.comps.shape[1]
        vq_arrays, vq_values = self.quantizer_._get_state()
        pcas = [None if p is None else p._get_state() for p in self.pca_nets_]
        llms = [m._get_state() for m in self.llm_nets_]
        ev = np.zeros((n_cells, q_max))
        for c, s in enumerate(pcas):
            if s is not None:
                ev[c, :len(s[0]["components"])] = s[0]["explained_variance"]
        arrays = {
            "cell_sizes": np.asarray(self.cell_sizes_, dtype=np.int64),
            "vq/centres": pk.refs,
            "vq/centres_sq": pk.refs_sq,
            "vq/win_frequencies": vq_arrays["win_frequencies"],
            "pca/means": pk.means,
            "pca/components": pk.comps,
            "pca/bias": pk.bias,
            "pca/n_components": np.array([0 if s is None else len(s[0]["components"])
                                          for s in pcas], dtype=np.int64),
            "pca/explained_variance": ev,
            "llm/n_nodes": np.array([len(a["centers"]) for a, _ in llms], dtype=np.int64),
            "llm/centres": np.concatenate([a["centers"] for a, _ in llms]).astype(
                np.float64, copy=False),
            "llm/outputs": np.concatenate([a["outputs"] for a, _ in llms]).astype(
                np.float64, copy=False),
            "llm/jacobians": np.concatenate([a["jacobians"] for a, _ in llms]).astype(
                np.float64, copy=False),
            "llm/sigmas": np.array([a["sigma"] for a, _ in llms], dtype=np.float64),
        }
        state = {
            "fit_dtype": self.reference_vectors_.dtype.name,
            "tie_seed": int(self._tie_seed),
            "cell_tau": float(getattr(self, "_cell_tau", 0.0)),  # cell_assignment="soft"
            "quantizer": vq_values,
            "pca": [None if s is None else _without(s[1], _PCA_ELSEWHERE) for s in pcas],
            "llm": [_without(v, _LLM_ELSEWHERE) for _, v in llms],
        }
        if hasattr(self, "cell_variances_"):  # the cells' total variances (novelty_score);
            # a model read from an older file has none, and writes the file it was read from
            state["cell_variances"] = [float(v) for v in self.cell_variances_]
        out_arrays, fields, out_state = self._output_state()
        arrays.update(out_arrays)
        state.update(out_state)
        params, not_stored = json_params(self)
        params["descriptor"] = _descriptor_dict(self.descriptor, "descriptor")
        fitted_descriptor = _descriptor_dict(getattr(self, "descriptor_", None), "descriptor_")
        values = {
            "params": params,
            "params_not_stored": [k for k in not_stored if k != "descriptor"],
            "n_features_in": int(self.n_features_in_),
            "feature_names_in": (_str_list(self.feature_names_in_)
                                 if hasattr(self, "feature_names_in_") else None),
            "descriptor": fitted_descriptor,
            "n_descriptor_features": int(n_features),
            "n_cells": int(n_cells),
            "q_max": int(q_max),
            **fields,
            "n_channels": len(fields["channels"]["names"]),
            "n_training_windows": int(np.sum(self.cell_sizes_)),
            "state": state,
        }
        return arrays, values

    @classmethod
    def _from_state(cls, arrays, values):
        """The fitted VPL of a :meth:`_get_state` state (or of an older one: without a
        descriptor, cell temperature, cells' variances, PCA solver or component order).

        ``arrays`` must have the names, kinds and shapes of the module notes, and
        ``values`` ``n_cells``, ``n_features_in`` and ``q_max`` as integers (the model
        file's reader checks them before it reads any array).

        Raises
        ------
        StateError
            A field that is not what it should be; the message names it.
        ValueError, KeyError, TypeError, AttributeError
            An otherwise inconsistent state.
        """
        state = values.get("state")
        if not isinstance(state, dict):
            raise StateError(f"field 'state' is {state!r}; expected a JSON object with the "
                             "fitted state.")
        params = values.get("params")
        if not isinstance(params, dict):
            raise StateError(f"field 'params' is {params!r}; expected a JSON object.")
        params = dict(params)
        if params.get("descriptor") is not None:
            params["descriptor"] = _descriptor(params["descriptor"], "params.descriptor")
        model = cls(**params_from_json(params))
        model._validate_params()
        fit_dtype = np.dtype(state["fit_dtype"])
        n_cells, n_in, q_max = values["n_cells"], values["n_features_in"], values["q_max"]
        model.descriptor_ = None
        d = n_in
        if values.get("descriptor") is not None:
            model.descriptor_ = _descriptor(values["descriptor"], "descriptor")
            try:
                model.descriptor_.fitted_for(n_in)
            except ValueError as e:
                raise StateError(f"field 'descriptor' does not fit n_features_in={n_in}: "
                                 f"{e}") from None
            d = model.descriptor_.n_features_out_
        if d != values.get("n_descriptor_features", n_in):
            raise ValueError(f"the descriptor makes {d} features but n_descriptor_features="
                             f"{values.get('n_descriptor_features')!r}")
        if q_max != min(model.n_pca, d):
            raise ValueError(f"q_max={q_max} but min(n_pca, n_features) = "
                             f"{min(model.n_pca, d)}")
        names = values["channels"]["names"]
        if len(names) != values["n_channels"]:
            raise ValueError(f"{len(names)} channel names for n_channels="
                             f"{values['n_channels']}")
        model.n_features_in_ = n_in
        if values.get("feature_names_in") is not None:
            model.feature_names_in_ = np.array(values["feature_names_in"], dtype=object)
        model._restore_outputs(arrays, values, state)

        refs = arrays["vq/centres"]
        sizes = arrays["cell_sizes"].astype(np.intp)
        vq = AEVQuantizer._from_state(
            {"cluster_centers": refs, "win_frequencies": arrays["vq/win_frequencies"]},
            state["quantizer"])
        if len(state["pca"]) != n_cells or len(state["llm"]) != n_cells:
            raise ValueError(f"state has {len(state['pca'])} PCA and {len(state['llm'])} "
                             f"LLM nets for n_cells={n_cells}")
        means, comps = arrays["pca/means"], arrays["pca/components"]
        bounds = np.concatenate([[0], np.cumsum(arrays["llm/n_nodes"])])
        pca_nets, llm_nets = [], []
        for c in range(n_cells):
            q = int(arrays["pca/n_components"][c])
            ps = state["pca"][c]
            if (ps is None) != (q == 0):
                raise ValueError(f"cell {c}: PCA net state {ps!r} for {q} components")
            if ps is None:
                pca_nets.append(None)
            else:
                if isinstance(ps, dict):  # (else the net's own error names what is wrong)
                    ps = {**ps, "n_samples_seen": int(sizes[c])}
                try:
                    pca_nets.append(SangerPCA._from_state(
                        {"components": comps[c, :q], "mean": means[c],
                         "explained_variance": arrays["pca/explained_variance"][c, :q]}, ps))
                except ValueError as e:
                    raise ValueError(f"cell {c}: {e}") from None
            rows = slice(int(bounds[c]), int(bounds[c + 1]))
            llm_nets.append(LocalLinearMap._from_state(
                {"centers": arrays["llm/centres"][rows], "outputs": arrays["llm/outputs"][rows],
                 "jacobians": arrays["llm/jacobians"][rows], "sigma": arrays["llm/sigmas"][c]},
                state["llm"][c]))

        model.quantizer_ = vq
        model.pca_nets_ = pca_nets
        model.llm_nets_ = llm_nets
        model.reference_vectors_ = refs.astype(fit_dtype)
        model.n_cells_ = n_cells
        model.cell_sizes_ = sizes
        args = (refs, means, comps, [m.centers_ for m in llm_nets],
                [m.outputs_ for m in llm_nets], [m.jacobians_ for m in llm_nets],
                [m.sigma_ for m in llm_nets])
        model._packed = {}
        for dt in (np.float64, np.float32):
            pk = PackedVPL(*args, dt)
            # the stored derived arrays: inference is bit-identical whatever the summation
            # order of einsum on this machine
            pk.refs_sq = np.ascontiguousarray(arrays["vq/centres_sq"], dtype=dt)
            pk.bias = np.ascontiguousarray(arrays["pca/bias"], dtype=dt)
            model._packed[np.dtype(dt)] = pk
        model._tie_seed = int(state["tie_seed"])
        variances = state.get("cell_variances")
        if variances is not None:  # (older files have none: novelty_score then refuses)
            try:
                v = np.asarray(variances, dtype=np.float64) if isinstance(variances,
                                                                          list) else None
            except (TypeError, ValueError):
                v = None
            if (v is None or v.shape != (n_cells,) or not np.isfinite(v).all()
                    or (v < 0).any()):
                raise StateError(f"field 'state.cell_variances' is {variances!r}; expected "
                                 f"{n_cells} finite numbers >= 0 (one per cell).")
            model.cell_variances_ = v
        model._cell_tau = float(state.get("cell_tau", 0.0))
        if model.cell_assignment == "soft" and not model._cell_tau > 0:
            raise ValueError(f"cell_tau={state.get('cell_tau')!r}; cell_assignment='soft' "
                             "needs the positive scale learned in fit")
        return model
