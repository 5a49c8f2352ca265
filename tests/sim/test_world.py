"""The simulated world against independent references: flight, bounce, determinism, camera, launcher, contacts."""

from __future__ import annotations

import numpy as np
import pytest

from ttrobot.config import Config, replace
from ttrobot.rng import make_rng
from ttrobot.sim.camera import Camera
from ttrobot.sim.throw import run_throw
from ttrobot.sim.validation import check_flight, check_launcher, measured_restitution
from ttrobot.sim.world import World


def test_flight_matches_solve_ivp_before_the_bounce(cfg: Config) -> None:
    res = check_flight(cfg, seed=11, throws=8)
    # the bar: 1 mm and 1 ms; the half-kick start makes Bullet's steps exact to ~1e-6 m
    assert res.max_position_error_m < 1e-3
    assert res.max_bounce_time_error_s < 1e-3


@pytest.mark.parametrize("h", [0.1, 0.2, 0.3, 0.4, 0.5])
def test_table_restitution_is_the_configured_one(cfg: Config, h: float) -> None:
    e = measured_restitution(cfg, h)
    assert abs(e - cfg.table.restitution) <= 0.02  # the tolerance


def test_restitution_follows_the_config(cfg: Config) -> None:
    cfg2 = replace(cfg, table=replace_field(cfg.table, restitution=0.6))
    assert abs(measured_restitution(cfg2, 0.3) - 0.6) <= 0.02  # same tolerance: the setting is not tuned to 0.75


def replace_field(section, **kw):
    import dataclasses

    return dataclasses.replace(section, **kw)


def _trajectory(cfg: Config, seed: int, world: World) -> np.ndarray:
    res = run_throw(cfg, make_rng(seed), world)
    return np.array([[s.t_s, *s.p_m] for s in res.samples] + [[res.end.t_s, *res.end.p_m]])


def test_same_seed_same_config_bit_identical(cfg: Config) -> None:
    with World(cfg, with_arm=True) as w1, World(cfg, with_arm=True) as w2:
        a = _trajectory(cfg, 5, w1)
        b = _trajectory(cfg, 5, w2)
        _trajectory(cfg, 6, w1)  # a world reused after another throw gives the same again
        c = _trajectory(cfg, 5, w1)
    assert a.tobytes() == b.tobytes()
    assert a.tobytes() == c.tobytes()
    with World(cfg, with_arm=False) as w3:
        same_ball = _trajectory(cfg, 5, w3)
        other_ball = _trajectory(cfg, 6, w3)
    # The same seed without the (parked, untouched) arm throws the same ball: Bullet's solver orders
    # the bodies differently, which moves the flight by ~1e-18 m, far inside 1 nm.
    assert same_ball.shape == a.shape
    np.testing.assert_allclose(same_ball, a, rtol=0, atol=1e-9)
    # ...and the seed matters: another seed's ball is elsewhere by far more than that (launch spreads are decimetres)
    n = min(len(other_ball), len(a))
    assert np.abs(other_ball[:n, 1:] - a[:n, 1:]).max() > 0.01


def test_launcher_default_distribution_meets_the_window(cfg: Config) -> None:
    res = check_launcher(cfg, seed=3, throws=60)
    # 99.7% over 1000 throws (benchmarks/check_physics.py); 60 throws allow one miss at most
    assert res.good >= 59, res.failures


def test_throw_reports_bounce_crossing_and_end(cfg: Config) -> None:
    with World(cfg, with_arm=False) as w:
        res = run_throw(cfg, make_rng(0), w)
    assert res.bounce is not None and 0.0 < res.bounce.p_m[0] < cfg.table.length_m / 2
    assert res.plane_crossing is not None
    assert res.plane_crossing.p_m[0] == pytest.approx(cfg.strike_window.plane_x_m, abs=1e-12)
    assert res.bounce.t_s < res.plane_crossing.t_s < res.end.t_s
    d = res.to_json()
    assert set(d) == {"p0", "v0", "w0", "samples", "bounce", "plane_crossing", "end", "contacts"}
    assert d["w0"] == [0.0, 0.0, 0.0]  # the paper's launcher does not spin
    first = d["contacts"][0]
    assert first["kind"] == "ball-table" and first["w_before"] == [0.0, 0.0, 0.0]
    # the paper's ball has rolling friction 1.0, which Bullet combines with the table's sliding
    # friction (1.0 x 0.5): its bounces leave it without spin (as they always did)
    assert np.abs(first["w_after"]).max() < 1e-6
    assert set(d["end"]) == {"t", "p", "reason"}
    assert d["samples"][0]["t"] == 0.0
    assert d["samples"][1]["t"] == pytest.approx(1 / cfg.camera.rate_hz, abs=1e-12)


def test_lab_bounce_spins_the_ball_and_the_json_says_so() -> None:
    from ttrobot.config import DEFAULT_CONFIG_PATH, load_config

    lab = load_config(DEFAULT_CONFIG_PATH.parent / "lab.toml")
    with World(lab, with_arm=False) as w:
        res = run_throw(lab, make_rng(0), w)
    d = res.to_json()
    assert d["w0"] == [float(x) for x in res.w0] and np.abs(res.w0).max() > 0.0
    table = [c for c in d["contacts"] if c["kind"] == "ball-table"]
    assert table, d["contacts"]
    w_in, w_out = np.array(table[0]["w_before"]), np.array(table[0]["w_after"])
    # in flight the spin decays by k_w = 0.005/s only: before the bounce it is the launch spin to 0.5%
    np.testing.assert_allclose(w_in, res.w0, rtol=5e-3, atol=1e-6)
    # the bounce changes it (friction at the contact point): by tens of rad/s for these throws
    assert np.abs(w_out - w_in).max() > 10.0


def test_camera_noise_latency_and_drops(cfg: Config) -> None:
    cam_cfg = replace_field(cfg.camera, noise_std_m=0.01, latency_s=0.02, drop_probability=0.5)
    cam = Camera(cam_cfg, make_rng(1))
    cam.start(0.0)
    dt = 1.0 / cfg.sim.physics_hz
    truth = np.array([1.0, 0.5, 0.3])
    for k in range(int(cfg.sim.physics_hz)):  # one second
        cam.observe(k * dt, truth, dt)
    s = cam.all_samples
    # 240 frames, half dropped: binomial(240, 0.5) lies in [90, 150] with overwhelming probability
    assert 90 <= len(s) <= 150
    err = np.array([x.p_m - truth for x in s])
    assert 0.007 < err.std() < 0.013  # std of ~360 normal draws of sigma 1 cm is within 30% of it
    assert len(cam.delivered(0.0)) == 0  # nothing has arrived before the latency has passed
    assert all(x.t_s + 0.02 <= 0.5 + 1e-12 for x in cam.delivered(0.5))


def test_camera_delivered_is_the_latency_prefix_at_every_step(cfg: Config) -> None:
    """The incremental count gives, at every step, exactly the samples whose exposure + latency has come."""
    cam_cfg = replace_field(cfg.camera, latency_s=0.013, drop_probability=0.3)
    cam = Camera(cam_cfg, make_rng(4))
    cam.start(0.0)
    dt = 1.0 / cfg.sim.physics_hz
    views = []
    for k in range(300):
        cam.observe(k * dt, np.array([1.0, 0.5, 0.3 + k * 1e-3]), dt)
        got = cam.delivered(k * dt)
        want = [s for s in cam.all_samples if s.t_s + 0.013 <= k * dt + 1e-12]
        assert [s.t_s for s in got] == [s.t_s for s in want]
        views.append((got, len(want)))
    assert all(len(v) == n for v, n in views)  # a view handed out earlier does not grow with later samples
    assert len(views[-1][0]) > 30  # ~0.3 s at 240 Hz with 30% dropped: the test saw many deliveries
    assert cam.delivered(0.05)[-1].t_s <= 0.05 - 0.013 + 1e-12  # asking about an earlier time counts again


def test_camera_default_is_exact(cfg: Config) -> None:
    with World(cfg, with_arm=False) as w:
        res = run_throw(cfg, make_rng(2), w, stop_after_crossing=True)
    np.testing.assert_array_equal(res.samples[0].p_m, res.p0)
    times = np.array([s.t_s for s in res.samples])
    np.testing.assert_allclose(np.diff(times), 1 / cfg.camera.rate_hz, atol=1e-12)


def test_ball_hitting_a_parked_arm_is_recorded(cfg: Config) -> None:
    with World(cfg, with_arm=True) as w:
        assert w.arm is not None
        p, _ = w.arm.paddle_pose()
        # drop a ball onto the blade of the parked arm (straight up, face normal +z)
        w.arm.hold(np.zeros(6))
        w.launch_ball(p + np.array([0.0, 0.0, 0.2]), np.zeros(3))
        for _ in range(400):
            w.step()
        kinds = {e.kind for e in w.contacts}
    assert "ball-paddle" in kinds
    assert not {"arm-table", "arm-net", "arm-self"} & kinds


def test_arm_self_contact_is_recorded(cfg: Config) -> None:
    """A folded elbow puts the forearm into the upper arm: the world must see it (non-adjacent links)."""
    with World(cfg, with_arm=True) as w:
        assert w.arm is not None
        q = np.array([0.0, 0.3, 2.6, 0.0, 0.0, 0.0])
        w.launch_ball(np.array([2.6, 0.7, 0.3]), np.zeros(3))
        w.arm.reset(q)
        w.arm.hold(q)
        w.step()
        assert "arm-self" in {e.kind for e in w.contacts}


def test_paper_world_flights_are_bit_for_bit_those_before_the_spin_law(cfg: Config) -> None:
    """The force law, spin and launcher spin ranges leave the paper's world untouched, to the bit.

    The digests were taken on main before issue 11 (commit 545da84, pybullet 3.2.7): four launcher
    throws with the parked arm (table bounces, pedestal hits, a ball rolling to rest) and a ball
    dropped with a sideways drift onto the blade.
    """
    import hashlib

    h = hashlib.sha256()
    with World(cfg, with_arm=True) as w:
        for seed in (0, 1, 2, 3):
            res = run_throw(cfg, make_rng(seed), w)
            h.update(np.array([[s.t_s, *s.p_m] for s in res.samples] + [[res.end.t_s, *res.end.p_m]]).tobytes())
            for e in res.contacts:
                h.update(np.array([e.t_s, *e.p_m]).tobytes())
                h.update(e.kind.encode())
    assert h.hexdigest() == "aab30f11c7f6748a82efa80e49800ee305fe6d96bd5e741afbbc63e5e5b22cf4"
    h2 = hashlib.sha256()
    with World(cfg, with_arm=True) as w:
        assert w.arm is not None
        p, _ = w.arm.paddle_pose()
        w.arm.hold(np.zeros(6))
        w.launch_ball(p + np.array([0.03, 0.01, 0.2]), np.array([0.3, 0.0, 0.0]))
        for _ in range(400):
            w.step()
            h2.update(w.ball_truth()[0].tobytes())
    assert h2.hexdigest() == "17657490d0ea88ff51a8d0760a04e0010daab01ae5d9c9b70eaf38ac00892316"


def test_spinning_flight_matches_solve_ivp_in_the_lab_world() -> None:
    from ttrobot.config import DEFAULT_CONFIG_PATH, load_config

    lab = load_config(DEFAULT_CONFIG_PATH.parent / "lab.toml")
    res = check_flight(lab, seed=4, throws=6)
    # the bar (1 mm); the leapfrog scheme is second order: measured ~1e-6 m over 200 throws
    assert res.max_position_error_m < 1e-3
    assert res.max_bounce_time_error_s < 1e-3


def test_launch_spin_is_kept_in_flight_and_decays_at_k_w(cfg: Config) -> None:
    air = replace_field(cfg.air, spin_decay_1_s=2.0)  # strong decay, so that it is measurable in 0.2 s
    c2 = replace(cfg, air=air)
    w0 = np.array([30.0, -250.0, 120.0])
    with World(c2, with_arm=False) as w:
        # Bullet's first step after the world is built still uses the solid sphere's inverse
        # inertia for external torques (measured: 5/3 of one step's decay, 1e-6 of the spin in
        # lab.toml); every later step uses the hollow shell's. Measure from a second launch.
        w.launch_ball(np.array([2.7, 0.7, 0.6]), np.array([-5.0, 0.0, 1.0]), w0)
        w.step()
        w.launch_ball(np.array([2.7, 0.7, 0.6]), np.array([-5.0, 0.0, 1.0]), w0)
        # the half-kick is undone on reading, to (k_w dt / 2)^2 = 1e-6 relative
        np.testing.assert_allclose(w.ball_spin(), w0, rtol=1e-5)
        for _ in range(192):  # 0.2 s, no contact
            w.step()
        assert not w.contacts
        # symplectic Euler on dw/dt = -k w: (1 - k dt)^n vs exp(-k t) differ by ~k^2 dt t / 2 = 4e-4 relative
        np.testing.assert_allclose(w.ball_spin(), w0 * np.exp(-2.0 * w.t), rtol=1e-3)


def test_lab_bounces_follow_nakashima_on_table_and_paddle() -> None:
    from ttrobot.config import DEFAULT_CONFIG_PATH, load_config
    from ttrobot.sim.validation import check_paddle_bounce, check_table_bounce

    lab = load_config(DEFAULT_CONFIG_PATH.parent / "lab.toml")
    spins = ((0.0, -300.0, 0.0), (0.0, 300.0, 0.0), (150.0, 0.0, 80.0))
    table = check_table_bounce(lab, speeds=(3.0, 7.0), angles_deg=(20.0, 55.0), spins=spins)
    paddle = check_paddle_bounce(lab, speeds=(4.0,), angles_deg=(40.0,), spins=spins)
    assert len(table) == 12 and len(paddle) == 3
    assert {c.rolling for c in table} == {True, False}  # both regimes are met
    for c in table + paddle:
        # the stated tolerances (README): within one 1/960 s step gravity adds (1 + e) g dt = 0.019 m/s
        # to the rebound, and the held paddle recoils; the full grid's worst is 0.026 m/s, 1.04 rad/s
        assert c.dv_m_s <= 0.03, c
        assert c.dw_rad_s <= 1.5, c


def test_launcher_spin_draws_within_ranges_and_a_spinless_launcher_keeps_its_stream(cfg: Config) -> None:
    from ttrobot.config import DEFAULT_CONFIG_PATH, load_config
    from ttrobot.sim.launcher import Launcher

    lab = load_config(DEFAULT_CONFIG_PATH.parent / "lab.toml")
    w = np.array([Launcher(lab.launcher).sample(make_rng(s))[2] for s in range(400)])
    L = lab.launcher
    for i, (lo, hi) in enumerate((L.spin_x_rad_s, L.spin_y_rad_s, L.spin_z_rad_s)):
        assert np.all((w[:, i] >= lo) & (w[:, i] <= hi))
        if hi > lo:  # uniform over the range: 400 draws reach its outer tenths on both sides
            assert w[:, i].min() < lo + 0.1 * (hi - lo) and w[:, i].max() > hi - 0.1 * (hi - lo)
    rng_a, rng_b = make_rng(9), make_rng(9)
    p0, v0, w0 = Launcher(cfg).sample(rng_a)
    x = rng_b.uniform(size=6)  # what the spinless launcher took: six draws, no more
    assert w0.tolist() == [0.0, 0.0, 0.0]
    assert rng_a.uniform() == rng_b.uniform()
    assert x.shape == (6,) and p0.shape == v0.shape == (3,)
