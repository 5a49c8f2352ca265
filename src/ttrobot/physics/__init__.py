"""Pure-numpy ball flight: the ideal projectile, the lossless bounce, plane crossings (no PyBullet)."""

from ttrobot.physics.projectile import (
    PlaneCrossing,
    drag_state,
    ideal_plane_crossing,
    ideal_state,
)

__all__ = ["PlaneCrossing", "drag_state", "ideal_plane_crossing", "ideal_state"]
