"""Data plumbing shared by every application: feature layouts (named column blocks)."""

from gfnn.data.layout import Block, FeatureLayout

__all__ = ["Block", "FeatureLayout"]
