"""Torch models: GFNN, PFNN, MANN, MLP over one expert-blending layer (thesis ch. 2.6, 3)."""

from gfnn.nn.blend import Mixture, blend
from gfnn.nn.models import GFNN, MANN, MLP, PFNN, ExpertLinear, count_parameters

__all__ = ["GFNN", "MANN", "MLP", "PFNN", "ExpertLinear", "Mixture", "blend", "count_parameters"]
