"""Striking point estimation: the physics prior plus a learned residual (paper III-A).

``StrikePointEstimator.load("models/residual", cfg).estimate(samples)`` turns the first two camera
samples into the striking point p_s on the plane x = a and, our addition to the paper, the time
t_s the ball gets there; bad input gives a typed ``NoStrike``. Inference is numpy only; PyTorch is
imported only by ``estimation.train`` (training) and scikit-learn only by Table I.
"""

from ttrobot.estimation.estimator import DEFAULT_MODEL_DIR, REASONS, Estimate, NoStrike, StrikePointEstimator

__all__ = ["DEFAULT_MODEL_DIR", "REASONS", "Estimate", "NoStrike", "StrikePointEstimator"]
