"""Multimodal fusion: dataset I/O, participant simulator, calibration, the Bayes
filter with temporal priors, and evaluation.  Imports no PyBullet."""
