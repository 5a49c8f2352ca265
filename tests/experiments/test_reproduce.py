"""The reproduction's step runner: a finished step is skipped when run again, redone when asked or changed."""

from __future__ import annotations

from pathlib import Path

from ttrobot.config import Config
from ttrobot.experiments.reproduce import Sizes, Step, build_steps, run_step, write_report


def test_finished_steps_are_skipped_unless_forced_or_changed(cfg: Config, tmp_path: Path) -> None:
    out = tmp_path / "throw.json"
    step = Step("one throw", ["throw", "--seed", "1", "--json", str(out)], out)
    run_step(step, cfg, force=False)
    assert out.is_file() and not step.skipped and step.seconds is not None
    again = Step("one throw", list(step.argv), out)
    run_step(again, cfg, force=False)
    assert again.skipped
    forced = Step("one throw", list(step.argv), out)
    run_step(forced, cfg, force=True)
    assert not forced.skipped
    changed = Step("one throw", ["throw", "--seed", "2", "--json", str(out)], out)
    run_step(changed, cfg, force=False)
    assert not changed.skipped


def test_steps_cover_every_table_and_figure_and_pass_the_config(tmp_path: Path) -> None:
    steps = build_steps(tmp_path, Sizes.for_throws(1000), workers=2, config=tmp_path / "c.toml")
    names = " ".join(s.name for s in steps)
    for needed in ("Table I", "Table II", "Fig. 5", "Fig. 6", "Fig. 7", "Fig. 8", "physics prior only"):
        assert needed in names
    assert all(s.argv[-2:] == ["--config", str(tmp_path / "c.toml")] for s in steps)


def test_report_is_written_even_when_steps_are_missing(cfg: Config, tmp_path: Path) -> None:
    p = write_report(tmp_path, cfg, {"total_s": 1.0, "workers": 1, "steps": []})
    text = p.read_text()
    assert "evaluation not produced" in text and "Table I" in text
