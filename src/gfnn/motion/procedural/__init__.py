"""Procedural quadruped (dog) motion generator: the embedded default dataset.

Thesis §4.2 (27-joint dog, 24 fps, gaits of fig. 4-1). See ``docs/procedural_dog.md``.

    >>> from gfnn.motion.procedural import generate
    >>> out = generate(minutes=1, seed=0)          # doctest: +SKIP
    >>> out.motion, out.labels.gait, out.config_hash  # doctest: +SKIP
"""

from __future__ import annotations

from gfnn.motion.procedural.gaits import GAITS, LABEL_NAMES, Gait
from gfnn.motion.procedural.generator import (GeneratedLabels, GeneratedMotion, GeneratorConfig,
                                              config_hash, config_json, generate)
from gfnn.motion.procedural.program import ProgramConfig
from gfnn.motion.procedural.skeleton_dog import (DOG_JOINTS, DOG_PARENTS, FEET, FOOT_JOINTS,
                                                 dog_skeleton)

__all__ = ["generate", "GeneratorConfig", "ProgramConfig", "GeneratedMotion", "GeneratedLabels",
           "config_hash", "config_json", "GAITS", "LABEL_NAMES", "Gait", "DOG_JOINTS",
           "DOG_PARENTS", "FEET", "FOOT_JOINTS", "dog_skeleton"]
