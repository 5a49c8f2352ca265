"""The camera: outliers far from the ball, clock jitter, and the paper's world's samples unchanged by them."""

from __future__ import annotations

import dataclasses

import numpy as np

from ttrobot.config import Config
from ttrobot.sim.camera import Camera


def _run(cfg: Config, **kw: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    cam = Camera(dataclasses.replace(cfg.camera, **kw), np.random.default_rng(3))
    cam.start(0.0)
    dt = 1.0 / cfg.sim.physics_hz
    truth = []
    for k in range(4000):
        p = np.array([1.0 + k * 1e-3, 0.5, 0.3])
        t = k * dt
        before = len(cam.all_samples)
        cam.observe(t, p, dt)
        if len(cam.all_samples) > before:
            truth.append((t, p))
    S = cam.all_samples
    return (np.array([s.t_s for s in S]), np.array([s.p_m for s in S]),
            np.array([p for _, p in truth]))


def test_outliers_are_far_from_the_ball_at_the_configured_rate(cfg: Config) -> None:
    t, p, truth = _run(cfg, outlier_probability=0.05, outlier_distance_m=(0.05, 0.5))
    d = np.linalg.norm(p - truth, axis=1)
    far = d > 0.01
    # 1000 frames at 5%: binomial std 0.7%, so 2.5-7.5% is a 3.5-sigma band
    assert 0.025 < far.mean() < 0.075
    assert np.all((d[far] >= 0.05 - 1e-12) & (d[far] <= 0.5 + 1e-12))


def test_clock_jitter_moves_time_stamps_only(cfg: Config) -> None:
    t0, p0, _ = _run(cfg)
    t1, p1, _ = _run(cfg, clock_jitter_s=0.0005)
    assert np.allclose(p0, p1)
    err = t1 - t0
    assert 0.0003 < err.std() < 0.0007  # 0.5 ms configured; 1000 stamps estimate it to ~2%


def test_the_paper_world_draws_what_it_drew_before(cfg: Config) -> None:
    # with outliers and jitter off, the camera makes no extra draws: noise and drops keep their streams
    base = dataclasses.replace(cfg.camera, noise_std_m=0.001, drop_probability=0.1)
    a = Camera(base, np.random.default_rng(5))
    b = Camera(dataclasses.replace(base, outlier_distance_m=(1.0, 2.0)), np.random.default_rng(5))
    for cam in (a, b):
        cam.start(0.0)
        for k in range(400):
            cam.observe(k / 960, np.array([1.0, 0.5, 0.3]), 1 / 960)
    assert np.array_equal(np.array([s.p_m for s in a.all_samples]), np.array([s.p_m for s in b.all_samples]))


def test_a_delivered_views_rows_are_its_samples(cfg: Config) -> None:
    """``Delivered.rows`` (what the spin EKF reads) holds the view's samples as (t, x, y, z), read-only, through the
    buffer's growth and a new throw (a view given out keeps its rows); noise, drops and jitter included."""
    cam = Camera(dataclasses.replace(cfg.camera, noise_std_m=0.002, drop_probability=0.1, clock_jitter_s=0.001),
                 np.random.default_rng(3))
    cam.start(0.0)
    views = []
    for k in range(400):  # ~100 frames: past the first buffer's 64 rows
        t = k / 960
        cam.observe(t, (1.0 + t, 0.5, 0.3 - t), 1 / 960)
        views.append(cam.delivered(t))
    for v in views[::17] + views[-1:]:
        rows = v.rows
        assert rows is not None and not rows.flags.writeable and rows.shape == (len(v), 4)
        assert rows.tolist() == [[s.t_s, *s.p_m.tolist()] for s in v]
    last = views[-1]
    assert len(last) > 64 and last.rows is not None
    kept = last.rows.copy()
    cam.start(1.0)
    for k in range(40):
        cam.observe(1.0 + k / 960, (0.0, 0.0, 0.0), 1 / 960)
    view = cam.delivered(1.05)
    again = view.rows
    assert np.array_equal(last.rows, kept) and again is not None and 0 < len(again) < 64
    assert again.tolist() == [[s.t_s, *s.p_m.tolist()] for s in view]
