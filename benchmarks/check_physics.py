"""Prints the simulator's measured physics figures for the README: flight vs solve_ivp, bounce, launcher.

Run: .venv/bin/python benchmarks/check_physics.py
"""

from __future__ import annotations

from ttrobot.config import load_config
from ttrobot.sim.validation import check_flight, check_launcher, measured_restitution


def main() -> None:
    cfg = load_config()
    f = check_flight(cfg, seed=0, throws=200)
    print(f"flight vs solve_ivp over {f.throws} throws: max position error {f.max_position_error_m * 1e3:.6f} mm, "
          f"max bounce-time error {f.max_bounce_time_error_s * 1e3:.6f} ms")
    es = {h: measured_restitution(cfg, h) for h in (0.1, 0.2, 0.3, 0.4, 0.5)}
    print(f"table restitution (configured {cfg.table.restitution}): "
          + ", ".join(f"{h:.1f} m -> {e:.4f}" for h, e in es.items()))
    lc = check_launcher(cfg, seed=0, throws=1000)
    print(f"launcher: {lc.good}/{lc.throws} = {100 * lc.fraction:.1f}% clear the net, bounce once on the robot's half "
          f"and cross x = {cfg.strike_window.plane_x_m} m in the strike window; failures: {lc.failures}")


if __name__ == "__main__":
    main()
