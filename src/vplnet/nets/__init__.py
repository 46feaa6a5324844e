"""The learning machine: AEV vector quantisation, Sanger PCA nets, LLM experts, VPL."""

from ._aev import AEVQuantizer
from ._llm import LocalLinearMap
from ._sanger import SangerPCA
from ._vpl import VPLClassifier

__all__ = ["AEVQuantizer", "LocalLinearMap", "SangerPCA", "VPLClassifier"]
