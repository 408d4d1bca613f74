"""Quadruped locomotion controller (thesis ch. 4, lines 1960-2673).

Data flows one way: clips (procedural dog, real dog, BVH) -> :mod:`.features` (the
210/351 layout of §4.2) -> :mod:`.gamma` (grid coordinates, eq. 4.1-4.3) and
:mod:`.kde` (restructuring, eq. 4.4-4.5) -> :mod:`.dataset` -> :mod:`.train` (core
trainer, model file) -> :mod:`.controller` (autoregressive numpy runtime at 24 fps) ->
:mod:`.evaluate` (path following, Table 4-2 statistics, motion quality). See
``docs/locomotion.md``. Importing this package imports neither torch nor matplotlib.
"""

from gfnn.locomotion.features import (LocomotionSpec, extract_features, input_layout,
                                      output_layout)
from gfnn.locomotion.gamma import LocomotionGamma, grid_coordinates, locomotion_gamma, velocity_direction

__all__ = ["LocomotionSpec", "extract_features", "input_layout", "output_layout", "LocomotionGamma",
           "locomotion_gamma", "grid_coordinates", "velocity_direction"]
