"""A trained VPL as flat arrays, one set per dtype, for fast inference."""

import numpy as np

__all__ = ["PackedVPL", "pack"]


class PackedVPL:
    """The trained VPL as flat arrays, in one dtype, for fast inference.

    Cells are padded to ``n_pca`` components (zero rows: their features are 0)
    and, in the ``llm_*`` arrays of the compiled inference, to the most LLM
    nodes of any cell (``llm_nodes[c]`` of them in use).
    """

    def __init__(self, refs, means, comps, centres, outputs, jacobians, sigmas, dtype):
        cast = lambda a: np.ascontiguousarray(a, dtype=dtype)  # noqa: E731
        self.refs = cast(refs)
        self.refs_sq = cast(np.einsum("ij,ij->i", refs, refs))
        self.means = cast(means)  # (n_cells, n_features)
        self.comps = cast(comps)  # (n_cells, n_pca, n_features)
        self.bias = cast(np.einsum("cqd,cd->cq", comps, means))  # comps @ mean per cell
        # cell_assignment="reconstruction": every cell's mean and components in one matrix
        self.stack = cast(np.concatenate([means, comps.reshape(-1, comps.shape[2])]))
        self.means_sq = cast(np.einsum("ij,ij->i", means, means))
        self.centres = [cast(c) for c in centres]
        self.outputs = [cast(o) for o in outputs]
        self.jacobians = [cast(j) for j in jacobians]
        self.sigmas = sigmas
        # the LLM experts as padded arrays for the compiled kernels (_kernels.vpl_channels)
        n_cells, q = len(centres), self.comps.shape[1]
        n_out = outputs[0].shape[1]
        L = max(len(c) for c in centres)
        self.llm_nodes = np.array([len(c) for c in centres], dtype=np.intp)
        self.llm_centres = np.zeros((n_cells, L, q), dtype=dtype)
        self.llm_outputs = np.zeros((n_cells, L, n_out), dtype=dtype)
        self.llm_jacobians = np.zeros((n_cells, L, n_out, q), dtype=dtype)
        for c, m in enumerate(self.llm_nodes):
            self.llm_centres[c, :m] = self.centres[c]
            self.llm_outputs[c, :m] = self.outputs[c]
            self.llm_jacobians[c, :m] = self.jacobians[c]
        self.llm_sigmas = cast(np.asarray(sigmas, dtype=np.float64))

    def llm(self):
        """The LLM arguments of the compiled kernels, in their order."""
        return (self.llm_centres, self.llm_outputs, self.llm_jacobians, self.llm_nodes,
                self.llm_sigmas)


def pack(refs, means, comps, centres, outputs, jacobians, sigmas):
    """The inference arrays in both dtypes: ``{float64: PackedVPL, float32: PackedVPL}``."""
    args = (refs, means, comps, centres, outputs, jacobians, sigmas)
    return {np.dtype(dt): PackedVPL(*args, dt) for dt in (np.float64, np.float32)}
