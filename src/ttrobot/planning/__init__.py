"""Contact-ready planning: IK, OMPL planners, planning scene, time parameterisation (paper III-B).

The agent's entry point is :class:`ttrobot.planning.contact_ready.ContactReadyPlanner`; OMPL is
imported only when a plan is made.
"""

from ttrobot.planning.contact_ready import ContactReadyPlanner, PlanFailed, PlanResult, StepTimes, TooLate, Unreachable
from ttrobot.planning.kinematics import ArmKinematics, IKSolution, IKUnreachable, pre_strike_rotation
from ttrobot.planning.timing import Trajectory, time_parameterize

__all__ = [
    "ArmKinematics", "ContactReadyPlanner", "IKSolution", "IKUnreachable", "PlanFailed", "PlanResult", "StepTimes",
    "TooLate", "Trajectory", "Unreachable", "pre_strike_rotation", "time_parameterize",
]
