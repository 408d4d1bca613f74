"""Sword-fighting animation (thesis §5.6): takes, the procedural fighter, features and model.

:mod:`gfnn.sword.take` holds one take (character body and both swords, character frame);
:mod:`gfnn.sword.skeleton` the 25-joint fighter rig; :mod:`gfnn.sword.procedural` the
procedural stand-in for the thesis's two-actor motion capture (defence takes and attack
clips). Importing this package imports no torch.
"""
