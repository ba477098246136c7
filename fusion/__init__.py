"""Multimodal fusion, estimation only: the dataset format, calibration, the Bayes
filter with temporal priors, and their evaluation.  Imports no PyBullet, OMPL or
OpenCV, no simulator and no command line (docs/architecture.md)."""
