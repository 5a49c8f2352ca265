"""Joint-space motion planning with the Open Motion Planning Library (OMPL 2.0.1's Python bindings).

The planners are OMPL's own (TRRT, BiTRRT, PDST and EST, which the bindings leave out, through the
C shim of :mod:`ttrobot.planning.ompl_extra`, Debian's OMPL 1.5.2 by default; the rest through the bindings); what is ours is the
problem: a 6-D real-vector space (J5/J6 within their limits, each continuous joint over one full turn centred on where it is now), the arm's
geometric collision model (``planning/collision.py``) as the state validity checker, and a motion
validator that checks a whole straight motion in one vectorised call with a guaranteed clearance
between its samples (so OMPL's own discrete checker, one Python call per sample, is not used).

Determinism: OMPL seeds every planner's sampler from one global seed generator; each plan
reseeds it (``ompl.util.RNG.setSeed``; the shim reseeds its own OMPL's the same way) and builds a fresh
planner, so a plan depends only on its inputs and its seed -- as long as it does not end on its wall-time limit.
``max_states`` gives a planner a deterministic end too: its solve stops once that many configurations are checked
(the agent's, ``[planning] max_states_checked``), the time limit then only a safety net. Fig. 5's planners
(``experiments/planners.py``) are measured by time on purpose and have no such cap.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from ttrobot.errors import ConfigError
from ttrobot.planning import ompl_extra
from ttrobot.planning.collision import ArmCollisionModel

# OMPL's geometric planners exposed by the 2.0.1 bindings (checked at import time below), and
# those the paper names that these bindings do not expose.
PAPER_PLANNERS = ("RRT", "RRTConnect", "PRM", "RRTstar", "TRRT", "BiTRRT", "PDST", "EST")
_CANDIDATES = ("RRT", "RRTConnect", "PRM", "PRMstar", "RRTstar", "KPIECE1", "BKPIECE1", "LBKPIECE1",
               "BITstar", "FMT", "BFMT", "AORRTC", "InformedRRTstar", "SORRTstar", "TRRT", "BiTRRT",
               "PDST", "EST", "SBL", "STRIDE", "LazyPRM", "LazyRRT", "SPARS", "SPARStwo", "ABITstar",
               "AITstar", "EITstar", "LBTRRT", "RRTXstatic", "ProjEST", "BiEST", "LazyPRMstar")
# Planners that keep improving their solution until their time runs out (they do not stop at
# the first solution unless told the objective is satisfied).
OPTIMIZING = frozenset({"PRM", "PRMstar", "RRTstar", "BITstar", "FMT", "BFMT", "AORRTC", "InformedRRTstar",
                        "SORRTstar", "ABITstar", "AITstar", "EITstar", "LBTRRT", "RRTXstatic", "LazyPRMstar"})


def _ompl() -> tuple[Any, Any, Any]:
    from ompl import base as ob  # noqa: PLC0415 (OMPL loads only where planning runs)
    from ompl import geometric as og  # noqa: PLC0415
    from ompl import util as ou  # noqa: PLC0415

    return ob, og, ou


def _has(og: Any, name: str) -> bool:
    """OMPL's geometric planner ``name`` can run here (bound, or through the C shim)."""
    if name in ompl_extra.EXTRA_PLANNERS and not hasattr(og, name):
        return ompl_extra.unavailable_reason() is None
    return hasattr(og, name)


def available_planners() -> tuple[str, ...]:
    """Names of the geometric planners that can run here (the bindings' and the shim's), in a fixed order."""
    _, og, _ = _ompl()
    return tuple(n for n in _CANDIDATES if _has(og, n))


def unavailable_paper_planners() -> dict[str, str]:
    """The paper's planners the installed bindings do not expose, each with the reason."""
    _, og, _ = _ompl()
    import ompl  # noqa: PLC0415
    from ompl import control as oc  # noqa: PLC0415

    version = getattr(ompl, "__version__", "2.0.1")
    out = {}
    for n in PAPER_PLANNERS:
        if _has(og, n):
            continue
        why = (f"ompl {version}'s Python bindings have no ompl.geometric.{n}: the C++ planner is compiled into "
               f"libompl.so (its solve() symbol is there) but has no nanobind binding")
        if n in ompl_extra.EXTRA_PLANNERS:
            why += f", and {ompl_extra.unavailable_reason()}"
        if hasattr(oc, n):
            why += (f"; ompl.control.{n} is exposed, but it is the kinodynamic planner (controls through a state "
                    "propagator), a different problem from the geometric joint-space plans compared here")
        out[n] = why
    return out


@dataclass(frozen=True)
class PlannerOutput:
    """What one call of :meth:`JointPlanner.plan` found."""

    status: str
    """``exact`` (a path to the goal), ``timeout`` (none within the time), ``failed`` (the planner gave up
    otherwise: see ``ompl_status``), ``invalid_start``, ``invalid_goal``."""
    path_rad: np.ndarray
    """Waypoints (M, 6) from start to goal after simplification; empty (0, 6) without a solution."""
    raw_waypoints: int
    """Waypoints of the planner's path before simplification."""
    raw_length_rad: float
    """Joint-space length of the planner's path before simplification."""
    setup_s: float
    """Wall time before the solve: start check, OMPL space, problem and planner set up."""
    solve_s: float
    """Wall time of OMPL's solve (the planner itself)."""
    simplify_s: float
    """Wall time of the path simplification."""
    first_solution_s: float | None
    """Wall time from the start of solve to the first solution: ``solve_s`` for planners that stop
    there (all of them with ``stop_at_first``), None for an optimising planner run to its time limit."""
    states_checked: int
    """Configurations the collision model checked (states and samples of motions)."""
    ompl_status: str = ""
    """OMPL's own word for how the solve ended (``Exact solution``, ``Timeout``, ...)."""

    @property
    def ok(self) -> bool:
        return self.status == "exact"

    @property
    def total_s(self) -> float:
        """The whole call: set-up, solve and simplification."""
        return self.setup_s + self.solve_s + self.simplify_s


def path_length(path: np.ndarray) -> float:
    """Euclidean joint-space length (rad) of a piecewise-linear path (M, 6)."""
    P = np.asarray(path, float)
    if len(P) == 2:  # one segment (the straight motion): numpy's norm in floats, its left-to-right sum bit for bit
        s = 0.0
        for d in (P[1] - P[0]).tolist():
            s += d * d
        return math.sqrt(s)
    return float(np.sum(np.linalg.norm(np.diff(P, axis=0), axis=1))) if len(P) > 1 else 0.0


class JointPlanner:
    """Plans collision-free joint-space paths with one of OMPL's geometric planners.

    Args:
        collision: the arm's collision model (the planning scene).
        lower, upper: joint limits (rad), shape (6,), ``+-inf`` for continuous joints.
        planner: the name of an ``ompl.geometric`` planner (see :func:`available_planners`).
        range_rad: the tree planners' step (OMPL's ``range``); 0 keeps OMPL's default.
        simplify: shortcut the path (greedy, see :meth:`shortcut`) before returning it.
        stop_at_first: tell optimising planners (RRT*, PRM, BIT*, ...) that any solution
            satisfies the objective, so that they return at their first solution; otherwise they
            keep improving it until ``time_limit_s`` runs out.
        quiet: silence OMPL's log (its warnings and errors) while planning.
        try_direct: first check the straight motion from start to goal, and answer with it when it is
            collision-free, without calling the planner (as MoveIt and VAMP pipelines do). With
            ``simplify`` this changes no answer: the greedy shortcut of any planner's path keeps
            exactly that straight motion whenever it is valid. Off for comparing planners (Fig. 5).
        params: the planner's own settings by OMPL's setter name without ``set`` (e.g. ``{"NumSamples": 50}`` calls
            ``setNumSamples(50)``); a name the planner has no setter for is a ConfigError.
        max_states: a solve ends once it has checked this many configurations (``states_checked``, counted work: the
            same inputs and seed end alike on any machine), or at its time limit, whichever comes first; 0: the time
            limit only. The shim's planners (:mod:`ompl_extra`) cannot be stopped from Python: past the cap their
            checks answer "invalid", so they find nothing more and run out their time limit (the same answer).
    """

    def __init__(
        self,
        collision: ArmCollisionModel,
        lower: np.ndarray,
        upper: np.ndarray,
        planner: str = "RRTConnect",
        range_rad: float = 0.0,
        simplify: bool = True,
        stop_at_first: bool = True,
        quiet: bool = False,
        try_direct: bool = False,
        params: dict[str, float] | None = None,
        max_states: int = 0,
    ) -> None:
        ob, og, ou = _ompl()
        if not _has(og, planner):
            raise ConfigError(
                f"planning.planner = {planner!r} is not an OMPL planner these bindings expose; "
                f"choose one of {', '.join(available_planners())}"
            )
        self.collision = collision
        self.lower = np.asarray(lower, float)
        self.upper = np.asarray(upper, float)
        self.planner_name = planner
        self.range_rad = float(range_rad)
        self.simplify = simplify
        self.stop_at_first = stop_at_first
        self.quiet = quiet
        self.try_direct = try_direct and simplify
        self.params = dict(params or {})
        if max_states < 0:
            raise ConfigError(f"max_states = {max_states} must be >= 0 (0: no cap)")
        self.max_states = int(max_states)
        bad = [k for k in self.params if not hasattr(getattr(og, planner, object), "set" + k)]
        if bad:
            raise ConfigError(f"planner {planner} has no setting {', '.join(bad)} (OMPL setters set<Name>)")
        self._ob, self._og, self._ou = ob, og, ou
        ou.setLogLevel(ou.LOG_WARN)
        self.states_checked = 0
        self._start: tuple[bytes, bool] = (b"", False)
        """The last start checked and its answer: a decision's plans all start at the encoders' one reading (the
        planning scene is static, so the answer is the check's)."""

    # ------------------------------------------------------------------ OMPL glue
    def _bounds(self, q_start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        cont = ~np.isfinite(self.lower)
        lo = np.where(cont, q_start - np.pi, self.lower)
        hi = np.where(cont, q_start + np.pi, self.upper)
        return lo, hi

    def _setup(self, lo: np.ndarray, hi: np.ndarray, known_valid: list[list[float]]) -> tuple[object, object]:
        ob = self._ob
        space = ob.RealVectorStateSpace(6)
        bounds = ob.RealVectorBounds(6)
        for i in range(6):
            bounds.setLow(i, float(lo[i]))
            bounds.setHigh(i, float(hi[i]))
        space.setBounds(bounds)
        si = ob.SpaceInformation(space)
        model = self.collision
        planner = self

        def state_valid(s: object) -> bool:
            q = [s[0], s[1], s[2], s[3], s[4], s[5]]  # type: ignore[index]
            if q in known_valid:  # OMPL checks the start and the goal again: they were checked already
                return True
            planner.states_checked += 1
            return bool(model.valid(np.array(q))[0])

        si.setStateValidityChecker(state_valid)
        si.setMotionValidator(_make_motion_validator(ob, si, model, self))
        si.setup()
        return space, si

    def _state(self, si: object, q: np.ndarray) -> object:
        s = si.allocState()  # type: ignore[attr-defined]
        for i in range(6):
            s[i] = float(q[i])
        return s

    # ------------------------------------------------------------------ planning
    def plan(self, q_start: np.ndarray, q_goal: np.ndarray, time_limit_s: float, seed: int, *, goal_checked: bool = False) -> PlannerOutput:
        """A collision-free path from ``q_start`` to ``q_goal`` within ``time_limit_s`` of wall time.

        ``q_goal``'s continuous joints must lie within half a turn of ``q_start``'s (the IK's
        nearest copy does). ``goal_checked``: the caller has checked ``q_goal`` with the same
        collision model already (the IK's filter does). Never raises for an infeasible problem:
        the status says what happened.
        """
        t_enter = time.perf_counter()
        ob, og = self._ob, self._og
        q0 = np.asarray(q_start, float)
        q1 = np.asarray(q_goal, float)
        self.states_checked = 0
        key = q0.tobytes()
        if key != self._start[0]:
            self._start = (key, bool(self.collision.valid(q0)[0]))
        if not self._start[1]:
            return PlannerOutput("invalid_start", np.zeros((0, 6)), 0, 0.0, time.perf_counter() - t_enter, 0.0, 0.0, None, 1)
        if not goal_checked and not self.collision.valid(q1)[0]:
            return PlannerOutput("invalid_goal", np.zeros((0, 6)), 0, 0.0, time.perf_counter() - t_enter, 0.0, 0.0, None, 2)
        if self.try_direct:
            n_states, free = self.collision.motion_check(q0, q1)  # motion_states + states_valid, in one compiled call
            self.states_checked += n_states
            if free:
                P = np.array([q0, q1])
                return PlannerOutput("exact", P, 2, path_length(P), time.perf_counter() - t_enter, 0.0, 0.0, 0.0,
                                     self.states_checked, "direct motion valid")
        empty = np.zeros((0, 6))
        lo, hi = self._bounds(q0)
        # the goal on the boundary of the turn is inside by the closed interval; guard rounding
        lo = np.minimum(lo, q1)
        hi = np.maximum(hi, q1)
        if self.planner_name in ompl_extra.EXTRA_PLANNERS and not hasattr(og, self.planner_name):
            return self._plan_extra(q0, q1, lo, hi, time_limit_s, seed, time.perf_counter() - t_enter)
        space, si = self._setup(lo, hi, [q0.tolist(), q1.tolist()])
        self._reseed(seed)
        pdef = ob.ProblemDefinition(si)
        start, goal = self._state(si, q0), self._state(si, q1)
        pdef.setStartAndGoalStates(start, goal)
        objective = ob.PathLengthOptimizationObjective(si)
        if self.stop_at_first:
            # 2.0.1's bindings cannot take the intermediate-solution callback (its std::function
            # has no type caster), so the time to the first solution is measured this way
            objective.setCostThreshold(ob.Cost(float("inf")))
        pdef.setOptimizationObjective(objective)
        planner = getattr(og, self.planner_name)(si)
        if self.range_rad > 0 and hasattr(planner, "setRange"):
            planner.setRange(self.range_rad)
        for k, v in self.params.items():
            getattr(planner, "set" + k)(v)
        planner.setProblemDefinition(pdef)
        planner.setup()
        t0 = time.perf_counter()
        setup_s = t0 - t_enter
        status = str(planner.solve(self._termination(time_limit_s)))
        solve_s = time.perf_counter() - t0
        exact = bool(pdef.hasExactSolution()) and "Exact" in status
        if not exact:
            kind = "timeout" if ("Timeout" in status or "Approximate" in status) else "failed"
            status += self._capped()
            return PlannerOutput(kind, empty, 0, 0.0, setup_s, solve_s, 0.0, None, self.states_checked, status)
        path = pdef.getSolutionPath()
        raw = int(path.getStateCount())
        first = solve_s if self.stop_at_first or self.planner_name not in OPTIMIZING else None
        t1 = time.perf_counter()
        P = _path_array(path)
        raw_len = path_length(P)
        if self.simplify:
            P = self.shortcut(P)
        simplify_s = time.perf_counter() - t1
        P[0], P[-1] = q0, q1  # exactly the requested ends (OMPL copies them bit for bit anyway)
        return PlannerOutput("exact", P, raw, raw_len, setup_s, solve_s, simplify_s, first, self.states_checked, status)

    def _termination(self, time_limit_s: float) -> Any:
        """The solve's end: its time limit, or, with ``max_states``, the count of configurations checked first."""
        ob = self._ob
        timed = ob.timedPlannerTerminationCondition(float(time_limit_s))
        if self.max_states <= 0:
            return timed
        cap = self.max_states
        return ob.plannerOrTerminationCondition(timed, ob.PlannerTerminationCondition(lambda: self.states_checked >= cap))

    def _capped(self) -> str:
        """A failed solve's note when it ended on ``max_states`` (the deterministic end), not on its time."""
        if 0 < self.max_states <= self.states_checked:
            return f" (the cap: {self.states_checked} configurations checked, max_states {self.max_states})"
        return ""

    def _reseed(self, seed: int) -> None:
        """Reseed OMPL's seed generator; it logs an error when seeds were drawn before, which is
        exactly what reseeding is for here."""
        ou = self._ou
        ou.setLogLevel(ou.LOG_NONE)
        ou.RNG.setSeed(int(seed) % (2**31 - 1) + 1)
        ou.setLogLevel(ou.LOG_NONE if self.quiet else ou.LOG_WARN)

    def _plan_extra(self, q0: np.ndarray, q1: np.ndarray, lo: np.ndarray, hi: np.ndarray, time_limit_s: float,
                    seed: int, setup_s: float) -> PlannerOutput:
        """The same problem solved by one of OMPL's planners behind the C shim (see :mod:`ompl_extra`)."""
        model = self.collision
        known = (q0.tolist(), q1.tolist())
        cap = self.max_states if self.max_states > 0 else None

        def state_valid(q: np.ndarray) -> bool:
            if q.tolist() in known:
                return True
            if cap is not None and self.states_checked >= cap:
                return False  # past the cap nothing is valid: the planner finds nothing more (see max_states)
            self.states_checked += 1
            return bool(model.valid(q)[0])

        def motion_fraction(a: np.ndarray, b: np.ndarray) -> float:
            if cap is not None and self.states_checked >= cap:
                return 0.0
            Q = model.motion_states(a, b)
            self.states_checked += len(Q)
            return model.valid_fraction(Q)

        # the shim seeds (and sets the log level of) the OMPL its planner runs in: Debian's 1.5.2 or the wheel's
        res = ompl_extra.solve(self.planner_name, lo, hi, q0, q1, time_limit_s, self.range_rad, state_valid, motion_fraction,
                               seed=int(seed) % (2**31 - 1) + 1, quiet=self.quiet)
        setup_s += max(0.0, res.call_s - res.solve_s)  # the C++ side's set-up, as the bindings' planners count theirs
        empty = np.zeros((0, 6))
        if res.n_waypoints == 0:
            st = res.ompl_status + self._capped()
            kind = "timeout" if ("Timeout" in st or "Approximate" in st) else "failed"
            return PlannerOutput(kind, empty, 0, 0.0, setup_s, res.solve_s, 0.0, None, self.states_checked, st)
        t1 = time.perf_counter()
        P = res.path_rad
        raw_len = path_length(P)
        if self.simplify:
            P = self.shortcut(P)
        simplify_s = time.perf_counter() - t1
        P[0], P[-1] = q0, q1
        return PlannerOutput("exact", P, res.n_waypoints, raw_len, setup_s, res.solve_s, simplify_s, res.solve_s,
                             self.states_checked, res.ompl_status)

    def shortcut(self, P: np.ndarray) -> np.ndarray:
        """Greedy shortcutting: from each kept waypoint, jump to the farthest one reachable in a straight line.

        Deterministic and cheap for the few waypoints a tree planner returns; the motion checks are
        the same conservative ones the planner used.
        """
        P = np.asarray(P, float)
        if len(P) <= 2:
            return P.copy()
        keep = [0]
        i = 0
        while i < len(P) - 1:
            j = len(P) - 1
            while j > i + 1:
                self.states_checked += len(self.collision.motion_states(P[i], P[j]))
                if self.collision.motion_valid(P[i], P[j]):
                    break
                j -= 1
            keep.append(j)
            i = j
        return P[keep].copy()


def _path_array(path: object) -> np.ndarray:
    n = path.getStateCount()  # type: ignore[attr-defined]
    return np.array([[path.getState(k)[i] for i in range(6)] for k in range(n)])  # type: ignore[attr-defined]


def _make_motion_validator(ob: object, si: object, model: ArmCollisionModel, owner: JointPlanner) -> object:
    """An OMPL MotionValidator that checks a straight motion with one call of the collision model."""

    class _BatchMotionValidator(ob.MotionValidator):  # type: ignore[misc,name-defined]
        def checkMotion(self, s1: object, s2: object, *last_valid: object) -> bool:  # noqa: N802 (OMPL's name)
            q0 = np.array([s1[0], s1[1], s1[2], s1[3], s1[4], s1[5]])  # type: ignore[index]
            q1 = np.array([s2[0], s2[1], s2[2], s2[3], s2[4], s2[5]])  # type: ignore[index]
            Q = model.motion_states(q0, q1)
            owner.states_checked += len(Q)
            # With a last-valid argument (KPIECE-type planners) the bindings pass a copy, so the
            # fraction cannot be reported back: it stays 0, which those planners treat as "no
            # progress" -- slower for them, never wrong.
            return model.states_valid(Q)

    return _BatchMotionValidator(si)

