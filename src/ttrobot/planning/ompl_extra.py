"""OMPL's own TRRT, BiTRRT, PDST and EST, which the ompl 2.0.1 Python bindings leave out, through a small C shim.

The wheel's ``libompl.so`` has these four geometric planners compiled in but unbound. Rather than
rewrite them, ``csrc/ompl_extra.cpp`` (built by ``setup.py`` at install time, see ``csrc/README.md``)
gives a C entry point that sets up the same 6-D problem as :class:`ttrobot.planning.planner.JointPlanner`
and calls the wheel's compiled planner; this module loads it with ``ctypes`` after making the
already-loaded ``libompl.so``'s symbols global, so that the shim resolves against the very library
the bindings use (one OMPL, one seed generator). State validity and motion checks call back into
the numpy collision model.
"""

from __future__ import annotations

import ctypes
import functools
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

EXTRA_PLANNERS = ("TRRT", "BiTRRT", "PDST", "EST")
_DIM = 6
_MAX_WAYPOINTS = 100_000
_D = ctypes.POINTER(ctypes.c_double)
_STATE_CB = ctypes.CFUNCTYPE(ctypes.c_int, _D)
_MOTION_CB = ctypes.CFUNCTYPE(ctypes.c_double, _D, _D)


@dataclass(frozen=True)
class ExtraSolve:
    """What one solve of an extra planner gave."""

    n_waypoints: int
    """Waypoints of the exact solution; 0 without one."""
    path_rad: np.ndarray
    """(n_waypoints, 6), the planner's path before simplification."""
    solve_s: float
    """Wall time of OMPL's ``solve()``."""
    ompl_status: str


@functools.lru_cache(maxsize=1)
def _library() -> ctypes.CDLL | str:
    """The shim, loaded; or why it cannot be (a sentence)."""
    here = Path(__file__).parent
    found = sorted(here.glob("_ompl_extra*.so"))
    if not found:
        return ("the C shim csrc/ompl_extra.cpp was not built at install time: it needs OMPL 2.0.1's headers, "
                "which the ompl wheel does not ship; reinstall with OMPL_INCLUDE_DIR=<folder of OMPL 2.0.1's installed headers> "
                "pip install -e . (see csrc/README.md)")
    import ompl  # noqa: PLC0415
    from ompl import util as _ou  # noqa: F401, PLC0415 (loads libompl.so)

    libompl = Path(ompl.__file__).parent / "libompl.so"
    try:
        # promote the wheel's already-loaded libompl.so to the global scope, then load the shim against it
        ctypes.CDLL(str(libompl), mode=os.RTLD_NOLOAD | ctypes.RTLD_GLOBAL)
        lib = ctypes.CDLL(str(found[0]))
    except OSError as e:
        return f"the C shim {found[0].name} does not load against {libompl}: {e}"
    lib.ttr_ompl_version.restype = ctypes.c_char_p
    version = lib.ttr_ompl_version().decode()
    wheel = getattr(ompl, "__version__", version)
    if version != wheel:
        return f"the C shim was compiled against OMPL {version}'s headers, but ompl {wheel} is installed"
    lib.ttr_plan.restype = ctypes.c_int
    lib.ttr_plan.argtypes = [ctypes.c_char_p, ctypes.c_int, _D, _D, _D, _D, ctypes.c_double, ctypes.c_double,
                             _STATE_CB, _MOTION_CB, ctypes.c_int, _D, _D, ctypes.c_char_p, ctypes.c_int]
    return lib


def unavailable_reason() -> str | None:
    """None when the four planners can run; otherwise why not."""
    lib = _library()
    return lib if isinstance(lib, str) else None


def solve(
    name: str,
    lo: np.ndarray,
    hi: np.ndarray,
    q_start: np.ndarray,
    q_goal: np.ndarray,
    time_limit_s: float,
    range_rad: float,
    state_valid: Callable[[np.ndarray], bool],
    motion_valid_fraction: Callable[[np.ndarray, np.ndarray], float],
) -> ExtraSolve:
    """Run OMPL's planner ``name`` (one of :data:`EXTRA_PLANNERS`) on the box ``[lo, hi]`` from start to goal.

    ``motion_valid_fraction(q0, q1)`` is 1.0 for a valid straight motion, else the share of it known
    valid from q0 (PDST uses it). The caller seeds OMPL (``ompl.util.RNG.setSeed``) beforehand.
    Raises ``RuntimeError`` if the shim is unavailable (check :func:`unavailable_reason` first).
    """
    lib = _library()
    if isinstance(lib, str):
        raise RuntimeError(lib)
    if name not in EXTRA_PLANNERS:
        raise ValueError(f"{name!r} is not one of {EXTRA_PLANNERS}")

    def _state(q: ctypes.Array) -> int:  # type: ignore[type-arg]
        try:
            return int(bool(state_valid(np.ctypeslib.as_array(q, (_DIM,)).copy())))
        except Exception:  # noqa: BLE001 (an error inside a C callback cannot propagate: treat as invalid)
            return 0

    def _motion(a: ctypes.Array, b: ctypes.Array) -> float:  # type: ignore[type-arg]
        try:
            return float(motion_valid_fraction(np.ctypeslib.as_array(a, (_DIM,)).copy(),
                                               np.ctypeslib.as_array(b, (_DIM,)).copy()))
        except Exception:  # noqa: BLE001
            return 0.0

    scb, mcb = _STATE_CB(_state), _MOTION_CB(_motion)
    arr = [np.ascontiguousarray(x, dtype=float) for x in (lo, hi, q_start, q_goal)]
    out = np.zeros((1024, _DIM))
    solve_s = ctypes.c_double(0.0)
    status = ctypes.create_string_buffer(256)
    t0 = time.perf_counter()
    n = lib.ttr_plan(name.encode(), _DIM, *[a.ctypes.data_as(_D) for a in arr], float(time_limit_s), float(range_rad),
                     scb, mcb, len(out), out.ctypes.data_as(_D), ctypes.byref(solve_s), status, len(status))
    wall = time.perf_counter() - t0
    msg = status.value.decode(errors="replace")
    if n == -2:  # a longer path than the buffer: solve once more with room for it (rare)
        out = np.zeros((_MAX_WAYPOINTS, _DIM))
        n = lib.ttr_plan(name.encode(), _DIM, *[a.ctypes.data_as(_D) for a in arr], float(time_limit_s),
                         float(range_rad), scb, mcb, len(out), out.ctypes.data_as(_D), ctypes.byref(solve_s), status,
                         len(status))
        msg = status.value.decode(errors="replace")
    if n < 0:
        return ExtraSolve(0, np.zeros((0, _DIM)), wall, msg or f"shim error {n}")
    return ExtraSolve(n, out[:n].copy(), float(solve_s.value), msg)
