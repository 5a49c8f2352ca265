"""``--backend ray``: the same Parquet bytes and the same evaluation JSON (timings aside) as the local pool.

Each CLI call starts a local Ray itself (about 10 s here) and shuts it down.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ttrobot.cli import main
from ttrobot.data.ray_backend import map_batches, session

pytest.importorskip("ray")


def _square_all(context: int, batch: list[int]) -> list[int]:
    return [context * x * x for x in batch]


def test_residual_collection_is_byte_identical_and_evaluate_json_equal(small_models: tuple[Path, Path], tmp_path: Path) -> None:
    cfg_path, models = small_models
    c = ["--config", str(cfg_path)]
    a, b = tmp_path / "local.parquet", tmp_path / "ray.parquet"
    assert main(["collect", "residual", "--throws", "30", "--seed", "4", "--out", str(a), "--workers", "1", *c]) == 0
    assert main(["collect", "residual", "--throws", "30", "--seed", "4", "--out", str(b), "--workers", "2",
                 "--backend", "ray", *c]) == 0
    assert a.read_bytes() == b.read_bytes()
    ja, jb = tmp_path / "local.json", tmp_path / "ray.json"
    ev = ["evaluate", "--throws", "6", "--seed", "3", "--models", str(models), *c]
    assert main([*ev, "--workers", "1", "--json", str(ja)]) == 0
    assert main([*ev, "--workers", "2", "--backend", "ray", "--json", str(jb)]) == 0
    sa, sb = json.loads(ja.read_text()), json.loads(jb.read_text())
    for k in ("timing_ms", "timing_ms_extra"):  # wall times: the only keys that may differ
        sa.pop(k)
        sb.pop(k)
    assert sa == sb and sa["throws"] == 6


def test_map_batches_keeps_batch_order_and_reports_unreachable_cluster(small_models: tuple[Path, Path], capsys) -> None:
    import ray

    with session(2):  # one Ray for several maps (as reproduce does): map_batches leaves it running
        done: list[int] = []
        out = map_batches(_square_all, 3, [[1, 2], [3], [4, 5, 6]], on_done=done.append)
        assert out == [[3, 12], [27], [48, 75, 108]] and sorted(done) == [0, 1, 2]
        assert ray.is_initialized()
        assert map_batches(_square_all, 1, [[2]]) == [[4]]
    assert not ray.is_initialized()
    cfg_path, models = small_models
    code = main(["evaluate", "--throws", "1", "--models", str(models), "--config", str(cfg_path), "--backend", "ray",
                 "--ray-address", "127.0.0.1:1"])
    assert code == 2
    assert "--ray-address" in capsys.readouterr().err


def test_every_command_with_workers_takes_the_backend_and_address() -> None:
    import argparse

    from ttrobot.cli import build_parser

    def leaves(p: argparse.ArgumentParser, name: str = "") -> list[tuple[str, argparse.ArgumentParser]]:
        subs = [a for a in p._actions if isinstance(a, argparse._SubParsersAction)]
        if not subs:
            return [(name, p)]
        return [leaf for s in subs for n, c in s.choices.items() for leaf in leaves(c, f"{name} {n}".strip())]

    with_workers = [(n, p) for n, p in leaves(build_parser()) if any("--workers" in a.option_strings for a in p._actions)]
    names = {n for n, _ in with_workers}
    assert {"run", "reproduce", "evaluate", "collect residual", "collect strike", "experiment planners",
            "experiment landing"} <= names
    for n, p in with_workers:
        opts = {o for a in p._actions for o in a.option_strings}
        assert {"--backend", "--ray-address"} <= opts, n
