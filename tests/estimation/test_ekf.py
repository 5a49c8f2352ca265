"""The spin EKF: its compiled flight and bounce against BallAero / TableBounce, and the filter on spinning flights."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ttrobot.config import Config, load_config, replace
from ttrobot.estimation import _ekf_kernel as K
from ttrobot.estimation.ekf import EKFSettings, SpinEKF, _FlownLater, _made, _start_fit_reference
from ttrobot.estimation.estimator import Estimate
from ttrobot.physics.bounce import TableBounce
from ttrobot.physics.forces import BallAero

RATE = 240.0


@pytest.fixture(scope="module")
def lab() -> Config:
    return load_config("configs/lab.toml")


def _camera(cfg: Config, sigma: float) -> Config:
    return replace(cfg, camera=dataclasses.replace(cfg.camera, noise_std_m=sigma))


def _flight(cfg: Config, x0: np.ndarray, t: np.ndarray, spin: list | None = None) -> tuple[np.ndarray, np.ndarray, float]:
    """BallAero integrated by scipy (rtol 1e-10) with TableBounce at z = r: positions at ``t``, crossing (p, t);
    the spin at the crossing appended to ``spin`` when given."""
    aero, tb, r, a = BallAero.from_config(cfg), TableBounce.from_config(cfg), cfg.ball.radius_m, cfg.strike_window.plane_x_m

    def f(_t: float, x: np.ndarray) -> np.ndarray:
        return np.concatenate([x[3:6], aero.acceleration(x[3:6], x[6:9]), aero.spin_rate(x[6:9])])

    def ground(_t: float, x: np.ndarray) -> float:
        return x[2] - r

    def plane(_t: float, x: np.ndarray) -> float:
        return x[0] - a

    ground.terminal = plane.terminal = True  # type: ignore[attr-defined]
    ground.direction = -1  # type: ignore[attr-defined]
    s1 = solve_ivp(f, (0, 2), x0, rtol=1e-10, atol=1e-12, events=ground, dense_output=True)
    tb_s = float(s1.t_events[0][0])
    xb = s1.y_events[0][0].copy()
    v2, w2 = tb.apply(xb[3:6], xb[6:9])
    s2 = solve_ivp(f, (tb_s, 3), np.r_[xb[0:3], v2, w2], rtol=1e-10, atol=1e-12, events=plane, dense_output=True)
    P = np.array([s1.sol(x)[:3] if x < tb_s else s2.sol(x)[:3] for x in t])
    if spin is not None:
        spin.append(s2.y_events[0][0][6:9].copy())
    return P, s2.y_events[0][0][:3], float(s2.t_events[0][0])


# a topspin ball with some sidespin, as the lab's launcher throws them (rad/s)
X0 = np.r_[2.70, 0.75, 0.55, -5.8, 0.1, 0.3, 0.0, -250.0, 80.0]


def _noisy(t: np.ndarray, P: np.ndarray, seed: int) -> list[tuple[float, np.ndarray]]:
    """Camera samples (t, p) of the flight ``P`` at times ``t`` with 2 mm of noise per axis, drawn from ``seed``."""
    rng = np.random.default_rng(seed)
    return [(float(x), p + rng.normal(0, 0.002, 3)) for x, p in zip(t, P)]


def test_compiled_flight_and_bounce_are_ballaero_and_tablebounce(lab: Config) -> None:
    ekf = SpinEKF(lab)
    aero = BallAero.from_config(lab)

    def f(_t: float, x: np.ndarray) -> np.ndarray:
        return np.concatenate([x[3:6], aero.acceleration(x[3:6], x[6:9]), aero.spin_rate(x[6:9])])

    ref = solve_ivp(f, (0, 0.3), X0, rtol=1e-11, atol=1e-13).y[:, -1]
    # RK4 at 1/480 s over 0.3 s: within 1 µm of scipy (the estimator's own step; the camera's noise is 2 mm)
    assert np.max(np.abs(K.flow(X0, 0.3, 1 / 480, ekf.prm)[:6] - ref[:6])) < 1e-6
    rng = np.random.default_rng(0)
    tb = TableBounce.from_config(lab)
    for _ in range(20):
        x = np.r_[0.0, 0.0, lab.ball.radius_m, rng.uniform(-7, -3), rng.uniform(-1, 1), rng.uniform(-4, -1),
                  rng.uniform(-300, 300, 3)]
        v2, w2 = tb.apply(x[3:6], x[6:9])
        y = K.bounce(x, ekf.prm)
        assert np.allclose(y[3:6], v2, atol=1e-12) and np.allclose(y[6:9], w2, atol=1e-9)  # the same law, same arithmetic


def test_spinning_flight_through_the_bounce_at_2_mm(lab: Config) -> None:
    c = _camera(lab, 0.002)
    t = np.arange(int(0.6 * RATE)) / RATE
    w_true: list = []
    P, p_s, t_s = _flight(c, X0, t, w_true)
    rng = np.random.default_rng(1)
    pre, post, spin = [], [], []
    for _ in range(8):
        S = [(float(x), p + rng.normal(0, 0.002, 3)) for x, p in zip(t, P) if x < t_s - 0.05]
        e = SpinEKF(c).estimate(S)
        assert e.ok
        post.append(np.linalg.norm(e.p_s_m[1:] - p_s[1:]))
        spin.append(np.abs(e.w_s_rad_s - w_true[0]))
        assert abs(e.t_s - t_s) < 0.002  # 2 ms: the residual's own bar for t_s
        e1 = SpinEKF(c).estimate([s for s in S if s[0] < 0.12])
        assert e1.ok
        pre.append(np.linalg.norm(e1.p_s_m[1:] - p_s[1:]) / max(float(np.max(e1.p_s_std_m)), 1e-9))
    # 50 ms before the plane, with ~35 post-bounce samples: within the 5 mm aim of issue 12
    assert np.median(post) < 0.003
    # the spin at the plane (what the aim planner's spin features read), carried through the bounce: its top/back
    # and side parts within 15 rad/s, median of 8 (measured 0.7 / 3.8 rad/s; the ball's -231 / 80 rad/s here, the
    # launcher prior's spread 181 / 73 rad/s: a filter that learnt nothing would be off by ~100)
    err = np.median(np.asarray(spin), axis=0)
    assert err[1] < 15.0 and err[2] < 15.0, (err, w_true[0])
    # early (29 samples, before the bounce) the error is what its uncertainty says (under 3 sigma in 7 of 8)
    assert np.sum(np.asarray(pre) < 3.0) >= 7


def test_spin_is_learnt_from_the_flight(lab: Config) -> None:
    c = _camera(lab, 0.001)
    t = np.arange(50) / RATE  # 0.2 s, before the bounce
    P, _, _ = _flight(c, X0, t)
    rng = np.random.default_rng(2)
    ekf = SpinEKF(c)
    assert ekf.estimate([(float(x), p + rng.normal(0, 0.001, 3)) for x, p in zip(t, P)]).ok
    # the spin across the flight (y: top/back, z: side) from the Magnus curve: within 25% of the truth,
    # where the prior (the launcher's range) says 0 +- 181 / 73 rad/s
    assert abs(ekf.spin_rad_s[1] - X0[7]) < 0.25 * abs(X0[7])
    assert abs(ekf.spin_rad_s[2] - X0[8]) < 0.25 * abs(X0[8])


def test_outliers_and_drops(lab: Config) -> None:
    c = _camera(lab, 0.001)
    t = np.arange(60) / RATE
    P, _, _ = _flight(c, X0, t)
    rng = np.random.default_rng(3)
    keep = rng.random(len(t)) > 0.2  # 20% of the frames dropped
    S = [(float(x), p + rng.normal(0, 0.001, 3)) for x, p, k in zip(t, P, keep) if k]
    clean = SpinEKF(c).estimate(S)
    S[12] = (S[12][0], S[12][1] + np.array([0.0, 0.3, -0.2]))  # wrong detections 20-36 cm off
    S[30] = (S[30][0], S[30][1] + np.array([0.2, 0.0, 0.0]))
    bad = SpinEKF(c).estimate(S)
    assert bad.ok and clean.ok and bad.n_rejected >= 2
    # without the two outliers the filter is the clean one (0.5 mm: a gated sample changes nothing)
    assert np.linalg.norm(bad.p_s_m - clean.p_s_m) < 0.0005


@pytest.mark.parametrize("first_wrong", [0, 1])
def test_a_wrong_detection_among_the_first_samples_does_not_throw_the_start(lab: Config, first_wrong: int) -> None:
    """The start fits the first samples: a wrong detection there (the lab camera's 0.5%, 5-50 cm off) is set aside
    (measured before: at sample 0 it put v_x at +11 m/s and 14 good samples were set aside)."""
    c = _camera(lab, 0.002)
    t = np.arange(40) / RATE
    P, _, _ = _flight(c, X0, t)
    S = _noisy(t, P, 5)
    clean = SpinEKF(c).estimate(S)
    dropped = SpinEKF(c).estimate(S[:first_wrong] + S[first_wrong + 1:])  # that frame lost instead
    S[first_wrong] = (S[first_wrong][0], S[first_wrong][1] + np.array([0.0, -0.25, 0.3]))
    bad = SpinEKF(c).estimate(S)
    assert clean.ok and dropped.ok and bad.ok
    assert bad.n_rejected == clean.n_rejected + 1  # that one sample, no good one
    # as if the frame were lost (within 1 mm), where the filter's own std is centimetres this early
    assert np.linalg.norm(bad.p_s_m - dropped.p_s_m) < 0.001 < float(np.max(bad.p_s_std_m))


def test_incremental_is_the_same_as_from_scratch(lab: Config) -> None:
    c = _camera(lab, 0.002)
    t = np.arange(90) / RATE
    P, _, _ = _flight(c, X0, t)
    S = _noisy(t, P, 4)
    ekf = SpinEKF(c)
    for k in range(8, len(S)):
        inc = ekf.estimate(S[:k])
    fresh = SpinEKF(c).estimate(S)
    inc = ekf.estimate(S)
    assert inc.ok and fresh.ok
    assert np.array_equal(inc.p_s_m, fresh.p_s_m) and inc.t_s == fresh.t_s  # bit for bit: a pure function of the samples
    # another throw's samples start it again
    other = [(s[0], s[1] + np.array([0.0, 0.1, 0.0])) for s in S[:40]]
    assert np.array_equal(ekf.estimate(other).p_s_m, SpinEKF(c).estimate(other).p_s_m)


def _cov_step_dense(P: np.ndarray, x: np.ndarray, h: float, prm: np.ndarray, qa: float, qw: float) -> np.ndarray:
    """The covariance step with the full 9 x 9 products, summed in the same order as the kernel's (plain floats: the
    same IEEE operations)."""
    A, n = K._jac_f(x, prm).tolist(), K.N
    Phi = [[A[i][j] * h + 0.5 * h * h * sum_in_order(A[i][k] * A[k][j] for k in range(n)) for j in range(n)] for i in range(n)]
    for i in range(n):
        Phi[i][i] += 1.0
    Pl = P.tolist()
    T = [[sum_in_order(Phi[i][k] * Pl[k][j] for k in range(n)) for j in range(n)] for i in range(n)]
    Pn = np.array([[sum_in_order(T[min(i, j)][k] * Phi[max(i, j)][k] for k in range(n)) for j in range(n)] for i in range(n)])
    K._add_noise(Pn, h, qa, qw)
    return Pn


def sum_in_order(terms: object) -> float:
    """0.0 plus each term in turn (as the kernel's loops add them; ``sum`` starts from the int 0)."""
    acc = 0.0
    for t in terms:  # type: ignore[attr-defined]
        acc += t
    return acc


@pytest.mark.parametrize("world", ["paper", "lab"])
def test_the_covariance_step_skips_only_exact_zeros(world: str, cfg: Config, lab: Config) -> None:
    """``_cov_step`` (its products over the terms that can be nonzero) is the full products' bit for bit."""
    prm = SpinEKF(cfg if world == "paper" else lab).prm
    rng = np.random.default_rng(7)
    for _ in range(60):
        x = np.r_[rng.uniform(0.3, 2.7, 3), rng.normal(-5.0, 2.0, 3), rng.normal(0.0, 100.0, 3)]
        M = rng.normal(size=(9, 9))
        P = M @ M.T
        h = float(rng.choice([1 / 120, 1 / 480, rng.uniform(-0.01, 0.01)]))
        a, b = K._cov_step(P, x, h, prm, 4e-4, 1.0), _cov_step_dense(P, x, h, prm, 4e-4, 1.0)
        assert np.array_equal(a, b) and np.array_equal(np.signbit(a), np.signbit(b))


def test_without_the_spread_the_same_estimate(lab: Config) -> None:
    """``spread=False`` (the agent's corrections) leaves the covariance to the plane out and nothing else: the same floats
    before and after the bounce, whose pre-bounce flows are kept between calls (and made anew for another throw)."""
    c = _camera(lab, 0.002)
    t = np.arange(90) / RATE
    P, _, _ = _flight(c, X0, t)
    S = _noisy(t, P, 6)
    lean, full = SpinEKF(c), SpinEKF(c)
    fields = ("p_s_m", "t_s", "v0_m_s", "p0_m", "v_s_m_s", "w_s_rad_s", "n_samples", "n_rejected")
    for k in (12, 30, 60, 75, 90):  # the bounce is at ~0.2 s (sample ~48)
        a, b = lean.estimate(S[:k], spread=False), full.estimate(S[:k])
        assert a.ok and b.ok and a.p_s_std_m is None and a.t_s_std_s is None and b.p_s_std_m is not None
        for f in fields:
            assert np.array_equal(getattr(a, f), getattr(b, f)), f
        fresh = SpinEKF(c).estimate(S[:k])
        assert np.array_equal(b.p0_m, fresh.p0_m) and np.array_equal(b.v0_m_s, fresh.v0_m_s)


@pytest.mark.parametrize("bad,reason", [([], "too_few_samples"), ([(0.0, [1, 2])] * 10, "malformed"),
                                        ([(0.0, [np.nan, 0, 0])] * 10, "non_finite"),
                                        ([(0.0, [2.0, 0.7, 0.3])] * 10, "bad_time_step")])
def test_bad_input_is_a_typed_no_strike(lab: Config, bad: list, reason: str) -> None:
    r = SpinEKF(lab).estimate(bad)
    assert not r.ok and r.reason == reason


def test_paper_world_holds_spin_at_zero(cfg: Config) -> None:
    """No lift: the spin cannot be seen in flight, so it is not a free state (the paper's bounce then stays exact)."""
    ekf = SpinEKF(_camera(cfg, 0.002))
    t = np.arange(40) / RATE
    x0 = X0.copy()
    x0[6:9] = 0.0
    P, p_s, _ = _flight(cfg, x0, t)
    rng = np.random.default_rng(5)
    assert ekf.estimate([(float(x), p + rng.normal(0, 0.002, 3)) for x, p in zip(t, P)]).ok
    assert np.all(ekf.spin_rad_s == 0.0)


def test_the_lift_free_block_is_the_whole_steps(cfg: Config) -> None:
    """Without lift the prediction carries the (p, v) block of the covariance only (``_cov_step_into`` with ``nc`` 6,
    written out; 3, by axis, without quadratic drag): the same floats as the whole 9 x 9 steps (bit for bit, signs of
    zero too), before and after the bounce, with and without quadratic drag; a covariance whose spin block is not zero
    before the bounce is carried whole."""
    ekf = SpinEKF(_camera(cfg, 0.002))
    rng = np.random.default_rng(11)
    for k_drag in (0.0, 0.08):
        prm = ekf.prm.copy()
        prm[2] = k_drag
        for _ in range(12):
            M = rng.normal(size=(9, 9)) * 0.01
            P = M @ M.T
            P[6:, :] = P[:, 6:] = 0.0
            for z, vz, bounced in ((0.35, 0.5, False), (0.12, -2.0, False), (0.1, 1.5, True)):
                x = np.r_[rng.uniform(1.8, 2.6), rng.uniform(0.5, 1.0), z, rng.uniform(-7, -4), rng.normal(0, 0.3), vz,
                          0.0, 0.0, 0.0]
                args = (x, P, ekf._a, bounced, ekf.s.predict_step_s, ekf.s.horizon_s, prm, ekf.s.accel_noise_m2_s3,
                        0.0, ekf.Qb, True)
                assert K._carried_block(P, prm, bounced) == (3 if k_drag == 0.0 else 6)
                a, b = K.predict(*args), K.predict(*args, 9)
                assert a[0] == 1.0 and a.tobytes() == b.tobytes()
                whole = K._cov_step(P, x, 1 / 120, prm, 4e-4, 0.0)[:6, :6]
                for nc in (6, 3) if k_drag == 0.0 else (6,):
                    blk = P.copy()
                    K._cov_step_into(blk, x, 1 / 120, prm, 4e-4, 0.0, blk, np.empty((3, 9, 9)), nc)
                    assert blk[:6, :6].tobytes() == whole.tobytes(), nc
        P[8, 8] = 1.0
        assert K._carried_block(P, prm, False) == 9 and K._carried_block(P, prm, True) in (3, 6)
    lab_prm = SpinEKF(load_config("configs/lab.toml")).prm
    assert K._carried_block(np.zeros((9, 9)), lab_prm, True) == 9  # lift: the spin moves the flight


def test_p0_and_v0_flown_when_read_are_those_flown_at_once(lab: Config) -> None:
    """Before the bounce an estimate's ``p0_m`` and ``v0_m_s`` are flown when first read, from the filter's state of
    that estimate (not of a later one): the same floats as a fresh filter's, read at once; a pickle or
    ``dataclasses.replace`` of it holds them."""
    import pickle  # noqa: PLC0415

    c = _camera(lab, 0.002)
    t = np.arange(40) / RATE
    P, _, _ = _flight(c, X0, t)
    S = _noisy(t, P, 8)
    ekf = SpinEKF(c)
    early = ekf.estimate(S[:20], spread=False)
    kept = ekf.estimate(S[:25], spread=False)
    ekf.estimate(S[:40])  # the filter moves on before the two are read
    for est, k in ((early, 20), (kept, 25)):
        fresh = SpinEKF(c).estimate(S[:k], spread=False)
        assert fresh.ok and np.array_equal(est.p0_m, fresh.p0_m) and np.array_equal(est.v0_m_s, fresh.v0_m_s)
    again = SpinEKF(c).estimate(S[:20])
    for copy in (pickle.loads(pickle.dumps(again)), dataclasses.replace(again, t_k=0.0)):
        assert np.array_equal(copy.v0_m_s, early.v0_m_s) and np.array_equal(copy.p0_m, early.p0_m)
    with pytest.raises(ValueError):
        early.v0_m_s[0] = 0.0  # read-only: the estimate is frozen, its vectors too


def test_a_continuation_with_bad_new_rows_is_answered_as_from_scratch(lab: Config) -> None:
    """The filter checks only the rows it has not filtered: new rows out of order are filtered again in order (the
    same floats as a fresh filter on the sorted samples), a non-finite one is refused, a repeated time stamp too."""
    c = _camera(lab, 0.002)
    t = np.arange(30) / RATE
    P, _, _ = _flight(c, X0, t)
    S = [(float(x), p) for x, p in zip(t, P)]
    for tail, reason in (([S[21], S[20]], None), ([S[20], (S[21][0], np.array([np.nan, 0.0, 0.0]))], "non_finite"),
                         ([S[20], S[21], S[21]], "bad_time_step")):
        ekf = SpinEKF(c)
        assert ekf.estimate(S[:20]).ok
        got = ekf.estimate(S[:20] + tail)
        if reason is not None:
            assert not got.ok and got.reason == reason
            continue
        fresh = SpinEKF(c).estimate(S[:22])
        assert got.ok and np.array_equal(got.p_s_m, fresh.p_s_m) and got.t_s == fresh.t_s
        assert np.array_equal(got.v0_m_s, fresh.v0_m_s)


def test_the_compiled_start_is_the_numpy_fit() -> None:
    """``start_fit`` (one compiled call) against its numpy reference on throws with wrong detections, far off and near
    the gate (whose refits set aside the worst sample): the same samples set aside every time, p to 1e-12 m and v to
    1e-11 m/s (measured: 1e-13 m and 1.4e-12 m/s at most; its fits by QR, numpy's by LAPACK's SVD; the t^2 term, which
    the filter does not read, to 1e-9)."""
    rng = np.random.default_rng(21)
    rejected = 0
    for i in range(1200):
        near = i % 2 == 1  # 2 mm of noise, wrong detections 4 mm off, the gate at 4 mm
        n = int(rng.choice([8, 8, 6, 10, 5, 4]))
        T = np.cumsum(rng.uniform(1 / 300, 1 / 100, n + 2)) + rng.uniform(0.0, 2.0)
        t = T - T[0]
        Y = np.column_stack([2.7 - 5.8 * t, 0.7 + 0.3 * t, 0.5 + t - 4.9 * t * t])
        Y += rng.normal(0.0, 2e-3 if near else float(rng.choice([0.0, 3e-4, 2e-3])), Y.shape)
        for _ in range(int(rng.integers(0, 6))):  # up to 5: the refits' floor of 4 kept samples met
            Y[rng.integers(n + 2)] += rng.normal(0.0, 0.004 if near else float(rng.choice([0.01, 0.05])), 3)
        gate = 0.004 if near else float(rng.choice([0.004, 0.0058, 0.016]))
        (c, keep), (c_ref, keep_ref) = K.start_fit(T, Y, n, gate), _start_fit_reference(T, Y, n, gate)
        assert np.array_equal(keep, keep_ref)
        np.testing.assert_allclose(c[0], c_ref[0], rtol=0.0, atol=1e-12)
        np.testing.assert_allclose(c[1], c_ref[1], rtol=0.0, atol=1e-11)
        np.testing.assert_allclose(c[2], c_ref[2], rtol=0.0, atol=1e-9)
        rejected += int(n - keep.sum())
    assert rejected > 300  # the gate and the worst-sample steps were exercised


def test_the_fit_is_lstsq() -> None:
    """The start's least squares (Householder QR) is numpy's ``lstsq`` to 1e-13 on the start's systems (4-10 rows of
    1, t, t^2 over 40 ms), and on ill-scaled ones."""
    rng = np.random.default_rng(22)
    for scale in (1.0, 1.0 / 240.0, 50.0):
        for _ in range(200):
            m = int(rng.integers(3, 11))
            t = np.sort(rng.uniform(0.0, 10.0 * scale, m)) + np.arange(m) * 1e-3 * scale
            A = np.column_stack([np.ones(m), t, t * t])
            B = rng.normal(size=(m, 3))
            keep = np.ones(m, bool)
            want = np.linalg.lstsq(A, B, rcond=None)[0]
            np.testing.assert_allclose(K._fit_rows(A, B, keep), want, rtol=1e-9, atol=1e-13 * np.abs(want).max())


def _same_sums(got: np.ndarray, ref: np.ndarray) -> None:
    """The loops' sums are BLAS's to its last bits where BLAS fuses its multiply-adds in the same order (this machine's
    OpenBLAS: checked when the branch was built, and by same-seed runs); a BLAS without FMA kernels rounds otherwise, so
    the test holds them to the rounding of a 9-term sum (an error in a term or an index is orders beyond it)."""
    scale = float(np.max(np.abs(ref)))
    np.testing.assert_allclose(got, ref, rtol=0.0, atol=1e-13 * scale)


def test_the_update_without_blas_is_the_blas_products() -> None:
    """The filter's gain and covariance update in loops are numba's ``@`` (OpenBLAS) to its rounding (bit for bit on
    this machine): each sum fused in its order, the symmetric part as ``0.5 * (P + P.T)``; the prediction's G P G^T
    too."""
    rng = np.random.default_rng(23)
    G, Q = np.empty((9, 3)), np.empty((9, 9))
    for _ in range(300):
        M = rng.normal(size=(9, 9)) * np.exp(rng.normal(0.0, 2.0, 9))[:, None]
        P = M @ M.T
        Si = np.linalg.inv(P[:3, :3] + np.eye(3) * 1e-6)
        G_ref, P_ref = K._update_reference(P, Si)
        K._gain_into(P, Si, G)
        K._update_into(P, G, Q)
        _same_sums(G, G_ref)
        _same_sums(P, P_ref)
    C, W = np.empty((3, 3)), np.empty((3, 9))
    for i in range(300):  # the crossing's covariance of (y, z, t): G P G^T, G's zeros as the prediction's
        M = rng.normal(size=(9, 9)) * np.exp(rng.normal(0.0, 2.0, 9))[:, None]
        P = M @ M.T
        if i % 2:
            P[6:, :] = P[:, 6:] = 0.0
        vx, vy, vz = -rng.uniform(3.0, 8.0), rng.normal(), rng.normal()
        Gm = np.zeros((3, 9))
        Gm[0, 1] = Gm[1, 2] = 1.0
        Gm[0, 0], Gm[1, 0], Gm[2, 0] = -vy / vx, -vz / vx, -1.0 / vx
        K._project_into(Gm, P, C, W)
        _same_sums(C, K._project_reference(Gm, P))


def test_rows_kept_before_the_start_are_those_read_at_once(lab: Config) -> None:
    """The calls with too few samples keep their rows, so the first estimate reads only its new sample: the same
    floats as a filter given all the samples at once; a bad sample among the kept ones or the new one is still a typed
    refusal, and another throw's samples start afresh."""
    c = _camera(lab, 0.002)
    t = np.arange(30) / RATE
    P, _, _ = _flight(c, X0, t)
    S = _noisy(t, P, 12)
    ekf = SpinEKF(c)
    for k in range(1, 8):
        assert ekf.estimate(S[:k]).reason == "too_few_samples"
    for k in (8, 9, 14):
        got, fresh = ekf.estimate(S[:k]), SpinEKF(c).estimate(S[:k])
        assert got.ok and got.p_s_m.tobytes() == fresh.p_s_m.tobytes() and got.t_s == fresh.t_s
        assert got.v0_m_s.tobytes() == fresh.v0_m_s.tobytes() and got.p_s_std_m.tobytes() == fresh.p_s_std_m.tobytes()
    nan = (S[7][0], np.array([np.nan, 0.0, 0.0]))
    for tail, reason in (([nan], "non_finite"), ([(S[7][0], [1.0, 2.0])], "malformed"), ([S[6]], "bad_time_step"),
                         ([(S[5][0], S[7][1])], "bad_time_step")):
        ekf = SpinEKF(c)
        for k in range(1, 8):
            ekf.estimate(S[:k])
        got = ekf.estimate(S[:7] + tail)
        assert not got.ok and got.reason == reason, (tail, got)
    ekf = SpinEKF(c)
    for k in range(1, 8):
        ekf.estimate(S[:k])
    swapped = S[:6] + [S[7], S[6]] + S[8:12]  # out of order: filtered again in order
    assert ekf.estimate(swapped).p_s_m.tobytes() == SpinEKF(c).estimate(S[:12]).p_s_m.tobytes()
    other = [(s[0] + 5.0, s[1] + np.array([0.0, 0.1, 0.0])) for s in S[:10]]
    assert ekf.estimate(other).p_s_m.tobytes() == SpinEKF(c).estimate(other).p_s_m.tobytes()


def test_the_start_needs_three_samples() -> None:
    with pytest.raises(ValueError):
        EKFSettings(min_samples=2)


def test_an_estimate_set_slot_by_slot_is_the_dataclass_s() -> None:
    """``_made`` (the filter's estimates, each field's slot set) gives what ``Estimate(...)`` gives, field by field, and
    a ``_FlownLater`` whose p0 and v0 are flown when read; Estimate has no ``__post_init__`` that it would skip."""
    assert not hasattr(Estimate, "__post_init__")
    v = np.arange(3.0)
    values = (v, 1.0, v + 1, v + 2, v + 3, 1.5, v * 0, 0.0, 0.9, False, v + 4, 0.01, v + 5, v + 6, 12, 1, "tracking")
    names = [f.name for f in dataclasses.fields(Estimate)]
    made, init = _made(Estimate, values), Estimate(*values)
    assert type(made) is Estimate and all(getattr(made, k) is getattr(init, k) for k in names)
    x = np.r_[2.7, 0.7, 0.5, -5.8, 0.1, 1.0, 0.0, 0.0, 0.0]
    prm = SpinEKF(load_config(None)).prm
    lazy = _made(_FlownLater, values, (x, -0.05, 1 / 480, 1 / 480, prm))
    assert isinstance(lazy, _FlownLater) and lazy.t_s == 1.0 and lazy.n_rejected == 1
    x0 = K.flow(x, -0.05, 1 / 480, prm)
    assert lazy.p0_m.tobytes() == x0[0:3].tobytes() and lazy.v0_m_s.tobytes() == K.flow(x0, 1 / 480, 1 / 480, prm)[3:6].tobytes()
