"""Striking velocity planner (random forest) and its baselines (paper III-C)."""
