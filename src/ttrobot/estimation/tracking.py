"""The tracking estimator: every camera sample so far, fitted with the flight model, predicted through the bounce.

The paper's estimator (:mod:`ttrobot.estimation.estimator`) reads two samples 4.2 ms apart, so 1 mm
of camera noise is 0.34 m/s of velocity and ~170 mm at the plane. This one fits the ball's flight
to *every* sample delivered so far, the way real systems do (MPI's ``ball_prediction``, Achterhold
et al. 2023), and answers with the same :class:`~ttrobot.estimation.estimator.Estimate` /
:class:`~ttrobot.estimation.estimator.NoStrike` types, plus the uncertainty of p_s and t_s.

* **Flight model**: :class:`ttrobot.physics.forces.BallAero` (gravity, linear and quadratic drag,
  Magnus on ω × v). With linear drag only (the paper's world) positions are linear in the state
  (p, v) at a reference time, in closed form; otherwise they are integrated (RK4) and the spin ω
  joins the state when there is lift (with a zero-mean prior, since the part of ω along v is not
  observable), fitted by Gauss-Newton.
* **Bounce**: :class:`ttrobot.physics.bounce.TableBounce`. Samples after the bounce are fitted as a
  second flight whose start is the bounce model's prediction, as a prior with its uncertainty
  (information form): once the ball has bounced, its own samples decide.
* **Robust**: samples are weighted by the camera's noise σ (``[camera] noise_std_m``, floored);
  the sample with the largest residual beyond the gate is set aside and the fit redone, until
  none is (a wrong detection far from the ball is gone in one pass). Dropped frames are simply
  absent: nothing assumes a regular clock.
* **Residual on top** (optional): the paper's residual MLP, fed the *fitted* positions at the
  first two frame times instead of the raw samples, corrects the pre-bounce prediction as it
  corrects the paper's prior; ``ttrobot evaluate --estimator tracking`` measures both ways.

Pure numpy, no simulator; a sample is anything :func:`ttrobot.estimation.estimator._unpack` reads.
We wrote the fit rather than use filterpy: the model is linear in its state in the paper's world, so
a batch weighted least-squares is exact and a few tens of microseconds, where a filter would
linearise and need tuning of process noise it does not have.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ttrobot.config import Config
from ttrobot.estimation.estimator import Estimate, NoStrike, _unpack
from ttrobot.estimation.model import ResidualMLP
from ttrobot.physics.bounce import TableBounce
from ttrobot.physics.forces import BallAero
from ttrobot.physics.prior import prior_scalar


@dataclass(frozen=True)
class TrackingSettings:
    """The estimator's own constants (what a real tracker would be configured with)."""

    min_samples: int = 6
    """Fewer samples give ``too_few_samples``."""
    noise_floor_m: float = 0.0003
    """Smallest per-axis noise σ assumed (the model's own error with a noise-free camera)."""
    gate_sigmas: float = 6.0
    """A sample further than this many σ (plus :attr:`gate_floor_m`) from the fit is an outlier."""
    gate_floor_m: float = 0.004
    max_rejected_fraction: float = 0.3
    bounce_guard_s: float = 0.003
    """Samples this close to the predicted bounce time belong to neither flight."""
    min_post_samples: int = 3
    """Post-bounce samples needed before they are fitted."""
    bounce_velocity_std_m_s: float = 0.015
    """Uncertainty of the bounce model's outgoing velocity, per axis (measured: ~1 mm at the plane, 0.2 s on)."""
    bounce_position_std_m: float = 0.003
    """Uncertainty of where the flight restarts: the simulated contact falls on a physics step (1/960 s)."""
    spin_prior_std_rad_s: float = 150.0
    rk4_step_s: float = 1.0 / 480.0
    gauss_newton_iterations: int = 4


class TrackingEstimator:
    """Every sample so far -> p_s, t_s, the incoming velocity and their standard deviations.

    Args:
        cfg: the config (air, ball, table, camera noise, strike window, gravity).
        mlp: the paper's residual network, to correct the pre-bounce prediction (None: physics only).
        settings: the tracker's constants.
    """

    tracks = True
    """The agent reads this: the estimator uses every sample, so decide from its uncertainty and keep correcting."""

    def __init__(self, cfg: Config, mlp: ResidualMLP | None = None, settings: TrackingSettings | None = None,
                 card: dict[str, Any] | None = None) -> None:
        self.cfg = cfg
        self.mlp = mlp
        self.use_residual = mlp is not None
        self.card = card or {}
        self.s = settings or TrackingSettings()
        self.aero = BallAero.from_config(cfg)
        self.bounce = TableBounce.from_config(cfg)
        self.sigma = max(float(cfg.camera.noise_std_m), self.s.noise_floor_m)
        self.frame_s = 1.0 / float(cfg.camera.rate_hz)
        sw = cfg.strike_window
        self._a = float(sw.plane_x_m)
        self._window = (float(sw.y_min_m), float(sw.y_max_m), float(sw.z_min_m), float(sw.z_max_m))
        self._r = float(cfg.ball.radius_m)
        self._base = tuple(float(x) for x in cfg.arm.base_xyz_m)
        self.spin = self.aero.k_lift != 0.0
        self.n_state = 9 if self.spin else 6

    # ------------------------------------------------------------------ the flight model
    def positions(self, theta: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Positions (N, M, 3) of flights from states ``theta`` (N, 6 or 9) after ``tau`` (M,) s (no bounce)."""
        th = np.atleast_2d(theta)
        tau = np.asarray(tau, float)
        if self.aero.linear_only:
            k, g = self.aero.k_lin_1_s, self.aero.g_m_s2
            if k > 0.0:
                phi = -np.expm1(-k * tau) / k
                gz = -g * (tau - phi) / k
            else:
                phi, gz = tau, -0.5 * g * tau * tau
            out = th[:, None, 0:3] + th[:, None, 3:6] * phi[None, :, None]
            out[..., 2] += gz
            return out
        return self._integrate(th, tau)[0]

    def _integrate(self, th: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """RK4 of BallAero from states ``th`` (N, 6|9): positions, velocities, spins at ``tau`` (M,), each (N, M, 3)."""
        n = th.shape[0]
        p = th[:, 0:3].copy()
        v = th[:, 3:6].copy()
        w = th[:, 6:9].copy() if th.shape[1] >= 9 else np.zeros((n, 3))
        aero, hmax = self.aero, self.s.rk4_step_s
        P = np.empty((n, len(tau), 3))
        V = np.empty_like(P)
        W = np.empty_like(P)
        t = 0.0
        for j, tj in enumerate(tau):
            span = tj - t
            m = max(1, math.ceil(abs(span) / hmax - 1e-9))
            h = span / m
            for _ in range(m):
                k1v = aero.acceleration(v, w)
                k1p = v
                k2v = aero.acceleration(v + 0.5 * h * k1v, w)
                k2p = v + 0.5 * h * k1v
                k3v = aero.acceleration(v + 0.5 * h * k2v, w)
                k3p = v + 0.5 * h * k2v
                k4v = aero.acceleration(v + h * k3v, w)
                k4p = v + h * k3v
                p = p + h / 6.0 * (k1p + 2 * k2p + 2 * k3p + k4p)
                v = v + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
                if aero.k_spin_1_s:
                    w = w * math.exp(-aero.k_spin_1_s * h)
            t = tj
            P[:, j], V[:, j], W[:, j] = p, v, w
        return P, V, W

    def state_at(self, theta: np.ndarray, tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity and spin (3,) each, ``tau`` s after ``theta``."""
        th = np.asarray(theta, float)
        w0 = th[6:9] if th.shape[0] >= 9 else np.zeros(3)
        if self.aero.linear_only:
            k, g = self.aero.k_lin_1_s, self.aero.g_m_s2
            p = self.positions(th, np.array([tau]))[0, 0]
            e = math.exp(-k * tau)
            v = th[3:6] * e
            v[2] -= g * (1.0 - e) / k if k > 0.0 else g * tau
            return p, v, w0
        P, V, W = self._integrate(th[None, :], np.array([tau]))
        return P[0, 0], V[0, 0], W[0, 0]

    def _time_to(self, theta: np.ndarray, axis: int, level: float, falling: bool, t_max: float) -> float | None:
        """First time (s) the flight from ``theta`` reaches ``level`` on ``axis`` (decreasing), within ``t_max``."""
        if self.aero.linear_only:
            return self._time_to_linear(theta, axis, level, t_max)
        # integrate on a 2 ms grid as far as the drag-free flight would need (x: 1.5 times), then
        # interpolate linearly in the bracket (under 0.01 mm of error at these accelerations)
        th = np.asarray(theta, float)
        vx = float(th[3])
        horizon = t_max
        if vx < 0.0:
            horizon = min(t_max, 1.5 * (th[0] - self._a) / -vx + 0.05)
        grid = np.arange(0.0, horizon + 0.002, 0.002)
        P = self.positions(th, grid)[0, :, axis]
        below = np.nonzero(P <= level)[0] if falling else np.nonzero(P >= level)[0]
        if len(below) == 0:
            return None
        j = int(below[0])
        if j == 0:
            return 0.0
        f0, f1 = P[j - 1] - level, P[j] - level
        return float(grid[j - 1] + (grid[j] - grid[j - 1]) * f0 / (f0 - f1))

    def _time_to_linear(self, theta: np.ndarray, axis: int, level: float, t_max: float) -> float | None:
        """:meth:`_time_to` in closed form (x) or by Newton from the drag-free root (z), for linear drag."""
        k, g = self.aero.k_lin_1_s, self.aero.g_m_s2
        p0, v0 = float(theta[axis]), float(theta[3 + axis])
        if axis != 2:
            if v0 >= 0.0:
                return None if p0 > level else 0.0
            phi = (level - p0) / v0
            if phi < 0.0:
                return 0.0
            if k > 0.0:
                if k * phi >= 1.0:
                    return None
                tau = -math.log1p(-k * phi) / k
            else:
                tau = phi
            return tau if tau <= t_max else None
        if p0 <= level:
            return 0.0
        disc = v0 * v0 + 2.0 * g * (p0 - level)
        if g <= 0.0 or disc < 0.0:
            return None
        tau = (v0 + math.sqrt(disc)) / g
        for _ in range(6):
            e = math.exp(-k * tau)
            phi = (1.0 - e) / k if k > 0.0 else tau
            z = p0 + v0 * phi - (g * (tau - phi) / k if k > 0.0 else 0.5 * g * tau * tau)
            vz = v0 * e - (g * (1.0 - e) / k if k > 0.0 else g * tau)
            if vz >= 0.0:
                break
            step = (z - level) / vz
            tau -= step
            if abs(step) < 1e-12:
                break
        return tau if 0.0 <= tau <= t_max else None

    def predict(self, theta: np.ndarray, t_ref: float, bounced: bool) -> tuple[np.ndarray, float, np.ndarray, float | None] | None:
        """Where and when the flight from ``theta`` at ``t_ref`` crosses x = a: (p_s, t_s, v_s, t_bounce).

        ``bounced``: the state is already after the bounce (no other bounce is predicted).
        """
        t_max = 2.0
        t_plane = self._time_to(theta, 0, self._a, True, t_max)
        if t_plane is None:
            return None
        t_b = None if bounced else self._time_to(theta, 2, self._r, True, t_plane)
        if t_b is None:
            p, v, _ = self.state_at(theta, t_plane)
            return p, t_ref + t_plane, v, None
        post = self.through_bounce(theta, t_b)
        t2 = self._time_to(post, 0, self._a, True, t_max)
        if t2 is None:
            return None
        p, v, _ = self.state_at(post, t2)
        return p, t_ref + t_b + t2, v, t_ref + t_b

    def through_bounce(self, theta: np.ndarray, t_b: float, dv: np.ndarray | None = None) -> np.ndarray:
        """The state just after the bounce at ``t_b`` s after ``theta`` (``dv`` added to the outgoing velocity)."""
        p, v, w = self.state_at(theta, t_b)
        v2, w2 = self.bounce.apply(v, w)
        if dv is not None:
            v2 = v2 + dv
        p = p.copy()
        p[2] = self._r
        return np.concatenate([p, v2, w2]) if self.spin else np.concatenate([p, v2])

    # ------------------------------------------------------------------ fitting
    def _fit(self, T: np.ndarray, Y: np.ndarray, theta0: np.ndarray, prior: tuple[np.ndarray, np.ndarray] | None,
             ) -> tuple[np.ndarray, np.ndarray]:
        """Weighted least squares (Gauss-Newton) of flights to samples ``Y`` (M, 3) at ``T`` (M,) from the reference.

        ``prior``: (mean, information matrix) on the state. Returns the state and its covariance.
        """
        ns = len(theta0)
        th = np.array(theta0, float)
        w = 1.0 / (self.sigma * self.sigma)
        iters = 1 if self.aero.linear_only else self.s.gauss_newton_iterations
        info = np.eye(ns) * 1e-12
        for _ in range(iters):
            eps = np.where(np.arange(ns) < 3, 1e-4, np.where(np.arange(ns) < 6, 1e-3, 1.0))
            batch = np.vstack([th[None, :], th[None, :] + np.diag(eps)])
            P = self.positions(batch, T)
            r = (Y - P[0]).reshape(-1)
            J = ((P[1:] - P[0][None]) / eps[:, None, None]).reshape(ns, -1).T  # (3M, ns)
            info = w * J.T @ J
            rhs = w * J.T @ r
            if prior is not None:
                mu, Lam = prior
                info = info + Lam
                rhs = rhs + Lam @ (mu - th)
            elif self.spin:
                lam = np.zeros(ns)
                lam[6:9] = 1.0 / self.s.spin_prior_std_rad_s ** 2
                info = info + np.diag(lam)
                rhs = rhs - lam * th
            try:
                step = np.linalg.solve(info, rhs)
            except np.linalg.LinAlgError:
                step = np.linalg.lstsq(info, rhs, rcond=None)[0]
            th = th + step
            if not self.aero.linear_only and np.max(np.abs(step[:6])) < 1e-7:
                break
        try:
            cov = np.linalg.inv(info)
        except np.linalg.LinAlgError:
            cov = np.linalg.pinv(info)
        return th, cov

    def _robust_fit(self, T: np.ndarray, Y: np.ndarray, theta0: np.ndarray, prior: Any,
                    keep: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`_fit` over ``keep``, setting aside the worst sample beyond the gate until none is."""
        gate = self.s.gate_sigmas * self.sigma + self.s.gate_floor_m
        keep = keep.copy()
        budget = int(self.s.max_rejected_fraction * keep.sum())
        th, cov = theta0, np.eye(len(theta0))
        for _ in range(budget + 1):
            th, cov = self._fit(T[keep], Y[keep], th, prior)
            res = np.linalg.norm(Y - self.positions(th, T)[0], axis=1)
            res[~keep] = -1.0
            worst = int(np.argmax(res))
            if res[worst] <= gate or keep.sum() <= self.s.min_samples:
                break
            keep[worst] = False
        return th, cov, keep

    def _initial(self, T: np.ndarray, Y: np.ndarray) -> np.ndarray:
        """A starting state: a parabola through the samples, robust to outliers by a median filter."""
        Ym = Y.copy()
        if len(Y) >= 3:
            Ym[1:-1] = np.median(np.stack([Y[:-2], Y[1:-1], Y[2:]]), axis=0)
        A = np.column_stack([np.ones_like(T), T, T * T])
        c = np.linalg.lstsq(A, Ym, rcond=None)[0]
        th = np.zeros(self.n_state)
        th[0:3], th[3:6] = c[0], c[1]
        return th

    # ------------------------------------------------------------------ the estimate
    def estimate(self, samples: Sequence[Any] | np.ndarray) -> Estimate | NoStrike:
        """Fit every sample and predict the crossing; never raises on bad samples."""
        try:
            n = len(samples)
            rows = [_unpack(s) for s in samples]
        except (TypeError, ValueError, IndexError) as exc:
            return NoStrike("malformed", f"a sample must be (t_s, p_m) with a 3-vector p_m: {exc}")
        if n < self.s.min_samples:
            return NoStrike("too_few_samples", f"the tracker needs {self.s.min_samples} samples, got {n}")
        D = np.asarray(rows, float)
        if not np.all(np.isfinite(D)):
            return NoStrike("non_finite", "samples hold NaN or infinity")
        D = D[np.argsort(D[:, 0], kind="stable")]
        if np.any(np.diff(D[:, 0]) <= 0.0):
            return NoStrike("bad_time_step", "two samples carry the same time stamp")
        t_ref = float(D[0, 0])
        T, Y = D[:, 0] - t_ref, D[:, 1:4]
        # the bounce, if the samples already show it: the lowest (median-filtered) point with clearly higher ones after
        zf = Y[:, 2].copy()
        if n >= 3:
            zf[1:-1] = np.median(np.stack([Y[:-2, 2], Y[1:-1, 2], Y[2:, 2]]), axis=0)
        i_min = int(np.argmin(zf))
        rise = 10 * self.sigma + 0.005
        seen_bounce = (i_min < n - self.s.min_post_samples and zf[i_min] < self._r + 0.05 + 5 * self.sigma
                       and float(np.max(zf[i_min + 1:])) > zf[i_min] + rise)
        pre = T < T[i_min] if seen_bounce else np.ones(n, bool)
        if pre.sum() < self.s.min_samples:
            return NoStrike("too_few_samples", f"only {int(pre.sum())} samples before the bounce")
        th, cov, keep = self._robust_fit(T, Y, self._initial(T[pre], Y[pre]), None, pre)
        if th[3] >= 0.0:
            return NoStrike("moving_away", f"fitted v_x = {th[3]:.4g} m/s: the ball does not come toward the robot")
        if th[0] <= self._a:
            return NoStrike("past_plane", f"the first sample is at x = {th[0]:.4g} m, not beyond the plane x = {self._a} m")
        pred = self.predict(th, t_ref, False)
        if pred is None:
            return NoStrike("past_plane", "the fitted flight does not reach the striking plane")
        p_s, t_s, v_s, t_b = pred
        n_rej = int(pre.sum() - keep.sum())
        bounced_state: tuple[np.ndarray, np.ndarray, float] | None = None
        if t_b is not None:
            post = T > (t_b - t_ref) + self.s.bounce_guard_s
            if seen_bounce:
                post &= ~pre
            if post.sum() >= self.s.min_post_samples:
                tb = t_b - t_ref
                mu = self.through_bounce(th, tb)
                Jb = self._jac(lambda x: self.through_bounce(x, tb), th)
                Q = np.zeros((self.n_state, self.n_state))
                Q[3:6, 3:6] = np.eye(3) * self.s.bounce_velocity_std_m_s ** 2
                Q[0:3, 0:3] = np.eye(3) * (2 * self.sigma + self.s.bounce_position_std_m) ** 2
                if self.spin:
                    Q[6:9, 6:9] = np.eye(3) * self.s.spin_prior_std_rad_s ** 2
                Sb = Jb @ cov @ Jb.T + Q
                Lam = np.linalg.inv(Sb)
                th2, cov2, keep2 = self._robust_fit(T - tb, Y, mu, (mu, Lam), post)
                n_rej += int(post.sum() - keep2.sum())
                pred2 = self.predict(th2, t_ref + tb, True)
                if pred2 is not None:
                    p_s, t_s, v_s, _ = pred2
                    bounced_state = (th2, cov2, t_ref + tb)
        used_residual = False
        dlt = np.zeros(3)
        dts = 0.0
        if bounced_state is not None:
            th_u, cov_u, t_u = bounced_state
            Jp = self._jac(lambda x: self._crossing(x, t_u, True), th_u)
            S = Jp @ cov_u @ Jp.T
        else:
            Jp = self._jac(lambda x: self._crossing(x, t_ref, False), th)
            S = Jp @ cov @ Jp.T
            if t_b is not None:  # the bounce model's own error
                tb = t_b - t_ref
                Jv = self._jac(lambda dv: self._crossing(self.through_bounce(th, tb, dv[:3]), t_b, True), np.zeros(3))
                S = S + Jv @ Jv.T * self.s.bounce_velocity_std_m_s ** 2
            if self.mlp is not None:
                res = self._residual(th, t_ref)
                if res is not None:
                    ys, zs, ts, dy, dz, dts = res
                    dlt = np.array([0.0, ys - p_s[1], zs - p_s[2]])
                    p_s = np.array([self._a, ys, zs])
                    t_s = ts
                    used_residual = True
                    Jr = self._jac(lambda x: np.array(self._residual(x, t_ref) or (np.nan,) * 6)[:3], th)
                    S = Jr @ cov @ Jr.T
        std = np.sqrt(np.maximum(np.diag(S), 0.0))
        y_lo, y_hi, z_lo, z_hi = self._window
        if not (y_lo <= p_s[1] <= y_hi and z_lo <= p_s[2] <= z_hi):
            return NoStrike("outside_window", f"predicted p_s = ({p_s[1]:.4f}, {p_s[2]:.4f}) (y, z) m is outside the strike "
                                              f"window y [{y_lo}, {y_hi}], z [{z_lo}, {z_hi}]")
        # v0 as the paper's estimator gives it (the strike planner learnt on it): the fitted velocity
        # half a frame after the first sample, where the finite difference of eq. 1 sits
        _, v0, _ = self.state_at(th, 0.5 * self.frame_s)
        p0 = th[0:3].copy()
        p_s = np.array([self._a, p_s[1], p_s[2]])
        return Estimate(
            p_s_m=p_s, t_s=float(t_s), v0_m_s=v0, p0_m=p0, p_k_m=p_s - dlt, t_k=float(t_s - dts), delta_m=dlt,
            delta_t_s=float(dts), t_data_s=float(D[-1, 0]), used_residual=used_residual,
            p_s_std_m=np.array([0.0, std[0], std[1]]), t_s_std_s=float(std[2]), v_s_m_s=np.asarray(v_s, float),
            n_samples=int(n - n_rej), n_rejected=n_rej, method="tracking",
        )

    def _crossing(self, theta: np.ndarray, t_ref: float, bounced: bool) -> np.ndarray:
        """(y_s, z_s, t_s) of the flight from ``theta``, for the uncertainty's Jacobian."""
        pr = self.predict(theta, t_ref, bounced)
        if pr is None:
            return np.full(3, np.nan)
        return np.array([pr[0][1], pr[0][2], pr[1]])

    def _residual(self, th: np.ndarray, t_ref: float) -> tuple[float, float, float, float, float, float] | None:
        """The paper's prior + residual on the fitted positions at the first two frame times: (y_s, z_s, t_s, δy, δz, δt)."""
        assert self.mlp is not None
        P = self.positions(th, np.array([0.0, self.frame_s]))[0]
        (x0, y0, z0), (x1, y1, z1) = P[0], P[1]
        bx, by, bz = self._base
        pr = prior_scalar(0.0, x0, y0, z0, self.frame_s, x1, y1, z1, self._a, self.aero.g_m_s2, self._r, bx, by, bz)
        if pr is None:
            return None
        vx, vy, vz, d, yk, zk, tk, _, _ = pr
        dy, dz, dts = self.mlp.predict_one(np.array((x0, y0, z0, vx, vy, vz, d, self._a, yk, zk, 1.0)))
        return yk + dy, zk + dz, t_ref + tk + dts, dy, dz, dts

    @staticmethod
    def _jac(f: Any, x: np.ndarray) -> np.ndarray:
        """Forward-difference Jacobian of ``f`` at ``x`` (steps 0.1 mm, 1 mm/s, 1 rad/s by component)."""
        x = np.asarray(x, float)
        f0 = np.asarray(f(x), float)
        J = np.empty((len(f0), len(x)))
        for i in range(len(x)):
            h = 1e-4 if i < 3 else (1e-3 if i < 6 else 1.0)
            xi = x.copy()
            xi[i] += h
            J[:, i] = (np.asarray(f(xi), float) - f0) / h
        return np.nan_to_num(J)
