"""Prints the simulator's measured physics figures for the README: flight vs solve_ivp, bounces, launcher.

Run: .venv/bin/python benchmarks/check_physics.py [--out results/check_physics]

The paper's world (configs/paper.toml) and the lab world (configs/lab.toml: quadratic drag, Magnus,
spin): flights against ``solve_ivp`` of the same law over 200 throws each; the table's bounce
coefficient; the launcher; and, in the lab world, the table and paddle bounces of a spinning ball
against Nakashima's slide/roll model over a grid of speed, angle and spin, drawn to bounce.png.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ttrobot.config import DEFAULT_CONFIG_PATH, Config, load_config
from ttrobot.sim.validation import (
    BounceCase,
    check_flight,
    check_launcher,
    check_paddle_bounce,
    check_table_bounce,
    measured_restitution,
)

# Stated tolerances of the bounce check (README, "A real ball"): Bullet resolves the impact within
# one 1/960 s step, in which gravity adds (1 + e) g dt = 0.019 m/s to the rebound; the paddle is
# held by its motors and recoils.
BOUNCE_DV_TOL_M_S = 0.03
BOUNCE_DW_TOL_RAD_S = 1.5


def world_figures(name: str, cfg: Config) -> None:
    f = check_flight(cfg, seed=0, throws=200)
    print(f"[{name}] flight vs solve_ivp over {f.throws} throws (up to the first contact; {f.table_first} met the "
          f"table first): max position error {f.max_position_error_m * 1e3:.6f} mm, max bounce-time error "
          f"{f.max_bounce_time_error_s * 1e3:.6f} ms")
    es = {h: measured_restitution(cfg, h) for h in (0.1, 0.2, 0.3, 0.4, 0.5)}
    print(f"[{name}] table restitution (configured {cfg.table.restitution}): "
          + ", ".join(f"{h:.1f} m -> {e:.4f}" for h, e in es.items()))
    lc = check_launcher(cfg, seed=0, throws=1000)
    print(f"[{name}] launcher: {lc.good}/{lc.throws} = {100 * lc.fraction:.1f}% clear the net, bounce once on the "
          f"robot's half and cross x = {cfg.strike_window.plane_x_m} m in the strike window; failures: {lc.failures}")


def bounce_summary(name: str, cases: list[BounceCase], e: float, g: float, dt: float) -> None:
    dv = np.array([c.dv_m_s for c in cases])
    dw = np.array([c.dw_rad_s for c in cases])
    roll = np.array([c.rolling for c in cases])
    ok = (dv <= BOUNCE_DV_TOL_M_S) & (dw <= BOUNCE_DW_TOL_RAD_S)
    print(f"[lab] {name} bounce vs Nakashima over {len(cases)} impacts ({roll.sum()} leave rolling, "
          f"{(~roll).sum()} sliding): |dv| p50 {np.median(dv):.4f} max {dv.max():.4f} m/s, |dw| p50 "
          f"{np.median(dw):.3f} max {dw.max():.3f} rad/s; within {BOUNCE_DV_TOL_M_S} m/s and "
          f"{BOUNCE_DW_TOL_RAD_S} rad/s: {ok.sum()}/{len(cases)}")
    dvz = np.array([c.v_sim[2] - c.v_model[2] for c in cases]) if name == "table" else None
    if dvz is not None:
        print(f"[lab] table bounce: outgoing v_z minus the model's: mean {dvz.mean():+.4f} m/s "
              f"(the step's gravity, (1 + e) g dt = {(1 + e) * g * dt:.4f})")


def draw(cases: list[BounceCase], path: Path) -> None:
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    fig, axes = plt.subplots(2, 3, figsize=(13, 8))
    for row, surface in enumerate(("table", "paddle")):
        cs = [c for c in cases if c.surface == surface]
        roll = np.array([c.rolling for c in cs])
        vm, vs = np.array([c.v_model for c in cs]), np.array([c.v_sim for c in cs])
        wm, ws = np.array([c.w_model for c in cs]), np.array([c.w_sim for c in cs])
        panels = [
            ("outgoing v_x (m/s)", vm[:, 0], vs[:, 0]),
            ("outgoing v_z (m/s)", vm[:, 2], vs[:, 2]),
            ("outgoing spin w_x, w_y (rad/s)", np.r_[wm[:, 0], wm[:, 1]], np.r_[ws[:, 0], ws[:, 1]]),
        ]
        for ax, (title, m, s) in zip(axes[row], panels):
            rr = np.r_[roll, roll] if m.size == 2 * roll.size else roll
            ax.scatter(m[rr], s[rr], s=14, label="leaves rolling", color="tab:blue")
            ax.scatter(m[~rr], s[~rr], s=14, label="slides through", color="tab:orange", marker="x")
            lo, hi = float(min(m.min(), s.min())), float(max(m.max(), s.max()))
            ax.plot([lo, hi], [lo, hi], color="gray", lw=0.8)
            ax.set_title(f"{surface}: {title}")
            ax.set_xlabel("Nakashima slide/roll model")
            ax.set_ylabel("PyBullet (lab.toml)")
            ax.legend(fontsize=8)
    fig.suptitle("Spinning-ball bounces, PyBullet vs Nakashima et al. (2010): speed 2-8 m/s, 15-60 deg, "
                 "spin up to 300 rad/s")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(f"[lab] bounce figure: {path}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=Path("results/check_physics"))
    args = ap.parse_args()
    world_figures("paper", load_config())
    lab = load_config(DEFAULT_CONFIG_PATH.parent / "lab.toml")
    world_figures("lab", lab)
    table = check_table_bounce(lab)
    paddle = check_paddle_bounce(lab)
    g, dt = lab.sim.gravity_m_s2, 1.0 / lab.sim.physics_hz
    bounce_summary("table", table, lab.table.restitution, g, dt)
    bounce_summary("paddle", paddle, lab.arm.paddle_restitution, g, dt)
    draw(table + paddle, args.out / "bounce.png")


if __name__ == "__main__":
    main()
