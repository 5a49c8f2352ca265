"""evaluate's summary: rates over the playable throws, unplayable ones counted by reason."""

from __future__ import annotations

from typing import Any

from ttrobot.experiments.evaluate import summarise


def _ep(outcome: str, *, playable: bool = True, why: str | None = None) -> dict[str, Any]:
    returned = outcome == "returned"
    return {"intercepted": outcome in ("returned", "net"), "returned": returned, "outcome": outcome,
            "landing_error_m": 0.1 if returned else None, "playable": playable, "unplayable_reason": why,
            "agent": {"timings_ms": {}}, "collisions": [], "limit_violations": 0}


def test_rates_are_over_playable_throws_and_refusing_an_unplayable_ball_is_no_failure() -> None:
    out = _ep("no_strike:outside_window", playable=False, why="crossed outside the strike window")
    eps = [_ep("returned")] * 3 + [_ep("net")] + [out] * 2
    s = summarise(eps)
    assert s["throws"] == 6 and s["playable"] == 4
    assert s["unplayable"] == {"crossed outside the strike window": 2}
    assert s["interception_rate"] == 1.0 and s["return_rate"] == 0.75
    assert s["failures"] == {"net": 1}  # the refused unplayable balls are not failures
    # refusing a playable ball is a failure
    s2 = summarise([_ep("returned"), _ep("no_strike:outside_window")])
    assert s2["return_rate"] == 0.5 and s2["failures"] == {"no_strike:outside_window": 1}
