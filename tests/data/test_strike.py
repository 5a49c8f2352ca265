"""Strike data: one strike episode end to end, the same file with 1 or 2 workers, refusals of foreign files."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from ttrobot.config import Config
from ttrobot.data.strike import COLUMNS, collect, read_strike_data, write_table
from ttrobot.episode import strike_episode
from ttrobot.errors import DataError
from ttrobot.sim.world import World
from ttrobot.strike.striker import offset_bounds, omega_bounds, tracking_source, truth_source


@pytest.fixture(scope="module")
def tiny_cfg(cfg: Config) -> Config:
    # two strikes per world: 4 strikes make 2 batches, so 2 workers really split the work
    return dataclasses.replace(cfg, strike=dataclasses.replace(cfg.strike, collect_batch_throws=2))


def test_one_strike_episode(cfg: Config) -> None:
    with World(cfg, with_arm=True) as w:
        o = strike_episode(cfg, w, 12345, lambda v0, ps: np.array([0.0, -7.5, 2.0]), truth_source())
    assert o.status == "ok" and o.contact
    assert o.violations == 0
    assert o.landing_kind in ("table", "off_table")
    # p_s is the true crossing (the truth source) and the contact comes in the swing, before t_s
    assert o.p_s_est_m[0] == pytest.approx(cfg.strike_window.plane_x_m, abs=1e-12)
    assert o.t_s_est_s - cfg.control.strike_lead_s < o.t_contact_s < o.t_s_est_s
    assert np.isfinite(o.v0_est_m_s).all() and o.v0_est_m_s[0] < 0


def test_a_lab_strike_from_the_tracking_estimator() -> None:
    """The tracking source: p_s, t_s and v0 from the EKF over the samples until the aim, in the spinning, noisy world."""
    from ttrobot.config import load_config
    from ttrobot.experiments.evaluate import _true_crossing

    lab = load_config("configs/lab.toml")
    with World(lab, with_arm=True) as w:
        o = strike_episode(lab, w, 3, lambda v0, ps: np.array([6.0, 0.0, 0.0]), tracking_source(lab))
    truth, unplayable = _true_crossing(lab, 3)  # the same throw, with no arm ("" when playable)
    assert o.status == "ok" and unplayable == "" and truth is not None
    # the EKF's p_s at the aim (~50 ms before the plane, σ 2 mm): within 1 cm of the truth, where two samples miss by
    # 5-30 cm; the arm met the ball there
    assert np.linalg.norm(o.p_s_est_m[1:] - np.asarray(truth)[1:]) < 0.01 and o.contact
    # v0 is the filter's (a finite difference of two samples 4.2 ms apart at σ 2 mm is ~0.7 m/s off)
    assert np.linalg.norm(o.v0_est_m_s - o.v0_true_m_s) < 0.1


def test_a_strike_at_an_offset_orientation_lands_elsewhere(cfg: Config) -> None:
    """The same throw and swing with the paddle yawed left lands further left (+y): the orientation aims."""
    w = np.array([13.0, -1.0, 0.0])
    with World(cfg, with_arm=True) as world:
        base = strike_episode(cfg, world, 12345, lambda v0, ps: w, truth_source())
        left = strike_episode(cfg, world, 12345, lambda v0, ps: w, truth_source(), choose_offset=lambda v0, ps: (0.4, 0.0))
    assert base.status == left.status == "ok" and base.contact and left.contact
    assert left.aim_offset_rad == (0.4, 0.0) and base.aim_offset_rad == (0.0, 0.0)
    # 0.4 rad of yaw turns the return by ~0.5-0.8 rad: the landing moves ~0.5 m left; 0.2 m leaves room for the swing's own turn
    assert left.p_landing_m[1] > base.p_landing_m[1] + 0.2
    assert left.violations == 0
    for o in (base, left):
        assert o.landing_kind in ("table", "off_table") and np.isfinite(o.z_net_m)
        if o.on_opponent_half and not o.net:
            # a ball that passed the net untouched was above its top + r at the net's front plane
            # (1 cm: the plane lies r + t/2 before the net's centre, where a falling ball is a little higher)
            assert o.z_net_m > cfg.net.height_m + cfg.ball.radius_m - 0.01


def test_same_file_with_one_or_two_workers(tiny_cfg: Config, tmp_path: Path) -> None:
    a, b = tmp_path / "a.parquet", tmp_path / "b.parquet"
    write_table(collect(tiny_cfg, 4, 7, workers=1, source="truth", show_progress=False), a)
    write_table(collect(tiny_cfg, 4, 7, workers=2, source="truth", show_progress=False), b)
    assert a.read_bytes() == b.read_bytes()
    cols, meta = read_strike_data(a, tiny_cfg)
    assert list(cols) == list(COLUMNS)
    assert meta["ttrobot.strike_point_source"] == "truth" and meta["ttrobot.seed"] == "7"
    lo, hi = omega_bounds(tiny_cfg)
    ok = cols["status"] == "ok"
    w = np.column_stack([cols[f"omega_req{j}_rad_s"] for j in (4, 5, 6)])[ok]
    assert np.all(w >= lo) and np.all(w <= hi)
    # every strike's orientation offset is either the base pose's (0, 0) or drawn inside the configured box
    olo, ohi = offset_bounds(tiny_cfg)
    off = np.column_stack([cols["aim_yaw_rad"], cols["aim_tilt_rad"]])[ok]
    base = np.all(off == 0.0, axis=1)
    assert np.all((off[~base] >= olo) & (off[~base] <= ohi))
    assert set(cols["landing_kind"]) <= {"table", "off_table", "none"}


def test_foreign_files_refused(tiny_cfg: Config, tmp_path: Path) -> None:
    with pytest.raises(DataError, match="does not exist"):
        read_strike_data(tmp_path / "none.parquet", tiny_cfg)
    import pyarrow as pa

    other = tmp_path / "other.parquet"
    pq.write_table(pa.table({"x": [1.0]}), other)
    with pytest.raises(DataError, match="not a strike data set"):
        read_strike_data(other, tiny_cfg)
    good = tmp_path / "good.parquet"
    write_table(collect(tiny_cfg, 2, 1, workers=1, source="truth", show_progress=False), good)
    moved = dataclasses.replace(tiny_cfg, table=dataclasses.replace(tiny_cfg.table, restitution=0.7))
    with pytest.raises(DataError, match="another world"):
        read_strike_data(good, moved)
    slower = dataclasses.replace(tiny_cfg, control=dataclasses.replace(tiny_cfg.control, strike_kp=100.0))
    with pytest.raises(DataError, match="hitting-controller"):
        read_strike_data(good, slower)
