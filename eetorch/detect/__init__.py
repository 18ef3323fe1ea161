"""Detectors: what a pretrained model sees in each frame (MediaPipe Pose keypoints), cached per
sequence, and their 3-D placement in the sequence's world. Observations only: the terms that
score poses against them are in :mod:`eetorch.energy`."""
