"""The compiled launch solve (``physics/_launch_kernel.py``) against its Python references: the same floats, bit for bit.

Many random draws through every branch: a reordered operation, a fused multiply-add or another library's ``exp``
changes the last bits of some of them."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ttrobot.config import load_config
from ttrobot.physics.shooting import Flight, FlightModel, _guesses, _guesses_compiled, solve_launch

LAB = "src/ttrobot/configs/lab.toml"
FIELDS = [f.name for f in dataclasses.fields(Flight)]


def _bits(fl: Flight) -> list[bytes]:
    return [np.asarray(getattr(fl, f), float).tobytes() for f in FIELDS]


def _model(path: str | None, **aero: float) -> FlightModel:
    m = FlightModel.from_config(load_config(path))
    return dataclasses.replace(m, aero=dataclasses.replace(m.aero, **aero)) if aero else m


# the paper's air (k_lin > 0), drag-free, the paper's air on the lab's rolling table, the lab's air
MODELS = [(None, {}), (None, {"k_lin_1_s": 0.0}), (LAB, {"k_drag_1_m": 0.0, "k_lift": 0.0}), (LAB, {})]


@pytest.mark.parametrize(("path", "aero"), MODELS)
def test_the_compiled_flight_is_the_references(path: str | None, aero: dict[str, float]) -> None:
    m = _model(path, **aero)
    rng = np.random.default_rng(5)
    kinds = set()
    n = 400 if m.aero.linear_only else 60  # the lab's reference is RK4 in Python floats
    for i in range(n):
        p0 = np.array([rng.uniform(2.4, 3.0), rng.uniform(0.1, 1.4), rng.uniform(0.1, 1.2)])
        v0 = np.array([rng.uniform(-10.0, 0.5), rng.uniform(-1.5, 1.5), rng.uniform(-3.0, 4.0)])
        w0 = None if i % 3 == 0 else rng.uniform(-400.0, 400.0, 3)
        if i % 50 == 0:  # below the table's plane, rising slowly away from the robot: neither table nor plane
            p0[2], v0[0], v0[2] = 0.01, 0.5, 0.1
        ref, got = m.fly_py(p0, v0, w0), m.fly(p0, v0, w0)
        assert _bits(ref) == _bits(got), (p0, v0, w0, ref, got)
        assert type(got.bounces) is int and got.bounces == ref.bounces
        kinds.add((ref.bounces, bool(np.isfinite(ref.crossing_t_s))))
    # every way out: the plane before the table, one bounce then the plane, a second bounce, neither (closed form: the
    # ball under the table's plane never falls through it; RK4's t_max is the test below)
    assert {(0, True), (1, True), (2, False)} | ({(0, False)} if m.aero.linear_only else set()) <= kinds


def test_the_compiled_flight_stops_at_t_max_as_the_reference_does() -> None:
    for path in (None, LAB):
        m = dataclasses.replace(_model(path), t_max_s=0.3)
        p0, v0 = np.array([2.7, 0.7, 0.4]), np.array([-1.5, 0.0, -1.0])
        ref, got = m.fly_py(p0, v0), m.fly(p0, v0)
        assert ref.bounces == 1 and np.isnan(ref.crossing_t_s) and _bits(ref) == _bits(got)


def _draws(rng: np.random.Generator, n: int) -> list[tuple[np.ndarray, np.ndarray, float, float, float]]:
    out = []
    for i in range(n):
        p0 = np.array([rng.uniform(2.6, 3.0), rng.uniform(0.1, 1.4), rng.uniform(0.3, 1.1)])
        w0 = rng.uniform(-300.0, 300.0, 3) if i % 2 else np.zeros(3)
        out.append((p0, w0, rng.uniform(0.35, 1.2), rng.uniform(0.1, 1.3), rng.uniform(0.05, 0.5)))
    return out


@pytest.mark.parametrize("path", [None, LAB])
def test_the_compiled_guesses_are_the_references(path: str | None) -> None:
    m = _model(path)
    n_found = 0
    for p0, w0, bx, cy, cz in _draws(np.random.default_rng(7), 300):
        ref, got = _guesses(p0, w0, bx, cy, cz, m), _guesses_compiled(p0, w0, bx, cy, cz, m)
        assert [v.tobytes() for v in ref] == [v.tobytes() for v in got]
        n_found += len(ref)
    assert n_found > 200  # the draws have roots to refine
    assert _guesses_compiled(np.array([2.7, 0.7, 0.5]), np.zeros(3), 2.8, 0.5, 0.2, m) == []  # bounce behind p0


@pytest.mark.parametrize(("path", "n"), [(None, 400), (LAB, 60)])
def test_the_compiled_solve_is_the_references(path: str | None, n: int) -> None:
    m = _model(path)
    outcomes = []
    for p0, w0, bx, cy, cz in _draws(np.random.default_rng(11), n):
        ref = solve_launch(p0, w0, bx, cy, cz, m, speed_m_s=(4.0, 8.0), reference=True)
        got = solve_launch(p0, w0, bx, cy, cz, m, speed_m_s=(4.0, 8.0))
        assert (ref is None) == (got is None)
        if ref is not None and got is not None:
            assert ref[0].tobytes() == got[0].tobytes() and _bits(ref[1]) == _bits(got[1])
        outcomes.append(ref is not None)
    assert 0.05 < np.mean(outcomes) < 0.95  # both ways out were taken


def test_a_short_newton_gives_up_as_the_reference_does() -> None:
    m = _model(None)
    for p0, w0, bx, cy, cz in _draws(np.random.default_rng(13), 60):
        for it in (0, 1, 2):
            ref = solve_launch(p0, w0, bx, cy, cz, m, max_iter=it, tol_m=1e-9, reference=True)
            got = solve_launch(p0, w0, bx, cy, cz, m, max_iter=it, tol_m=1e-9)
            assert (None if ref is None else ref[0].tobytes()) == (None if got is None else got[0].tobytes())
