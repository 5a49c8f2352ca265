"""The reproduction's step runner: a finished step is skipped when run again, redone when asked or changed."""

from __future__ import annotations

import dataclasses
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
    assert again.skipped and again.made_s == step.seconds and again.made_cpu_s == step.cpu_seconds  # from the marker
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


def test_a_config_edit_redoes_a_finished_step(cfg: Config, tmp_path: Path) -> None:
    out = tmp_path / "throw.json"
    argv = ["throw", "--seed", "1", "--json", str(out)]
    run_step(Step("one throw", list(argv), out), cfg, force=False)
    edited = dataclasses.replace(cfg, camera=dataclasses.replace(cfg.camera, noise_std_m=0.001))
    assert edited.hash() != cfg.hash()
    again = Step("one throw", list(argv), out)
    run_step(again, edited, force=False)
    assert not again.skipped  # same argv, another config: made again
    same = Step("one throw", list(argv), out)
    run_step(same, edited, force=False)
    assert same.skipped  # and then it is done for the edited config


def test_steps_know_which_earlier_outputs_they_read(tmp_path: Path) -> None:
    by_name = {s.name: s for s in build_steps(tmp_path, Sizes.for_throws(100), workers=1, config=None)}
    assert by_name["train residual predictor"].needs == ["collect residual data"]
    assert "train strike planner" in by_name["evaluate with the residual"].needs
    assert "train residual predictor" in by_name["collect strike data"].needs  # it aims with the estimator
    assert by_name["collect residual data"].needs == [] and by_name["Fig. 5 planners"].needs == []


def test_report_shows_what_a_step_wrote_and_says_what_is_missing(cfg: Config, tmp_path: Path) -> None:
    info = {"total_s": 1.0, "workers": 1, "steps": []}
    text = write_report(tmp_path, cfg, info).read_text()
    assert "_evaluation not produced_" in text
    assert "## Table I: striking point estimation\n\n_not produced_" in text
    (tmp_path / "table1").mkdir()
    (tmp_path / "table1" / "table1.md").write_text("MAE dz 0.98 mm\n")
    (tmp_path / "table1" / "errors.png").write_bytes(b"")
    text = write_report(tmp_path, cfg, info).read_text()
    assert "MAE dz 0.98 mm" in text and "![errors](table1/errors.png)" in text
    assert "## Table I: striking point estimation\n\n_not produced_" not in text


def test_the_lab_world_gets_tracking_strike_data_and_a_noise_free_camera_run(cfg: Config, tmp_path: Path) -> None:
    from ttrobot.config import load_config
    from ttrobot.experiments.reproduce import noise_free_camera_toml, strike_point_source

    lab = load_config("configs/lab.toml")
    assert strike_point_source(cfg) == "estimator" and strike_point_source(lab) == "tracking"
    p = tmp_path / "nf.toml"
    p.write_text(noise_free_camera_toml(Path("configs/lab.toml").read_text(), lab))
    nf = load_config(p)
    a, b = lab.to_dict(), nf.to_dict()
    assert [k for k in a if a[k] != b[k]] == ["camera"]  # only the camera differs
    assert nf.camera.noise_std_m == nf.camera.drop_probability == nf.camera.outlier_probability == 0.0
    steps = build_steps(tmp_path, Sizes.for_throws(10), 1, Path("configs/lab.toml"), strike_point="tracking", noise_free=p)
    argv = {s.name: s.argv for s in steps}
    assert "tracking" in argv["collect strike data"]
    # the whole table's strikes too: the lab's models/aim learns the spin features from the robot's own estimates
    assert "tracking" in argv["collect strike data, whole table"]
    paper = {s.name: s.argv for s in build_steps(tmp_path, Sizes.for_throws(10), 1, None, strike_point="estimator")}
    assert "truth" in paper["collect strike data, whole table"]
    assert str(p) in argv["evaluate, tracking estimator, noise-free camera"]


def test_beside_sets_two_runs_figure_by_figure(tmp_path: Path) -> None:
    import json

    from ttrobot.experiments.reproduce import beside_section

    for name, rate in (("lab", 0.9), ("paper", 0.99)):
        (tmp_path / name / "evaluation").mkdir(parents=True)
        (tmp_path / name / "evaluation" / "tracking.json").write_text(json.dumps(
            {"interception_rate": rate, "return_rate": rate - 0.05, "collisions": 0, "limit_violations": 0}))
    text = "\n".join(beside_section(tmp_path / "lab", tmp_path / "paper"))
    assert "| interception, tracking estimator | 90.0% | 99.0% |" in text


def test_a_step_with_its_own_config_runs_under_it(cfg: Config, tmp_path: Path) -> None:
    """The noise-free camera's evaluation must run under its own config, not the reproduction's (it once did not)."""
    import json

    from ttrobot.experiments.reproduce import noise_free_camera_toml

    lab_text = Path("configs/lab.toml").read_text()
    from ttrobot.config import load_config

    lab = load_config("configs/lab.toml")
    nf = tmp_path / "nf.toml"
    nf.write_text(noise_free_camera_toml(lab_text, lab))
    out = tmp_path / "throw.json"
    step = Step("one throw", ["throw", "--seed", "1", "--json", str(out), "--config", str(nf)], out)
    run_step(step, lab, force=False)
    marker = json.loads((tmp_path / ".done-throw.json.json").read_text())
    assert marker["config_hash"] == load_config(nf).hash() != lab.hash()


def test_fig6_and_the_noise_rows_read_the_evaluations_episodes(tmp_path: Path) -> None:
    by_name = {s.name: s for s in build_steps(tmp_path, Sizes.for_throws(1000), workers=2, config=None)}
    ev = tmp_path / "evaluation"
    assert "evaluate, tracking estimator" in by_name["Fig. 6 landing"].needs
    assert {"evaluate with the residual", "evaluate, tracking estimator"} <= set(by_name["camera noise"].needs)
    fig6, tracking = by_name["Fig. 6 landing"].argv, by_name["evaluate, tracking estimator"].argv
    assert fig6[fig6.index("--seed") + 1] == tracking[tracking.index("--seed") + 1]  # the same episodes
    assert str(ev / "tracking.episodes.jsonl") in fig6
    fig5 = by_name["Fig. 5 planners"].argv
    assert fig5[fig5.index("--budget-targets") + 1] == "100"


def test_cpu_time_counts_the_workers(cfg: Config) -> None:
    from ttrobot.experiments.reproduce import cpu_time

    a = cpu_time()
    sum(i * i for i in range(200_000))
    assert cpu_time() > a
