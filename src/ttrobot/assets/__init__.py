"""Arm, paddle and table descriptions (URDF)."""
