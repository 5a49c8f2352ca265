"""The agent's collaborators as Protocols: what :class:`ttrobot.agent.Agent` needs of each, and nothing more.

The agent is built from four parts (the paper's three modules and the arm's model of itself); any object with
these methods will do, which is how the tests and the baselines plug in their own. The concrete classes:

* :class:`StrikePointEstimator` -- :class:`ttrobot.estimation.estimator.StrikePointEstimator` (the paper's two
  samples) and :class:`ttrobot.estimation.tracking.TrackingEstimator` (every sample);
* :class:`ContactReady` -- :class:`ttrobot.planning.contact_ready.ContactReadyPlanner`;
* :class:`StrikePlanner` -- :class:`ttrobot.strike.planner.StrikeVelocityPlanner` (the paper's) and
  :class:`ttrobot.strike.aim.AimPlanner` (which also chooses the paddle's orientation);
* :data:`InverseDynamics` -- ``ArmHandle.inverse_dynamics`` (the robot's rigid-body model).

Every "no" comes back as a value, never an exception: the estimator's and the strike planner's as
:class:`ttrobot.errors.Refusal`, the contact-ready planner's as one of its typed failures, each of which gives
the same ``Refusal`` through its ``refusal`` property (what the agent records when it says no).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from ttrobot.control.tracking import InverseDynamics
from ttrobot.errors import Refusal
from ttrobot.planning.hands import Hand

if TYPE_CHECKING:
    from ttrobot.estimation.estimator import Estimate
    from ttrobot.planning.collision import ArmCollisionModel
    from ttrobot.planning.contact_ready import ContactReadyOutcome
    from ttrobot.planning.kinematics import IKSolution, IKUnreachable
    from ttrobot.strike.aim import Aim

__all__ = ["ContactReady", "InverseDynamics", "OrientationAimer", "StrikePlanner", "StrikePointEstimator"]


@runtime_checkable
class StrikePointEstimator(Protocol):
    """Camera samples ``(t_s, p_m)`` in, the striking point p_s and time t_s out (or a refusal)."""

    def estimate(self, samples: Sequence[Any]) -> Estimate | Refusal:
        """The estimate from the samples delivered so far; never raises on bad samples."""
        ...


@runtime_checkable
class ContactReady(Protocol):
    """IK, planning and timing from the joints now to the pre-strike pose at p_s (paper III-B)."""

    v_max: np.ndarray
    """Per-joint velocity limit the trajectories are timed with (rad/s), shape (6,)."""
    a_max: np.ndarray
    """Per-joint acceleration limit (rad/s^2), shape (6,)."""
    collision: ArmCollisionModel
    """The planning scene (``valid(Q) -> bool mask``), used to check a corrected trajectory."""
    rotations: dict[Hand, np.ndarray]
    """Each hand's pre-strike rotation (world<-paddle), which an aimed orientation turns."""

    def ik_hand(self, p_s: np.ndarray, q_ref: np.ndarray, *,
                below_y_m: float | None = None) -> tuple[IKSolution | IKUnreachable, Hand]:
        """Stage A's hand for p_s (the first with a collision-free IK branch) and that branch, or the first's refusal
        (``below_y_m``: another split of the hands than stage A's)."""
        ...

    def ik(self, p_s: np.ndarray, q_ref: np.ndarray, *, hand: Hand = Hand.FOREHAND,
           rotation: np.ndarray | None = None) -> IKSolution | IKUnreachable:
        """The collision-free pre-strike configuration nearest ``q_ref`` for the paddle at ``p_s`` (``rotation``: this
        ball's pre-strike orientation, world<-paddle; default ``hand``'s)."""
        ...

    def plan(self, q_now: np.ndarray, p_s: np.ndarray, t_budget_s: float,
             rng: np.random.Generator | None = None, *, hand: Hand | None = None,
             rotation: np.ndarray | None = None) -> ContactReadyOutcome:
        """A timed trajectory to the pre-strike pose at ``p_s`` within ``t_budget_s``, or why not (``hand`` None:
        the planner chooses; ``rotation``: this ball's pre-strike orientation, belonging to ``hand``)."""
        ...

    def plan_to_configuration(self, q_now: np.ndarray, q_goal: np.ndarray, t_budget_s: float = float("inf"),
                              rng: np.random.Generator | None = None) -> ContactReadyOutcome:
        """A timed trajectory to the configuration ``q_goal`` (back to the ready pose), or why not."""
        ...


@runtime_checkable
class StrikePlanner(Protocol):
    """The striking velocity planner (paper III-C): the wrist velocities that send the ball to a target."""

    def try_plan(self, v0_m_s: np.ndarray, p_s_m: np.ndarray, p_L_m: np.ndarray,
                 hand: Hand = Hand.FOREHAND) -> np.ndarray | Refusal:
        """J4-J6 velocities (rad/s, shape (3,)) for the ball's ``v0`` and ``p_s`` and the target ``p_L`` struck from
        ``hand``'s pre-strike pose; never raises."""
        ...


@runtime_checkable
class OrientationAimer(StrikePlanner, Protocol):
    """A strike planner that also chooses the paddle's orientation (:class:`ttrobot.strike.aim.AimPlanner`): the
    agent searches its actions at stage A and holds the chosen orientation's offset through stage C."""

    aims_orientation: bool
    """True: the agent chooses the pre-strike orientation with this planner."""

    def aims(self, v0_m_s: Any, p_s_m: Any, p_L_m: Any, k: int = 4, hand: Hand = Hand.FOREHAND, *,
             v_s_m_s: Any = None, w_s_rad_s: Any = None, p0_m: Any = None) -> Iterator[Aim] | Refusal:
        """Up to ``k`` actions for the target, best first (each an orientation offset and omega), or a refusal."""
        ...

    def try_plan(self, v0_m_s: Any, p_s_m: Any, p_L_m: Any, offset: tuple[float, float] | None = None,  # type: ignore[override]
                 hand: Hand = Hand.FOREHAND, *, v_s_m_s: Any = None, w_s_rad_s: Any = None,
                 p0_m: Any = None) -> np.ndarray | Refusal:
        """omega4..6 (3,) with the orientation ``offset`` held (the best action's without one); never raises."""
        ...

    def try_aim(self, v0_m_s: Any, p_s_m: Any, p_L_m: Any, offset: tuple[float, float] | None = None,
                hand: Hand = Hand.FOREHAND, *, v_s_m_s: Any = None, w_s_rad_s: Any = None,
                p0_m: Any = None) -> Aim | Refusal:
        """:meth:`try_plan`'s action whole, with the landing its model predicts; never raises."""
        ...
