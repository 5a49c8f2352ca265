"""The aim planner: its landing model learns a known forward map, its search inverts it, bad input and foreign cards are refused."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from ttrobot.config import Config
from ttrobot.data.strike import COLUMNS, strike_table, write_table
from ttrobot.errors import ModelError, Refusal
from ttrobot.strike.aim import CARD_FILE, AimPlanner
from ttrobot.strike.striker import truth_source


def true_landing(v0: np.ndarray, ps: np.ndarray, a: np.ndarray) -> np.ndarray:
    """A smooth made-up forward map: yaw moves the landing sideways, tilt and J4 its length."""
    yaw, tilt, w4, w5 = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    x = 2.0 + 0.12 * (w4 - 13.0) - 1.5 * tilt + 0.05 * v0[..., 2]
    y = ps[..., 1] + 1.4 * yaw + 0.03 * w5 + 0.2 * v0[..., 1]
    return np.stack([x, y], axis=-1)


def aim_rows(cfg: Config, n: int, seed: int) -> list[dict]:
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(n):
        row = {c: float("nan") for c in COLUMNS}
        v0 = rng.uniform([-6.0, -0.35, -0.1], [-5.5, 0.35, 0.35])
        ps = np.array([cfg.strike_window.plane_x_m, rng.uniform(0.5, 1.0), rng.uniform(0.15, 0.30)])
        a = rng.uniform([-0.5, -0.35, 10.5, -5.0], [0.5, 0.35, 15.5, 3.0])
        pl = true_landing(v0, ps, a)
        row.update({"throw": i, "throw_seed": i, "status": "ok", "contact": True, "net": False, "landing_kind": "table",
                    "on_opponent_half": True, "off_table": False, "omega_limited": False, "guard_tripped": False,
                    "paddle_contacts": 1, "violations": 0, "end_reason": "landed", "hand": "forehand",
                    "aim_yaw_rad": float(a[0]), "aim_tilt_rad": float(a[1]), "z_net_m": 0.3 + 0.05 * float(a[2] - 13.0)})
        for ax, k in zip("xyz", range(3)):
            row[f"v0_{ax}_m_s"], row[f"ps_{ax}_m"] = float(v0[k]), float(ps[k])
        row["pL_x_m"], row["pL_y_m"] = float(pl[0]), float(pl[1])
        # the first camera sample, where the physics prior's flight starts (any ball that reaches the plane will do)
        row["p0_x_m"], row["p0_y_m"], row["p0_z_m"] = 2.7, float(ps[1]), 0.55
        for j, w in zip((4, 5, 6), (a[2], a[3], 0.0)):
            row[f"omega{j}_rad_s"] = row[f"omega_req{j}_rad_s"] = float(w)
        rows.append(row)
    return rows


@pytest.fixture(scope="module")
def aim_cfg(cfg: Config) -> Config:
    small = dataclasses.replace(cfg.strike, aim_hidden=24, aim_epochs=300, aim_candidates=512, aim_ensemble=1,
                                aim_guide_contexts=300, aim_guide_hidden=32, aim_guide_epochs=60)
    return dataclasses.replace(cfg, strike=small)


@pytest.fixture(scope="module")
def aim_dir(aim_cfg: Config, tmp_path_factory: pytest.TempPathFactory) -> Path:
    from ttrobot.strike.aim_train import train

    d = tmp_path_factory.mktemp("aim")
    data = d / "strikes.parquet"
    write_table(strike_table(aim_cfg, aim_rows(aim_cfg, 400, 0), seed=0, throws=400, source=truth_source()), data)
    train(aim_cfg, data, d / "model", seed=0)
    return d / "model"


def test_the_model_learns_the_map_and_the_search_inverts_it(aim_cfg: Config, aim_dir: Path) -> None:
    card = json.loads((aim_dir / CARD_FILE).read_text())
    # a smooth, noise-free map of 320 training strikes and 300 Adam steps: ~3 cm held out; a model that learnt
    # nothing would be off by the targets' spread (~40 cm)
    assert card["metrics"]["test"]["median_m"] < 0.06
    # the full search (the guide, learnt from the launcher's balls, is tested on those below: this made-up ball is not one)
    planner = AimPlanner.load(aim_dir, _full_search(aim_cfg))
    assert planner.guide is None
    v0, ps = np.array([-5.8, 0.1, 0.1]), np.array([0.4, 0.75, 0.22])
    errs = []
    for target in ([1.7, 0.2], [2.5, 1.35], [2.0, 0.8], [1.6, 1.2]):
        a = planner.plan(v0, ps, np.array(target))
        got = true_landing(v0, ps, np.array([a.yaw_rad, a.tilt_rad, a.omega_rad_s[0], a.omega_rad_s[1]]))
        errs.append(float(np.hypot(*(got - target))))
        # the search inverts the model: the chosen action's predicted landing is the target (within the refinement's step)
        assert float(np.hypot(*(a.predicted_pL_m - target))) < 0.03
    # each target is inside what the actions reach; through the true map the search lands within the model's error
    # at the actions it picks (~1 cm held out, up to ~9 cm at the edge of the action box, where the made-up map and
    # the physics prior's inputs disagree most): 12 cm, against 20-60 cm for a wrong or unrefined action
    assert max(errs) < 0.12, errs
    # with the orientation held at another offset, omega alone cannot reach a far-off target as well
    w = planner.try_plan(v0, ps, np.array([2.0, 1.35]), offset=(-0.5, 0.0))
    assert isinstance(w, np.ndarray)
    far = true_landing(v0, ps, np.array([-0.5, 0.0, w[0], w[1]]))
    assert far[1] < 1.0


def _with_strike(cfg: Config, **kw: str | int) -> Config:
    """``cfg`` with these ``[strike]`` keys replaced."""
    return dataclasses.replace(cfg, strike=dataclasses.replace(cfg.strike, **kw))


def _full_search(cfg: Config) -> Config:
    return _with_strike(cfg, aim_guide_rows=0)


def test_the_guided_search_aims_about_as_well_as_the_full_one(aim_cfg: Config, aim_dir: Path) -> None:
    from ttrobot.strike.aim_train import guide_contexts

    card = json.loads((aim_dir / CARD_FILE).read_text())
    g = card["guide"]
    assert g["contexts"] == 300 and g["train"] + g["test"] == 300 and aim_cfg.launcher.mode in g["launchers"]
    guided, full = AimPlanner.load(aim_dir, aim_cfg), AimPlanner.load(aim_dir, _full_search(aim_cfg))
    assert guided.guide is not None and full.guide is None
    # balls of the launcher the guide never saw (another seed), targets over the opponent's half, both hands
    d = guide_contexts(full, aim_cfg, 40, seed=99)
    e_g, e_f = [], []
    for ctx, t, c_full in zip(d["ctx"], d["target"], d["best_cost"][:, 0]):
        got = guided.guided(ctx, t)
        assert got is not None
        e_g.append(float(np.sqrt(guided._cost(ctx, got[0][None, :], t)[0][0])))
        e_f.append(float(np.sqrt(c_full)))
    # a guide of 270 balls (the shipped one learns from 9000) scores 17 + 128 actions, not 512 + 256: its aims are about
    # the full search's (measured here: median 1.0 cm against 1.2; the ranker's own test is below)
    assert np.median(e_g) < np.median(e_f) + 0.01, (np.median(e_g), np.median(e_f))
    # an aim the guided search yields is the planner's (stage C starts from it) and lies in the action box
    first = next(iter(guided.aims(d["ctx"][0][:3], [0.4, 0.75, 0.22], [2.0, 0.8])))  # type: ignore[call-overload]
    assert guided.lo[0] <= first.yaw_rad <= guided.hi[0] and len(guided._chosen) == 1


def test_the_guides_ranker_picks_good_candidates_and_one_of_another_search_is_refused(aim_cfg: Config, aim_dir: Path) -> None:
    from ttrobot.strike.aim_train import guide_contexts

    planner = AimPlanner.load(aim_dir, aim_cfg)
    assert planner.guide is not None
    d = guide_contexts(planner, aim_cfg, 40, seed=98)
    share = []
    for x, cost in zip(d["x"], d["cost"]):
        planner.guide.x[0] = x
        score, _ = planner.guide()
        top = np.argsort(score, kind="stable")[:16]
        # where the best of the ranker's 16 stands among all 512 candidates by their true cost (0: the best of all)
        share.append(float(np.mean(cost < np.min(cost[top]))))
    # 16 candidates drawn at random: their best is beaten by ~4% of all at the median; the ranker's, by ~0.6%
    assert np.median(share) < 0.015, np.median(share)
    # a guide made for another number of candidates is refused with what to do
    other = dataclasses.replace(aim_cfg, strike=dataclasses.replace(aim_cfg.strike, aim_candidates=256))
    with pytest.raises(ModelError, match="aim_guide_rows = 0"):
        AimPlanner.load(aim_dir, other)
    assert AimPlanner.load(aim_dir, _full_search(other)).guide is None


def test_the_search_runs_the_networks_in_float32_within_micrometres(aim_cfg: Config, aim_dir: Path) -> None:
    # the search's form of each network (LandingMLP.fast: float32, the normalisation folded into the weights) must give
    # the landings of the exact float64 form to within rounding (a wrong fold would be off by centimetres or more)
    planner = AimPlanner.load(aim_dir, aim_cfg)
    t0 = planner.model.members[0].t
    X = t0["x_mean"] + np.random.default_rng(3).normal(size=(256, len(t0["x_mean"]))) * 2.0 * t0["x_scale"]
    for net in planner.model.members + [planner.net]:
        fast = net.fast(X.astype(np.float32))
        assert fast.dtype == np.float32
        assert float(np.max(np.abs(fast - net(X)))) < 2e-5
    (m_fast, v_fast), (m_ref, v_ref) = planner.model.spread(X.astype(np.float32), fast=True), planner.model.spread(X)
    assert float(np.max(np.abs(m_fast - m_ref))) < 2e-5 and float(np.max(np.abs(v_fast - v_ref))) < 1e-6


def _three_members(cfg: Config, model_dir: Path, seed: int) -> tuple[AimPlanner, np.random.Generator]:
    """The planner of ``model_dir`` with a landing ensemble of three members (its one member's weights perturbed by the
    seed's draws: unlike networks of one size), and the generator after them."""
    from ttrobot.strike.aim import Ensemble, LandingMLP

    planner = AimPlanner.load(model_dir, cfg)
    rng = np.random.default_rng(seed)
    t = planner.model.members[0].t
    planner.model = Ensemble([LandingMLP({k: v + (0.05 * rng.normal(size=v.shape) if k.startswith(("W", "b")) else 0.0)
                                          for k, v in t.items()}) for _ in range(3)])
    planner._n_res = 3 + 2 * 3 + 5
    return planner, rng


def test_the_compiled_search_cost_is_the_numpy_one_bit_for_bit(aim_cfg: Config, aim_dir: Path) -> None:
    """The search's cost (:meth:`AimPlanner._cost`: the prior's kernel, the networks in numpy, the rest compiled) gives
    :meth:`AimPlanner._cost_numpy`'s floats exactly, over a three-member ensemble (its mean and variance in float32),
    actions of the coarse set, refined ones and stage C's held orientation, and a target the net cost weighs on."""
    planner, _ = _three_members(aim_cfg, aim_dir, 5)
    v0, ps = np.array([-5.8, 0.1, 0.1]), np.array([0.4, 0.75, 0.22])
    chk = planner._check(v0, ps, np.array([2.0, 0.8]))
    assert not isinstance(chk, Refusal)
    ctx, _ = chk
    held = planner.coarse[:65].copy()
    held[:, :2] = planner.coarse[3, :2]
    for A in (planner.coarse, np.clip(planner.coarse[7] + planner.steps[0], planner.lo, planner.hi), held):
        for target in (np.array([2.0, 0.8]), np.array([1.45, 0.1])):
            (c, p), (c_ref, p_ref) = planner._cost(ctx, A, target), planner._cost_numpy(ctx, A, target)
            assert np.all(np.isfinite(c_ref)) and np.ptp(c_ref) > 0.01
            np.testing.assert_array_equal(c, c_ref)
            np.testing.assert_array_equal(p, p_ref)
    # stage C's search at a held orientation: its pose made once (held_pose) and handed to each batch, the same floats
    for target in (np.array([2.0, 0.8]), np.array([1.45, 0.1])):
        poses: dict[bytes, np.ndarray] = {}
        (c, p), (c_ref, p_ref) = planner._cost(ctx, held, target, poses), planner._cost_numpy(ctx, held, target)
        assert len(poses) == 1
        np.testing.assert_array_equal(c, c_ref)
        np.testing.assert_array_equal(p, p_ref)


def test_the_cost_terms_are_the_cost_and_writing_them_changes_no_float(aim_cfg: Config, aim_dir: Path) -> None:
    """Gauss-Newton works on the cost's terms (``res``): their squares sum to the cost (to rounding), over a
    three-member ensemble and a target the net cost weighs on, and asking for them leaves the cost and landing bit for bit."""
    planner, _ = _three_members(aim_cfg, aim_dir, 6)
    chk = planner._check(np.array([-5.8, 0.1, 0.1]), np.array([0.4, 0.75, 0.22]), np.array([2.0, 0.8]))
    assert not isinstance(chk, Refusal)
    ctx, _ = chk
    for target in (np.array([2.0, 0.8]), np.array([1.45, 0.1])):
        R = np.full((len(planner.coarse), planner._n_res), np.nan)
        (c, p), (c0, p0) = planner._cost(ctx, planner.coarse, target, None, R), planner._cost(ctx, planner.coarse, target)
        np.testing.assert_array_equal(c, c0)
        np.testing.assert_array_equal(p, p0)
        ok = np.isfinite(c)
        assert ok.mean() > 0.5 and np.all(np.isfinite(R[ok]))
        np.testing.assert_allclose(np.sum(R[ok] ** 2, axis=1), c[ok], rtol=1e-6, atol=1e-12)
        np.testing.assert_array_equal(R[ok, :2], p[ok] - target)  # the landing's miss, first


def test_the_damped_steps_solve_the_damped_normal_equations() -> None:
    """:func:`damped_steps` on residuals linear in the action (r = M a - b, so its forward differences are the exact
    Jacobian): with almost no damping the step is the least-squares solution, more damping is a shorter step along
    the same descent, the box clips it, and a residual that is not finite gives no step."""
    from ttrobot.strike._aim_kernel import damped_steps

    rng = np.random.default_rng(2)
    M, b = rng.normal(size=(11, 5)), rng.normal(size=11)
    a, dims, h = np.zeros(5), np.array([0, 2, 3, 4]), np.full(4, 1e-3)
    lo, hi = np.full(5, -10.0), np.full(5, 10.0)
    r0 = M @ a - b
    R = np.array([M @ (a + h[j] * np.eye(5)[d]) - b for j, d in enumerate(dims)])
    C = damped_steps(r0, R, a, dims, h, np.array([1e-12, 1.0, 100.0]), lo, hi)
    ls = np.linalg.lstsq(M[:, dims], b, rcond=None)[0]
    np.testing.assert_allclose(C[0, dims], ls, rtol=1e-6, atol=1e-8)
    assert C[0, 1] == 0.0 and C[1, 1] == 0.0  # a dimension not free stays
    costs = [float(np.sum((M @ x - b) ** 2)) for x in C]
    assert costs[0] < costs[1] < costs[2] < float(np.sum(r0 ** 2))
    assert np.linalg.norm(C[2]) < np.linalg.norm(C[1]) < np.linalg.norm(C[0])
    tight = damped_steps(r0, R, a, dims, h, np.array([1e-12]), np.full(5, -0.01), np.full(5, 0.01))
    assert np.all(np.abs(tight) <= 0.01) and np.max(np.abs(tight)) == 0.01
    bad = R.copy()
    bad[1, 4] = np.nan
    assert damped_steps(r0, bad, a, dims, h, np.array([1e-2]), lo, hi).shape == (0, 5)


def test_gauss_newton_aims_better_than_the_sampled_refinement_with_fewer_actions(aim_cfg: Config, aim_dir: Path) -> None:
    """Gauss-Newton against the sampled refinement on launcher balls the guide never saw: at stage A (``aim_refine``, an
    option) a lower predicted cost at the median from the same best candidate, with a sixth of the actions scored; at
    stage C (``aim_refine_held``, the default), from stage A's action for a moved estimate, no worse than the local set."""
    from ttrobot.strike.aim_train import guide_contexts

    assert aim_cfg.strike.aim_refine == "sampled" and aim_cfg.strike.aim_refine_held == "gauss_newton"
    gn = AimPlanner.load(aim_dir, _with_strike(aim_cfg, aim_refine="gauss_newton"))
    sampled = AimPlanner.load(aim_dir, _with_strike(aim_cfg, aim_refine_held="sampled"))
    assert gn._by_newton and gn._held_by_newton and not sampled._by_newton and not sampled._held_by_newton
    d = guide_contexts(sampled, aim_cfg, 30, seed=97)
    rows = {"gn": 0, "sampled": 0}
    for name, pl in (("gn", gn), ("sampled", sampled)):
        real = pl._cost

        def counted(ctx: np.ndarray, A: np.ndarray, *a: object, _real=real, _name=name) -> tuple[np.ndarray, np.ndarray]:
            rows[_name] += len(A)
            return _real(ctx, A, *a)  # type: ignore[arg-type]

        pl._cost = counted  # type: ignore[method-assign]
    e: dict[str, list[float]] = {"gn": [], "sampled": []}
    for ctx, t in zip(d["ctx"], d["target"]):
        for name, pl in (("gn", gn), ("sampled", sampled)):
            got = pl.guided(ctx, t)
            assert got is not None
            e[name].append(float(np.sqrt(AimPlanner._cost(pl, ctx, got[0][None, :], t)[0][0])))
    # measured: 0.6 against 1.0 cm; 44 against 273 actions a search
    assert np.median(e["gn"]) < np.median(e["sampled"]), (np.median(e["gn"]), np.median(e["sampled"]))
    assert rows["gn"] < 0.5 * rows["sampled"], rows
    # stage C: stage A's action for the first estimate, omega again for a moved one (the default against the local set)
    default = AimPlanner.load(aim_dir, aim_cfg)
    v0, ps, p0 = np.array([-5.8, 0.1, 0.1]), np.array([aim_cfg.strike_window.plane_x_m, 0.75, 0.22]), np.array([2.7, 0.75, 0.55])
    worse = []
    for k, target in enumerate(([2.0, 0.8], [1.6, 0.3], [2.3, 1.2], [1.8, 1.0])):
        c = {}
        for name, pl in (("gn", default), ("sampled", sampled)):
            first = next(iter(pl.aims(v0, ps, np.array(target), k=1, p0_m=p0)))  # type: ignore[call-overload]
            moved = v0 + np.array([0.1, 0.02 * (k - 1.5), -0.05])
            got = pl.try_aim(moved, ps, np.array(target), first.offset, p0_m=p0)
            assert not isinstance(got, Refusal)
            chk = pl._check(moved, ps, np.array(target), p0=p0)
            assert not isinstance(chk, Refusal)
            a = np.array([first.yaw_rad, first.tilt_rad, *got.omega_rad_s])
            c[name] = float(AimPlanner._cost(pl, chk[0], a[None, :], chk[1])[0][0])
        worse.append(np.sqrt(c["gn"]) - np.sqrt(c["sampled"]))
    # measured: 0.0 to 6 mm better each
    assert np.median(worse) <= 0.002, worse


def test_stage_cs_compiled_gauss_newton_is_the_python_one(aim_cfg: Config, aim_dir: Path) -> None:
    """Stage C's Gauss-Newton in one compiled call (:func:`held_newton`, its networks in float32 loops: :func:`mlp_stack`)
    gives :meth:`AimPlanner._newton`'s answer: the networks within ~1e-6 of :class:`StackedNets` (BLAS sums in another
    order), the cost and action it finds within float noise, over a three-member ensemble."""
    from ttrobot.strike._aim_kernel import mlp_stack
    planner, rng = _three_members(aim_cfg, aim_dir, 9)
    t = planner.model.members[0].t
    nets = planner._nets()
    X = (t["x_mean"] + rng.normal(size=(9, len(t["x_mean"]))) * 2.0 * t["x_scale"]).astype(np.float32)
    outs, net = np.empty((3, 9, 2), np.float32), np.empty((9, 1), np.float32)
    mlp_stack(X, *nets.loop_weights, outs, net)
    ref_outs, ref_net = nets(X)
    np.testing.assert_allclose(outs, ref_outs, atol=2e-6)
    np.testing.assert_allclose(net, ref_net, atol=2e-6)
    v0, ps, p0 = np.array([-5.8, 0.1, 0.1]), np.array([aim_cfg.strike_window.plane_x_m, 0.75, 0.22]), np.array([2.7, 0.75, 0.55])
    moved = 0
    for target in ([2.0, 0.8], [1.6, 0.3], [2.3, 1.2]):
        first = next(iter(planner.aims(v0, ps, np.array(target), k=1, p0_m=p0)))  # type: ignore[call-overload]
        chk = planner._check(v0 + np.array([0.08, 0.03, -0.04]), ps, np.array(target), p0=p0)
        assert not isinstance(chk, Refusal)
        ctx, tgt = chk
        a0 = np.array([first.yaw_rad, first.tilt_rad, *first.omega_rad_s])
        a, p, c = planner._held_newton(ctx, a0, tgt)
        a_ref, p_ref, c_ref = planner._newton(ctx, a0, tgt, planner._dims_omega, 1, {})
        assert np.isfinite(c) and abs(np.sqrt(c) - np.sqrt(c_ref)) < 1e-4, (c, c_ref)
        np.testing.assert_allclose(a, a_ref, atol=1e-3)
        np.testing.assert_allclose(p, p_ref, atol=1e-4)
        assert a[0] == a0[0] and a[1] == a0[1]  # the orientation held
        moved += int(np.max(np.abs(a - a0)) > 1e-6)
        # at a base pose (no stage A entry): the best of the held candidates, refined; the same in Python
        A = planner.held_newton_coarse.copy()
        A[:, :2] = 0.0
        a, p, c = planner._held_newton(ctx, A[0], tgt, A)
        held: dict[bytes, np.ndarray] = {}
        c_all, _ = planner._cost(ctx, A, tgt, held)
        i = int(np.argmin(c_all))
        a_ref, p_ref, c_ref = planner._newton(ctx, A[i], tgt, planner._dims_omega, planner._newton_steps, held)
        assert np.isfinite(c) and abs(np.sqrt(c) - np.sqrt(c_ref)) < 1e-4, (c, c_ref)
        assert c <= c_all[i] and a[0] == 0.0 and a[1] == 0.0
    assert moved >= 2  # it refines, not returns stage A's action


def test_the_stacked_networks_give_each_networks_floats(aim_cfg: Config, aim_dir: Path) -> None:
    """The search runs the landing members and the net model as one stack (:class:`StackedNets`: each layer one matmul
    over the stacked weights, one tanh): each network's :meth:`LandingMLP.fast` floats exactly, at every row count the
    search uses and others (BLAS picks its kernels by shape); networks of unlike sizes are run one by one, alike."""
    from ttrobot.strike.aim import LandingMLP, StackedNets

    planner = AimPlanner.load(aim_dir, aim_cfg)
    rng = np.random.default_rng(8)
    t = planner.model.members[0].t
    members = [LandingMLP({k: v + (0.05 * rng.normal(size=v.shape) if k.startswith(("W", "b")) else 0.0)
                           for k, v in t.items()}) for _ in range(3)]
    narrow = LandingMLP({**t, "W1": t["W1"][:, :16], "b1": t["b1"][:16], "W2": t["W2"][:16, :16], "b2": t["b2"][:16],
                         "W3": t["W3"][:16]})
    for nets, stacked in ((StackedNets(members, planner.net), True), (StackedNets(members[:2] + [narrow], planner.net), False)):
        assert nets.stacked is stacked
        for n in (1, 2, 7, 16, 63, 64, 65, 129, 256, 300):
            X = (t["x_mean"] + rng.normal(size=(n, len(t["x_mean"]))) * 2.0 * t["x_scale"]).astype(np.float32)
            outs, net = nets(X)
            assert outs.shape == (3, n, 2) and outs.dtype == np.float32
            for i, m in enumerate(nets.members):
                np.testing.assert_array_equal(outs[i], m.fast(X))
            np.testing.assert_array_equal(net, planner.net.fast(X))


def test_bad_input_is_refused_not_raised(aim_cfg: Config, aim_dir: Path) -> None:
    planner = AimPlanner.load(aim_dir, aim_cfg)
    v0, ps = np.array([-5.8, 0.1, 0.1]), np.array([0.4, 0.75, 0.22])
    r = planner.aims(v0, ps, np.array([1.0, 0.5]))  # robot's own half
    assert isinstance(r, Refusal) and r.reason == "bad_target"
    r2 = planner.try_plan(np.array([np.nan, 0, 0]), ps, np.array([2.0, 0.5]))
    assert isinstance(r2, Refusal) and r2.reason == "bad_input"


def test_foreign_or_damaged_model_refused(aim_cfg: Config, aim_dir: Path, tmp_path: Path) -> None:
    other = dataclasses.replace(aim_cfg, table=dataclasses.replace(aim_cfg.table, restitution=0.7))
    with pytest.raises(ModelError, match="another world"):
        AimPlanner.load(aim_dir, other)
    import shutil

    d = tmp_path / "bad"
    shutil.copytree(aim_dir, d)
    (d / "aim.safetensors").write_bytes(b"not weights")
    with pytest.raises(ModelError):
        AimPlanner.load(d, aim_cfg)
    with pytest.raises(ModelError, match="no aim planner"):
        AimPlanner.load(tmp_path / "none", aim_cfg)


def test_a_backhand_is_aimed_as_the_forehand_it_mirrors(aim_cfg: Config, aim_dir: Path) -> None:
    from ttrobot.planning.hands import OMEGA_MIRROR, Hand, mirror_y_m

    planner = AimPlanner.load(aim_dir, aim_cfg)
    y0 = mirror_y_m(aim_cfg)
    v0, ps, target = np.array([-5.8, 0.1, 0.1]), np.array([0.4, 0.75, 0.22]), np.array([2.2, 0.5])
    fore = planner.plan(v0, ps, target)
    mv0, mps, mtarget = v0 * [1, -1, 1], np.array([ps[0], 2 * y0 - ps[1], ps[2]]), np.array([target[0], 2 * y0 - target[1]])
    aims = planner.aims(mv0, mps, mtarget, k=1, hand=Hand.BACKHAND)
    assert not isinstance(aims, Refusal)
    back = next(aims)
    # the same search on mirrored inputs: the mirrored action exactly (yaw and tilt turned, J4 and J6 negated;
    # 1e-9 for float round-off of the mirrored y), and its predicted landing mirrored
    assert back.yaw_rad == pytest.approx(-fore.yaw_rad, abs=1e-9) and back.tilt_rad == pytest.approx(-fore.tilt_rad, abs=1e-9)
    assert np.allclose(back.omega_rad_s, fore.omega_rad_s * OMEGA_MIRROR, atol=1e-9)
    assert back.predicted_pL_m[1] == pytest.approx(2 * y0 - fore.predicted_pL_m[1], abs=1e-9)
    w = planner.try_plan(mv0, mps, mtarget, offset=back.offset, hand=Hand.BACKHAND)
    wf = planner.try_plan(v0, ps, target, offset=fore.offset)
    assert isinstance(w, np.ndarray) and isinstance(wf, np.ndarray) and np.allclose(w, wf * OMEGA_MIRROR, atol=1e-9)


def spin_landing(v0: np.ndarray, ps: np.ndarray, a: np.ndarray, ws_y: np.ndarray) -> np.ndarray:
    """The made-up map with the ball's spin at the plane in it: topspin (ws_y < 0) sends it longer, 0.5 m at 250 rad/s."""
    out = true_landing(v0, ps, a)
    out[..., 0] = out[..., 0] - 0.002 * ws_y
    return out


def spin_rows(cfg: Config, n: int, seed: int) -> list[dict]:
    rng = np.random.default_rng(seed + 100)
    rows = aim_rows(cfg, n, seed)
    for r in rows:
        vs = rng.uniform([-4.5, -0.4, 0.5], [-2.5, 0.4, 2.0])
        ws = rng.uniform([-15.0, -250.0, -120.0], [15.0, 100.0, 120.0])
        for ax, k in zip("xyz", range(3)):
            r[f"vs_{ax}_m_s"], r[f"ws_{ax}_rad_s"] = float(vs[k]), float(ws[k])
        v0 = np.array([r[f"v0_{ax}_m_s"] for ax in "xyz"])
        ps = np.array([r[f"ps_{ax}_m"] for ax in "xyz"])
        a = np.array([r["aim_yaw_rad"], r["aim_tilt_rad"], r["omega4_rad_s"], r["omega5_rad_s"]])
        r["pL_x_m"], r["pL_y_m"] = (float(x) for x in spin_landing(v0, ps, a, ws[1]))
    return rows


@pytest.fixture(scope="module")
def spin_dirs(aim_cfg: Config, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    from ttrobot.strike.aim_train import train

    d = tmp_path_factory.mktemp("aim_spin")
    data = d / "strikes.parquet"
    write_table(strike_table(aim_cfg, spin_rows(aim_cfg, 400, 0), seed=0, throws=400, source=truth_source()), data)
    for fs in ("base", "spin"):
        train(aim_cfg, data, d / fs, seed=0, features=fs)
    return {"base": d / "base", "spin": d / "spin", "data": data}


def test_the_spin_features_learn_what_v0_and_p_s_cannot(aim_cfg: Config, spin_dirs: dict[str, Path]) -> None:
    base = json.loads((spin_dirs["base"] / CARD_FILE).read_text())
    spin = json.loads((spin_dirs["spin"] / CARD_FILE).read_text())
    assert base["feature_set"]["name"] == "base" and spin["feature_set"]["name"] == "spin"
    assert spin["features"][5:11] == ["vs_x_m_s", "vs_y_m_s", "vs_z_m_s", "ws_x_rad_s", "ws_y_rad_s", "ws_z_rad_s"]
    # the spin moves the landing by up to 0.5 m, which v0 and p_s do not carry: the base model is left with that
    # spread (~20 cm median), the spin model learns it (~3-5 cm, as the base model on the map without spin)
    assert base["metrics"]["test"]["median_m"] > 0.12
    assert spin["metrics"]["test"]["median_m"] < 0.07
    planner = AimPlanner.load(spin_dirs["spin"], aim_cfg)
    assert planner.uses_ball_at_plane and not AimPlanner.load(spin_dirs["base"], aim_cfg).uses_ball_at_plane
    v0, ps = np.array([-5.8, 0.1, 0.1]), np.array([0.4, 0.75, 0.22])
    vs, target = np.array([-3.5, 0.0, 1.2]), np.array([2.1, 0.8])
    errs = []
    for wy in (-200.0, 0.0, 80.0):
        ws = np.array([0.0, wy, 0.0])
        a = planner.plan(v0, ps, target, v_s_m_s=vs, w_s_rad_s=ws)
        got = spin_landing(v0, ps, np.array([a.yaw_rad, a.tilt_rad, a.omega_rad_s[0], a.omega_rad_s[1]]), wy)
        errs.append(float(np.hypot(*(got - target))))
    # through the true map, the spin's effect compensated: within the model's own error (5 cm; 20-50 cm if ignored)
    assert max(errs) < 0.08, errs
    # bad spin input is a Refusal; no spin given is the training mean (a strike, not a refusal)
    r = planner.try_plan(v0, ps, target, v_s_m_s=vs, w_s_rad_s=np.array([np.nan, 0.0, 0.0]))
    assert isinstance(r, Refusal) and r.reason == "bad_input"
    assert isinstance(planner.try_plan(v0, ps, target), np.ndarray)


def test_the_feature_set_is_the_worlds(aim_cfg: Config, spin_dirs: dict[str, Path]) -> None:
    from ttrobot.config import load_config
    from ttrobot.data.strike import read_strike_data
    from ttrobot.errors import DataError
    from ttrobot.strike.aim import feature_set_for
    from ttrobot.strike.aim_train import choose_features

    assert feature_set_for(aim_cfg) == "base"  # the paper's world: no lift, its planner unchanged
    assert feature_set_for(load_config("configs/lab.toml")) == "spin"
    cols, _ = read_strike_data(spin_dirs["data"], aim_cfg)
    assert choose_features(cols, aim_cfg, "auto")[0] == "base"
    # data without the ball's estimate at the plane (p_s from two samples or the truth): spin is refused, not faked
    no_ball = {k: (np.full(len(v), np.nan) if k.startswith(("vs_", "ws_")) else v) for k, v in cols.items()}
    with pytest.raises(DataError, match="strike-point tracking"):
        choose_features(no_ball, aim_cfg, "spin")


def test_a_backhand_with_spin_is_aimed_as_the_forehand_it_mirrors(aim_cfg: Config, spin_dirs: dict[str, Path]) -> None:
    from ttrobot.planning.hands import OMEGA_MIRROR, Hand, mirror_y_m

    planner = AimPlanner.load(spin_dirs["spin"], aim_cfg)
    y0 = mirror_y_m(aim_cfg)
    v0, ps, target = np.array([-5.8, 0.1, 0.1]), np.array([0.4, 0.75, 0.22]), np.array([2.2, 0.5])
    vs, ws = np.array([-3.5, 0.2, 1.2]), np.array([5.0, -150.0, 60.0])
    fore = planner.plan(v0, ps, target, v_s_m_s=vs, w_s_rad_s=ws)
    # the mirror in y = y0: velocities' y turn, the spin (a pseudovector) turns in x and z
    m = dict(v_s_m_s=vs * [1, -1, 1], w_s_rad_s=ws * [-1, 1, -1])
    mps, mtarget = np.array([ps[0], 2 * y0 - ps[1], ps[2]]), np.array([target[0], 2 * y0 - target[1]])
    aims = planner.aims(v0 * [1, -1, 1], mps, mtarget, k=1, hand=Hand.BACKHAND, **m)
    assert not isinstance(aims, Refusal)
    back = next(aims)
    # the same search on mirrored inputs (1e-9: float round-off of the mirrored y)
    assert back.yaw_rad == pytest.approx(-fore.yaw_rad, abs=1e-9) and back.tilt_rad == pytest.approx(-fore.tilt_rad, abs=1e-9)
    assert np.allclose(back.omega_rad_s, fore.omega_rad_s * OMEGA_MIRROR, atol=1e-9)


def test_a_model_whose_strikes_placed_the_blade_otherwise_is_refused_on_the_whole_table(aim_cfg: Config, aim_dir: Path,
                                                                                          tmp_path: Path) -> None:
    import shutil

    from ttrobot.config import with_launcher

    whole = with_launcher(aim_cfg, "whole_table")
    card = json.loads((aim_dir / CARD_FILE).read_text())
    assert card["blade_rule"]["advance_s"] == []  # narrow strikes only: the blade waited at p_s
    AimPlanner.load(aim_dir, aim_cfg)  # the narrow launcher places it there too
    with pytest.raises(ModelError, match="blade was placed otherwise"):
        AimPlanner.load(aim_dir, whole)
    d = tmp_path / "ruled"
    shutil.copytree(aim_dir, d)
    adv, drop = whole.strike.whole_table_contact_advance_s, whole.strike.whole_table_contact_drop_m
    for rule, ok in [({"advance_s": [adv], "drop_m": drop}, True), ({"advance_s": [adv], "drop_m": drop + 0.01}, False),
                     (None, False)]:
        c = dict(card)
        if rule is None:
            c.pop("blade_rule")
        else:
            c["blade_rule"] = rule
        (d / CARD_FILE).write_text(json.dumps(c))
        if ok:
            AimPlanner.load(d, whole)
        else:
            with pytest.raises(ModelError, match="whole-table rule"):
                AimPlanner.load(d, whole)


def test_a_ball_the_prior_cannot_fly_to_the_plane_takes_the_estimators_velocity_there(aim_cfg: Config, aim_dir: Path) -> None:
    # a slow ball whose flight from the first sample bounces twice before the plane (the bounce model's rebound of a
    # filtered pre-bounce flight can stall where the ball itself, seen after the bounce, still crosses)
    from ttrobot.physics.shooting import FlightModel

    planner = AimPlanner.load(aim_dir, aim_cfg)
    v0, ps, p0, target = np.array([-0.3, 0.0, 0.0]), np.array([0.4, 0.75, 0.22]), np.array([2.7, 0.75, 0.55]), np.array([2.0, 0.8])
    assert not np.all(np.isfinite(FlightModel.from_config(aim_cfg).fly(p0, v0).crossing_v_m_s))
    r = planner.aims(v0, ps, target, p0_m=p0)
    assert isinstance(r, Refusal) and r.reason == "bad_input"  # no incoming velocity known: refused, as before
    v_s = np.array([-4.0, 0.0, 1.0])
    aims = planner.aims(v0, ps, target, p0_m=p0, v_s_m_s=v_s)
    assert not isinstance(aims, Refusal)
    a = next(aims)
    assert np.all(np.isfinite(a.omega_rad_s)) and np.all(np.isfinite(a.predicted_pL_m))
    np.testing.assert_array_equal(planner.incoming(v0, ps, p0, v_s), v_s)
    w = planner.try_plan(v0, ps, target, offset=a.offset, p0_m=p0, v_s_m_s=v_s)
    assert isinstance(w, np.ndarray) and np.all(np.isfinite(w))
    # a malformed or non-finite v_s is no answer: the refusal stands
    for bad in (np.array([np.nan, 0.0, 1.0]), [1.0, 2.0]):
        r = planner.try_plan(v0, ps, target, p0_m=p0, v_s_m_s=bad)
        assert isinstance(r, Refusal) and r.reason == "bad_input"


def test_an_action_with_no_landing_is_never_the_choice(aim_cfg: Config, aim_dir: Path) -> None:
    # the prior finds no landing for some actions (NaN); np.argmin picks a NaN, and a refinement holding one kept none of
    # its finite actions: the searches must go round them
    planner = AimPlanner.load(aim_dir, aim_cfg)
    real = planner.predict

    def predict(ctx: np.ndarray, A: np.ndarray) -> np.ndarray:
        out = real(ctx, A)
        out[::3] = np.nan  # every third action, the best of the coarse set among them
        return out

    planner.predict = predict  # type: ignore[method-assign]
    v0, ps, target = np.array([-5.8, 0.1, 0.1]), np.array([0.4, 0.75, 0.22]), np.array([2.0, 0.8])
    aims = planner.aims(v0, ps, target)
    assert not isinstance(aims, Refusal)
    a = next(aims)
    assert np.all(np.isfinite(a.predicted_pL_m)) and float(np.hypot(*(a.predicted_pL_m - target))) < 0.05
    b = planner.try_aim(v0, ps, target)
    assert not isinstance(b, Refusal) and np.all(np.isfinite(b.predicted_pL_m))
    assert float(np.hypot(*(b.predicted_pL_m - target))) < 0.05


def test_stage_c_makes_its_held_pose_once_with_the_priors_own_floats(aim_cfg: Config, aim_dir: Path) -> None:
    """Stage C's omega search at a held orientation makes its contact-ready pose once per search (``held``) and gives
    the floats of the prior finding it in every batch: a fresh search (no stage A entry: the base pose, the backhand's
    a (-0.0, -0.0) offset, whose refinements' rows mix the zeros' signs) and stage A's entry searched again."""
    from ttrobot.planning.hands import Hand

    planner = AimPlanner.load(aim_dir, _with_strike(aim_cfg, aim_refine_held="sampled"))  # (Gauss-Newton's is compiled)
    cost = planner._cost
    calls: list[bool] = []

    def own(ctx: np.ndarray, A: np.ndarray, target: np.ndarray, held: object = None,
            res: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        calls.append(held is not None)
        return cost(ctx, A, target, None, res)  # the prior finds each batch's pose itself

    v0, ps, p0 = np.array([-5.8, 0.1, 0.1]), np.array([aim_cfg.strike_window.plane_x_m, 0.75, 0.22]), np.array([2.7, 0.75, 0.55])
    for hand in (Hand.FOREHAND, Hand.BACKHAND):
        for target in (np.array([2.0, 0.8]), np.array([1.6, 0.3])):
            a = planner.try_aim(v0, ps, target, (0.0, 0.0), hand, p0_m=p0)
            planner._cost = own  # type: ignore[method-assign]
            b = planner.try_aim(v0, ps, target, (0.0, 0.0), hand, p0_m=p0)
            del planner._cost
            assert not isinstance(a, Refusal) and not isinstance(b, Refusal)
            np.testing.assert_array_equal(a.omega_rad_s, b.omega_rad_s)
            np.testing.assert_array_equal(a.predicted_pL_m, b.predicted_pL_m)
    assert len(calls) == 12 and all(calls)  # three batches a search, each handed the poses
    aims = planner.aims(v0, ps, np.array([2.0, 0.8]), k=1, p0_m=p0)
    assert not isinstance(aims, Refusal)
    first = next(aims)
    moved = np.array([-5.7, 0.12, 0.1])  # stage C's later estimate: stage A's entry searched again, its pose once
    a = planner.try_aim(moved, ps, np.array([2.0, 0.8]), first.offset, p0_m=p0)
    planner._cost = own  # type: ignore[method-assign]
    b = planner.try_aim(moved, ps, np.array([2.0, 0.8]), first.offset, p0_m=p0)
    del planner._cost
    assert not isinstance(a, Refusal) and not isinstance(b, Refusal) and len(calls) == 13 and calls[-1]
    np.testing.assert_array_equal(a.omega_rad_s, b.omega_rad_s)
    np.testing.assert_array_equal(a.predicted_pL_m, b.predicted_pL_m)
