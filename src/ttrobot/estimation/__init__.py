"""Striking point estimation: the physics prior plus a learned residual (paper III-A)."""
