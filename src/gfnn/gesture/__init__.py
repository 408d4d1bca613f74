"""Gesture recognition (thesis §5.4): tracked VR recordings, body frame, features, the
dilated-convolution recogniser, its training, streaming runtime and evaluation."""
