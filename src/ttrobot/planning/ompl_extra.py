"""OMPL's own TRRT, BiTRRT, PDST and EST, which the ompl 2.0.1 Python bindings leave out, through a small C shim.

The wheel's ``libompl.so`` has these four geometric planners compiled in but unbound, and ships no
headers to compile against. Rather than rewrite them, ``csrc/ompl_extra.cpp`` gives a C entry point that
sets up the same 6-D problem as :class:`ttrobot.planning.planner.JointPlanner` and calls OMPL's compiled
planner. ``setup.py`` builds it at install time (see ``csrc/README.md``) one of two ways, and says which in
``_ompl_extra_build.json`` beside it:

* ``debian`` (the default): against Debian's OMPL 1.5.2 (``libompl-dev``, fetched with ``apt-get download``
  and unpacked, not installed), linked to Debian's ``libompl.so.16``, which is copied into ``_ompl152/``
  beside the shim with the libraries it needs. This module loads it ``RTLD_LOCAL | RTLD_DEEPBIND``: its
  OMPL 1.5.2 (classes, seed generator, log level) stays apart from the wheel's OMPL 2.0.1 that the
  bindings use, and the shim seeds and silences its own OMPL on every call. Loading checks that the
  shim's ``ompl::RNG::setSeed`` is 1.5.2's, not the wheel's (no symbol clash);
* ``wheel``: against OMPL 2.0.1's headers (``OMPL_INCLUDE_DIR``), unlinked; loaded after making the
  already-loaded wheel ``libompl.so``'s symbols global, so the planners that run are the wheel's own.

State validity and motion checks call back into the collision model through ``ctypes``.
"""

from __future__ import annotations

import ctypes
import functools
import json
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
    call_s: float = 0.0
    """Wall time of the whole C call: the space, planner and problem set up in C++, ``solve()``, the path copied out."""


_BUILD_NOTE = "_ompl_extra_build.json"
_SETSEED = "_ZN4ompl3RNG7setSeedEm"  # ompl::RNG::setSeed(std::uint_fast32_t): the symbol-clash probe


@dataclass(frozen=True)
class Shim:
    """The loaded shim and where its planners come from."""

    lib: ctypes.CDLL
    ompl_version: str
    """OMPL's version the shim was compiled against and runs (``1.5.2`` for Debian's)."""
    origin: str
    """Where that OMPL comes from, in words (for reports)."""
    library: Path
    """The OMPL library whose ``ompl::RNG::setSeed`` the shim calls (checked when loading)."""


def build_note(folder: Path | None = None) -> dict[str, str]:
    """What ``setup.py`` wrote about the shim's build (``mode``, ``ompl_version``, ``origin`` or ``reason``); {} if nothing."""
    path = (folder or Path(__file__).parent) / _BUILD_NOTE
    try:
        note = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return {str(k): str(v) for k, v in note.items()} if isinstance(note, dict) else {}


def _symbol_address(lib: ctypes.CDLL, name: str) -> int:
    return ctypes.cast(getattr(lib, name), ctypes.c_void_p).value or 0


def wheel_version() -> str:
    """The installed ompl wheel's version (its module has no ``__version__``)."""
    from importlib.metadata import PackageNotFoundError, version  # noqa: PLC0415

    try:
        return version("ompl")
    except PackageNotFoundError:
        return "?"


def _wheel_library() -> Path:
    import ompl  # noqa: PLC0415
    from ompl import util as _ou  # noqa: F401, PLC0415 (loads libompl.so)

    return Path(ompl.__file__).parent / "libompl.so"


@functools.lru_cache(maxsize=1)
def _library() -> Shim | str:
    """The shim installed beside this module, loaded; or why it cannot be (a sentence)."""
    return load(Path(__file__).parent)


def load(here: Path) -> Shim | str:
    """The shim built into the folder ``here`` (with its build record), loaded and checked; or why it cannot be."""
    found = sorted(here.glob("_ompl_extra*.so"))
    note = build_note(here)
    if not found:
        why = note.get("reason") or "no build record (was ttrobot installed with pip from its source?)"
        return f"the C shim csrc/ompl_extra.cpp was not built at install time: {why} (see csrc/README.md)"
    mode = note.get("mode", "")
    wheel_lib = _wheel_library()
    try:
        if mode == "debian":
            target = here / "_ompl152" / "libompl.so.16"
            # local, and deep-bound: the shim and Debian's libompl.so.16 resolve OMPL's symbols among themselves
            # first, even if something made the wheel's libompl.so global
            lib = ctypes.CDLL(str(found[0]), mode=os.RTLD_LOCAL | os.RTLD_DEEPBIND)
            intended = ctypes.CDLL(str(target), mode=os.RTLD_NOLOAD | os.RTLD_LOCAL)
        elif mode == "wheel":
            target = wheel_lib
            # promote the wheel's already-loaded libompl.so to the global scope, then load the shim against it
            intended = ctypes.CDLL(str(wheel_lib), mode=os.RTLD_NOLOAD | ctypes.RTLD_GLOBAL)
            lib = ctypes.CDLL(str(found[0]))
        else:
            return f"the C shim {found[0].name} has no build record {_BUILD_NOTE} saying how it was built; reinstall ttrobot"
    except OSError as e:
        return f"the C shim {found[0].name} does not load ({mode} build): {e}"
    lib.ttr_ompl_version.restype = ctypes.c_char_p
    lib.ttr_rng_setseed_address.restype = ctypes.c_void_p
    version = lib.ttr_ompl_version().decode()
    if mode == "wheel":
        wheel = wheel_version()
        if version != wheel:
            return f"the C shim was compiled against OMPL {version}'s headers, but ompl {wheel} is installed"
    # the symbol-clash check: the shim's ompl::RNG::setSeed must be the one of the library it was built for
    seen, meant = lib.ttr_rng_setseed_address() or 0, _symbol_address(intended, _SETSEED)
    if seen != meant:
        return (f"the C shim's OMPL symbols resolve to another library than {target} "
                f"(ompl::RNG::setSeed at {seen:#x}, expected {meant:#x}): refusing to run it")
    lib.ttr_plan.restype = ctypes.c_int
    lib.ttr_plan.argtypes = [ctypes.c_char_p, ctypes.c_int, _D, _D, _D, _D, ctypes.c_double, ctypes.c_double,
                             ctypes.c_uint, ctypes.c_int, _STATE_CB, _MOTION_CB, ctypes.c_int, _D, _D, ctypes.c_char_p,
                             ctypes.c_int]
    origin = note.get("origin", f"OMPL {version}")
    return Shim(lib, version, origin, target)


def unavailable_reason() -> str | None:
    """None when the four planners can run; otherwise why not."""
    lib = _library()
    return lib if isinstance(lib, str) else None


def shim() -> Shim:
    """The loaded shim (``RuntimeError`` with the reason if it is unavailable)."""
    lib = _library()
    if isinstance(lib, str):
        raise RuntimeError(lib)
    return lib


def ompl_version() -> str | None:
    """OMPL's version the four planners run from (None when unavailable)."""
    lib = _library()
    return None if isinstance(lib, str) else lib.ompl_version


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
    *,
    seed: int = 1,
    quiet: bool = True,
) -> ExtraSolve:
    """Run OMPL's planner ``name`` (one of :data:`EXTRA_PLANNERS`) on the box ``[lo, hi]`` from start to goal.

    ``motion_valid_fraction(q0, q1)`` is 1.0 for a valid straight motion, else the share of it known
    valid from q0 (PDST uses it). The shim seeds its OMPL's seed generator with ``seed`` (1 .. 2**31 - 1)
    before building the planner, so a solve depends only on its inputs and its seed, and sets that OMPL's
    log level (``quiet``: none; else warnings). Raises ``RuntimeError`` if the shim is unavailable (check
    :func:`unavailable_reason` first).
    """
    lib = shim().lib
    if not 0 < seed < 2**32:
        raise ValueError(f"seed {seed} is outside 1 .. 2**32 - 1 (OMPL ignores a seed of 0)")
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
                     int(seed), int(quiet), scb, mcb, len(out), out.ctypes.data_as(_D), ctypes.byref(solve_s), status, len(status))
    wall = time.perf_counter() - t0
    msg = status.value.decode(errors="replace")
    if n == -2:  # a longer path than the buffer: solve once more with room for it (rare)
        out = np.zeros((_MAX_WAYPOINTS, _DIM))
        n = lib.ttr_plan(name.encode(), _DIM, *[a.ctypes.data_as(_D) for a in arr], float(time_limit_s),
                         float(range_rad), int(seed), int(quiet), scb, mcb, len(out), out.ctypes.data_as(_D), ctypes.byref(solve_s), status,
                         len(status))
        msg = status.value.decode(errors="replace")
        wall = time.perf_counter() - t0
    if n < 0:
        return ExtraSolve(0, np.zeros((0, _DIM)), wall, msg or f"shim error {n}", wall)
    return ExtraSolve(n, out[:n].copy(), float(solve_s.value), msg, wall)
