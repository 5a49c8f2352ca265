"""The numba flight (``FlightModel.fly`` off the paper's law) against its Python reference ``_fly_rk4``: bit for bit."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ttrobot.config import load_config
from ttrobot.physics.shooting import Flight, FlightModel

LAB = "src/ttrobot/configs/lab.toml"
FIELDS = [f.name for f in dataclasses.fields(Flight)]


def _same(a: Flight, b: Flight) -> bool:
    return all(np.asarray(getattr(a, f), float).tobytes() == np.asarray(getattr(b, f), float).tobytes() for f in FIELDS)


@pytest.mark.parametrize("aero", [{}, {"k_lin_1_s": 0.1}, {"k_spin_1_s": 0.0}, {"k_lift": 0.0}, {"k_drag_1_m": 0.0}])
def test_the_kernel_flies_the_references_floats(aero: dict[str, float]) -> None:
    m = FlightModel.from_config(load_config(LAB))
    m = dataclasses.replace(m, aero=dataclasses.replace(m.aero, **aero))
    assert not m.aero.linear_only  # fly() takes the kernel
    rng = np.random.default_rng(3)
    kinds = set()
    for i in range(60):
        p0 = np.array([rng.uniform(2.5, 3.0), rng.uniform(0.2, 1.3), rng.uniform(0.1, 0.6)])
        v0 = np.array([rng.uniform(-9.0, -1.0), rng.uniform(-1.0, 1.0), rng.uniform(-3.0, 3.0)])
        w0 = None if i % 4 == 0 else rng.uniform(-400.0, 400.0, 3)
        ref, got = m._fly_rk4(p0, v0, w0), m.fly(p0, v0, w0)
        assert _same(ref, got), (p0, v0, w0, ref, got)
        kinds.add((ref.bounces, bool(np.isfinite(ref.crossing_t_s))))
    # the flights took each way out: no bounce, one then the plane, a second bounce
    assert {(0, True), (1, True), (2, False)} <= kinds


def test_the_kernel_stops_at_t_max_as_the_reference_does() -> None:
    m = dataclasses.replace(FlightModel.from_config(load_config(LAB)), t_max_s=0.05)
    p0, v0 = np.array([2.7, 0.7, 0.4]), np.array([-3.0, 0.0, 0.5])
    ref, got = m._fly_rk4(p0, v0, None), m.fly(p0, v0)
    assert np.isnan(ref.crossing_t_s) and _same(ref, got)
