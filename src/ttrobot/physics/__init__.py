"""Pure-numpy ball flight: the ideal projectile, the lossless bounce, the force law, the spinning bounce (no PyBullet)."""

from ttrobot.physics.bounce import nakashima_bounce
from ttrobot.physics.forces import BallAero
from ttrobot.physics.prior import (
    FEATURE_NAMES,
    PriorResult,
    finite_difference_velocity,
    physics_prior,
    prior_features,
)
from ttrobot.physics.projectile import (
    PlaneCrossing,
    drag_state,
    ideal_plane_crossing,
    ideal_state,
)

__all__ = [
    "BallAero",
    "FEATURE_NAMES",
    "PlaneCrossing",
    "PriorResult",
    "drag_state",
    "finite_difference_velocity",
    "ideal_plane_crossing",
    "ideal_state",
    "nakashima_bounce",
    "physics_prior",
    "prior_features",
]
