"""Contact-ready planning: IK, OMPL planners, planning scene, time parameterisation (paper III-B)."""
