"""The C shim of TRRT, BiTRRT, PDST and EST: which OMPL it runs, no symbol clash with the wheel's, its refusals."""

from __future__ import annotations

import ctypes
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ttrobot.config import Config
from ttrobot.planning import ompl_extra
from ttrobot.planning.collision import ArmCollisionModel
from ttrobot.planning.planner import JointPlanner

_WHY = ompl_extra.unavailable_reason()
needs_shim = pytest.mark.skipif(_WHY is not None, reason=str(_WHY))
needs_debian = pytest.mark.skipif(_WHY is not None or ompl_extra.build_note().get("mode") != "debian",
                                  reason=str(_WHY or "the shim was built against OMPL_INCLUDE_DIR's OMPL, not Debian's"))

# as in test_planner.py: the straight motion sweeps the paddle through the table's end, so the planner goes round
_Q_START = np.array([0.0, 0.554, 1.677, 0.0, -0.661, 0.0])
_Q_GOAL = np.array([1.5, 1.55, 1.4, 0.0, -0.98, 0.0])
# an easy problem (ready pose to a strike-window goal), as test_other_planners_find_valid_paths
_Q_EASY = np.array([-0.631, 1.074, 1.22, 0.0, -0.722, -0.631])


@pytest.fixture(scope="module")
def model(cfg: Config) -> ArmCollisionModel:
    return ArmCollisionModel(cfg, cfg.planning.collision_margin_m, cfg.planning.collision_step_m)


def _plan(model: ArmCollisionModel, name: str, q_goal: np.ndarray, seed: int) -> np.ndarray:
    out = JointPlanner(model, model.kin.lower_rad, model.kin.upper_rad, name).plan(_Q_START, q_goal, 5.0, seed=seed)
    assert out.ok, (name, out.status, out.ompl_status)
    return out.path_rad


def test_a_missing_shim_says_why(tmp_path: Path) -> None:
    """Not built: the build record's reason is the answer; no record at all is said too; an unknown build is refused."""
    assert "no build record" in str(ompl_extra.load(tmp_path))
    (tmp_path / "_ompl_extra_build.json").write_text(json.dumps({"reason": "no apt-get/dpkg here (not a Debian system)"}))
    why = ompl_extra.load(tmp_path)
    assert isinstance(why, str) and "was not built at install time: no apt-get/dpkg here" in why
    (tmp_path / "_ompl_extra.cpython-311-x86_64-linux-gnu.so").write_bytes(b"")
    (tmp_path / "_ompl_extra_build.json").write_text(json.dumps({"mode": "mystery"}))
    assert "no build record" in str(ompl_extra.load(tmp_path))


@needs_shim
def test_the_shim_reports_the_ompl_it_runs() -> None:
    shim = ompl_extra.shim()
    note = ompl_extra.build_note()
    assert shim.ompl_version == note["ompl_version"] == ompl_extra.ompl_version()
    assert shim.library.is_file() and note["origin"] in shim.origin


@needs_debian
def test_debian_ompl_is_its_own_library_apart_from_the_wheels() -> None:
    """Two OMPLs in one process: the shim's ompl::RNG::setSeed is Debian's 1.5.2 one, not the 2.0.1 wheel's."""
    import ompl
    from ompl import util as _ou  # noqa: F401 (loads the wheel's libompl.so)

    shim = ompl_extra.shim()
    assert shim.ompl_version.startswith("1.5.")
    wheel = ctypes.CDLL(str(Path(ompl.__file__).parent / "libompl.so"), mode=os.RTLD_NOLOAD)
    debian = ctypes.CDLL(str(shim.library), mode=os.RTLD_NOLOAD)
    lib = shim.lib
    seen = lib.ttr_rng_setseed_address()
    w = ctypes.cast(wheel["_ZN4ompl3RNG7setSeedEm"], ctypes.c_void_p).value
    d = ctypes.cast(debian["_ZN4ompl3RNG7setSeedEm"], ctypes.c_void_p).value
    assert seen == d and d != w


@needs_shim
def test_interleaved_planners_of_both_ompls_repeat_for_their_seeds(model: ArmCollisionModel) -> None:
    """Each OMPL's seed generator is reseeded by its own plans: a plan of one in between changes no path of the other."""
    rrtc = _plan(model, "RRTConnect", _Q_GOAL, 7)
    est = _plan(model, "EST", _Q_EASY, 3)
    bitrrt = _plan(model, "BiTRRT", _Q_GOAL, 7)
    for _ in range(3):
        np.testing.assert_array_equal(_plan(model, "BiTRRT", _Q_GOAL, 7), bitrrt)
        np.testing.assert_array_equal(_plan(model, "RRTConnect", _Q_GOAL, 7), rrtc)
        np.testing.assert_array_equal(_plan(model, "EST", _Q_EASY, 3), est)


@needs_debian
def test_both_ompls_plan_and_exit_cleanly_with_the_wheels_library_global() -> None:
    """In a fresh interpreter that made the wheel's libompl.so global first (what the old shim did), Debian's OMPL
    still serves the shim (RTLD_DEEPBIND), both kinds of planner run, and the interpreter exits with 0 (no crash
    in either OMPL's static destructors)."""
    code = """
import ctypes, os
from pathlib import Path
import numpy as np
import ompl
from ompl import util as _ou
ctypes.CDLL(str(Path(ompl.__file__).parent / "libompl.so"), mode=os.RTLD_NOLOAD | ctypes.RTLD_GLOBAL)
from ttrobot.planning import ompl_extra
assert ompl_extra.unavailable_reason() is None, ompl_extra.unavailable_reason()
from ttrobot.config import load_config
from ttrobot.planning.collision import ArmCollisionModel
from ttrobot.planning.planner import JointPlanner
cfg = load_config()
m = ArmCollisionModel(cfg, cfg.planning.collision_margin_m, cfg.planning.collision_step_m)
q0 = np.array([0.0, 0.554, 1.677, 0.0, -0.661, 0.0]); q1 = np.array([-0.631, 1.074, 1.22, 0.0, -0.722, -0.631])
for k in range(20):
    for n in ("RRTConnect", "EST", "RRT", "BiTRRT"):
        out = JointPlanner(m, m.kin.lower_rad, m.kin.upper_rad, n, try_direct=False).plan(q0, q1, 5.0, seed=k + 1)
        assert out.ok, (n, out.status)
print("done", ompl_extra.ompl_version())
"""
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.strip().endswith(f"done {ompl_extra.ompl_version()}")


@needs_shim
def test_the_shim_refuses_a_seed_ompl_would_ignore() -> None:
    with pytest.raises(ValueError, match="seed 0"):
        ompl_extra.solve("EST", np.zeros(6), np.ones(6), np.zeros(6), np.ones(6), 0.1, 0.0,
                         lambda q: True, lambda a, b: 1.0, seed=0)


@needs_shim
def test_a_shim_plans_time_covers_the_whole_c_call(model: ArmCollisionModel) -> None:
    """Fig. 5 times the whole plan call: for the shim's planners that includes the C++ set-up around solve()."""
    lo, hi = np.minimum(_Q_START, _Q_EASY) - 1.0, np.maximum(_Q_START, _Q_EASY) + 1.0  # a box round both
    res = ompl_extra.solve("BiTRRT", lo, hi, _Q_START, _Q_EASY, 5.0, 0.0,
                           lambda q: bool(model.valid(q)[0]), lambda a, b: model.valid_fraction(model.motion_states(a, b)))
    assert res.n_waypoints >= 2 and 0 < res.solve_s < res.call_s
    out = JointPlanner(model, model.kin.lower_rad, model.kin.upper_rad, "BiTRRT").plan(_Q_START, _Q_EASY, 5.0, seed=1)
    assert out.ok and out.setup_s > 0 and out.total_s > out.solve_s
