"""The compiled physics step over Bullet's C API gives PyBullet's own floats: the ball, the encoders, the contacts,
the limit watch and the arm's dynamics, step for step, against the same world stepped by PyBullet's Python calls."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pybullet as pb
import pytest

from ttrobot.config import Config, load_config
from ttrobot.sim._bullet_kernel import _elf_symbols, bullet_c
from ttrobot.sim.world import World


def _python_path(w: World) -> World:
    """The world stepped by PyBullet's Python calls (what ``TTROBOT_BULLET_C=0`` chooses)."""
    w._fast = None
    assert w.arm is not None
    w.arm.drop_bullet_c()
    return w


def _play(w: World, seed: int) -> list[tuple[object, ...]]:
    """A throw at the arm swinging through random torque commands (some drives idle, some past their peaks), each
    step's readings: the ball now, Bullet's ball state, the encoders, the torques, the dynamics at the reading."""
    rng = np.random.default_rng(seed)
    arm = w.arm
    assert arm is not None
    arm.reset(np.array([0.0, 0.5, 1.5, 0.0, -0.6, 0.0]))
    w.launch_ball(np.array([0.2, 0.76, 0.35]), np.array([3.2, 0.05, 1.4]))
    rows: list[tuple[object, ...]] = []
    for k in range(420):
        if k % 2 == 0:
            arm.command_torques(rng.normal(0.0, 0.6, 6) * arm.max_torque * rng.integers(0, 2, 6))
        w.step()
        st = arm.state()
        M, bias = arm.reading_dynamics(st.q_rad, st.qd_rad_s) or (None, None)
        rows.append((w.ball_truth_floats(), w.ball_state(), st.q_rad.tobytes(), st.qd_rad_s.tobytes(),
                     arm.applied_torque.tobytes(), np.asarray(M).tobytes(), np.asarray(bias).tobytes()))
    rows.append((tuple(w.contacts), tuple(arm.violations), arm.clamps, arm.peak_abs_torque.tobytes()))
    return rows


def test_the_compiled_step_gives_pybullets_floats(cfg: Config) -> None:
    assert bullet_c() is not None, "PyBullet 3.2.7's C side should be reachable on this platform"
    with World(cfg, with_arm=True) as fast, World(cfg, with_arm=True) as slow:
        assert fast._fast is not None
        a, b = _play(fast, 5), _play(_python_path(slow), 5)
    assert a == b
    assert any(e.kind.startswith("ball") for e in a[-1][0])  # type: ignore[union-attr]  (the ball met something)


def test_in_the_labs_air_the_arms_compiled_calls_give_pybullets_floats() -> None:
    """lab.toml's air (quadratic drag, Magnus, spin decay) keeps the Python step; the arm's dynamics and drives are
    still compiled calls: the same floats as PyBullet's."""
    lab = load_config("configs/lab.toml")
    with World(lab, with_arm=True) as fast, World(lab, with_arm=True) as slow:
        assert fast._fast is None and fast.arm is not None and fast.arm._bullet is not None
        assert _play(fast, 6) == _play(_python_path(slow), 6)


def test_a_ball_only_world_steps_the_same(cfg: Config) -> None:
    with World(cfg, with_arm=False) as fast, World(cfg, with_arm=False) as slow:
        slow._fast = None
        rows = []
        for w in (fast, slow):
            w.launch_ball(np.array([0.2, 0.76, 0.35]), np.array([3.2, 0.05, 1.4]))
            rows.append([(w.step(), w.ball_truth_floats())[1] for _ in range(600)] + [tuple(w.contacts)])
        assert fast._fast is not None and rows[0] == rows[1]


def test_the_handle_is_refused_when_it_is_not_the_clients(cfg: Config) -> None:
    bc = bullet_c()
    assert bc is not None
    assert bc.handle(-1) is None and bc.handle(5000) is None
    c = pb.connect(pb.DIRECT)
    pb.disconnect(physicsClientId=c)
    assert bc.handle(c) is None  # a closed client's slot is empty


def test_a_closed_worlds_step_is_pybullets_error_not_a_crash(cfg: Config) -> None:
    w = World(cfg, with_arm=True)
    w.close()
    assert w._fast is None and w.arm is not None and w.arm._bullet is None
    with pytest.raises(pb.error):
        w.step()


def test_without_the_c_side_the_world_steps_through_pybullet(cfg: Config, monkeypatch: pytest.MonkeyPatch) -> None:
    """Another PyBullet build (no symbol table) or ``TTROBOT_BULLET_C=0``: no compiled calls, the same throw."""
    import ttrobot.sim._bullet_kernel as K

    with World(cfg, with_arm=True) as ref:
        want = _play(ref, 7)
    for how in ("stripped", "env"):
        K.bullet_c.cache_clear()
        if how == "stripped":
            monkeypatch.setattr(K, "_elf_symbols", lambda path, names: {})
        else:
            monkeypatch.setenv("TTROBOT_BULLET_C", "0")
        try:
            assert K.bullet_c() is None
            with World(cfg, with_arm=True) as w:
                assert w._fast is None and w.arm is not None and w.arm._bullet is None
                assert _play(w, 7) == want
        finally:
            monkeypatch.undo()
            K.bullet_c.cache_clear()
    assert K.bullet_c() is not None


def test_elf_symbols_of_a_file_that_is_not_elf(tmp_path: Path) -> None:
    p = tmp_path / "x.so"
    p.write_bytes(b"not an ELF file at all" * 4)
    assert _elf_symbols(str(p), {"sPhysicsClients1"}) == {}
