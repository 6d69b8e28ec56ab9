"""``roughnav study plan``: units to compute, their estimated time from a calibration of
the study's smoke profile on this machine, and the wall time at a number of workers."""

import json
import subprocess
import sys

import pytest
from helpers import PIPELINE, TINY, TUNING, P, study_copy, write_study

from roughnav.pipeline import Workspace, resolve_study
from roughnav.pipeline.plan import Line, PlannedUnit, Work, samples, scaled, wall_time


def _roughnav(*args, cwd):
    return subprocess.run(
        [sys.executable, "-m", "roughnav", *args], cwd=cwd, capture_output=True, text=True
    )


def test_a_calibrated_plan_estimates_each_smoke_unit_within_a_factor_of_two(tmp_path):
    doc = study_copy(TUNING, name="planned", methods=[{"name": "our-oracle"}, {"name": "random"}])
    del doc["study"]["tune"]
    path = write_study(tmp_path, doc)
    plan = _roughnav("study", "plan", str(path), "--workspace", "ws", "--json", cwd=tmp_path)
    assert plan.returncode == 0, plan.stderr
    assert "calibrating on this machine" in plan.stderr
    first = json.loads(plan.stdout)
    assert first["to_compute"] == len(first["units"]) and first["uncalibrated"] == []
    estimates = {u["unit"]: u["seconds"] for u in first["units"]}

    run = _roughnav("study", "run", str(path), "--workspace", "ws", "--quiet", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert "plan: " in run.stderr  # the run says its plan's total first
    study = resolve_study(path)
    from roughnav.pipeline import expand

    ws = Workspace(tmp_path / "ws")
    measured = {u.name: ws.manifest(u)["seconds"] for u in expand(study, PIPELINE)}
    # Units of a second or more (the CVAE and the controller here): below that a unit's time
    # is start-up noise, and an estimate of it says nothing.
    timed = [n for n, seconds in measured.items() if seconds >= 1.0]
    assert {"train-cvae/default", "train/controller/our-oracle/g5/seed0"} <= set(timed)
    for name in timed:
        assert measured[name] / 2 <= estimates[name] <= 2 * measured[name], (name, measured)

    again = _roughnav("study", "plan", str(path), "--workspace", "ws", "--json", cwd=tmp_path)
    assert "calibrating" not in again.stderr  # the calibration is kept per machine kind
    cached = json.loads(again.stdout)
    assert cached["to_compute"] == 0 and {u["status"] for u in cached["units"]} == {"cached"}
    assert cached["wall_seconds"] == {"1": 0.0}


def test_a_study_without_a_smoke_profile_cannot_be_calibrated(tmp_path):
    doc = study_copy(TUNING, name="unplannable")
    del doc["study"]["tune"]
    doc["default_profile"] = "quick"
    doc["profiles"] = {"quick": {}}
    path = write_study(tmp_path, doc)
    plan = _roughnav("study", "plan", str(path), "--recalibrate", cwd=tmp_path)
    assert plan.returncode == 2
    assert "smoke" in plan.stderr and len(plan.stderr.strip().splitlines()) == 1


def test_lines_err_long_where_a_fit_would_cross_zero_or_slope_down():
    line = Line.through([(100, 2.0), (300, 4.0)])
    assert line.fixed == pytest.approx(1.0) and line.per == pytest.approx(0.01)
    # Cost a unit rising with the amount (13.9 s, then 44.7 s for 2.5x the work): the fit's
    # fixed cost is negative; the line keeps the slope, so a 17x larger unit is not planned
    # short (the line through the origin would say 2.3 ms a unit, not 2.8).
    steep = Line.through([(7255, 13.9), (18137, 44.7)])
    assert steep.fixed == 0 and steep.per == pytest.approx(30.8 / 10882)
    for amount, seconds in steep.points:
        assert steep.seconds(amount) >= seconds
    flat = Line.through([(700, 3.6), (660, 3.7)])  # noise: more work took less time
    assert flat.fixed == 0 and flat.per == pytest.approx(7.3 / 1360)
    assert Line.through([(5, 2.0)]).seconds(10) == pytest.approx(4.0)


def test_wall_time_follows_inputs_and_free_workers():
    def unit(name, seconds, inputs=()):
        return PlannedUnit(name, "train", Work("k", 1, "samples"), "to compute", seconds, inputs)

    # A 10 s training feeds two 5 s evaluations; a 20 s training stands alone.
    planned = [unit("a", 10), unit("b", 20), unit("ea", 5, ("a",)), unit("eb", 5, ("a",))]
    assert wall_time(planned, 1) == 40
    assert wall_time(planned, 2) == 20  # a, then both evaluations, beside b
    assert wall_time(planned, 8) == 20


def test_training_work_counts_replay_samples_and_calibration_doubles_the_smoke_work(tmp_path):
    assert (
        samples({"total_steps": 600, "learning_starts": 100, "update_every": 2, "batch_size": 8})
        == 2000
    )
    her = {"total_steps": 500, "learning_starts": 100, "train_freq": 4, "gradient_steps": 2}
    assert samples({**her, "batch_size": 32}) == 100 * 2 * 32
    doc = study_copy(TUNING, name="scaled")
    del doc["study"]["tune"]
    study = resolve_study(write_study(tmp_path, doc))
    double = scaled(study, 2)
    assert double.components["controller"].changes["total_steps"] == 160
    assert double.components["controller"].changes["eval_every"] == 80  # as many curve points
    assert double.components["cvae"].changes["epochs"] == 2
    assert double.cvae_data.views == 600 and double.evaluation.n_tasks == 4


def test_controller_work_counts_the_distinct_panoramas_its_updates_encode(tmp_path):
    from roughnav.pipeline.plan import ROW_WORK, encoded_panoramas, expected_distinct, work
    from roughnav.pipeline.units import expand

    assert expected_distinct(10, 1) == pytest.approx(1, rel=0.1)  # one draw, one item
    assert expected_distinct(10, 1000) == pytest.approx(10)  # every item, however many draws
    config = {"total_steps": 300, "learning_starts": 100, "update_every": 2, "batch_size": 8}
    updates, rows = 100, 8
    # A maze of 4 cells: each update encodes at most those 4 (no CVAE, so true goals only).
    small = encoded_panoramas(config, 4, "discrete", relabels=False)
    assert updates * ROW_WORK * rows < small <= updates * (4 + ROW_WORK * rows)
    # A huge maze: every observation, next observation and goal is its own panorama.
    huge = encoded_panoramas(config, 10**9, "discrete", relabels=False)
    assert huge == pytest.approx(updates * (3 + ROW_WORK) * rows, rel=1e-3)
    # Generated goals come from a pool of several a cell: more distinct goals than true ones.
    pooled = {**config, "relabel_proportion": 0.5, "pool_size": 4}
    assert encoded_panoramas(pooled, 20, "discrete", True) > encoded_panoramas(
        pooled, 20, "discrete", False
    )
    # Continuous replay frames are all distinct, whatever the maze.
    assert encoded_panoramas(config, 4, "continuous", False) >= updates * 2 * rows
    # A study's training unit in a larger maze is more work than the same one in a smaller.
    amounts = {}
    for size in (7, 13):
        doc = study_copy(TUNING, name=f"work{size}")
        del doc["study"]["tune"]
        doc["study"]["groups"] = [{"name": "g", "train": [f"{size}:0"], "evaluate": [f"{size}:0"]}]
        units = expand(resolve_study(write_study(tmp_path, doc)), PIPELINE)
        by_key = {u.key: u for u in units}
        (train,) = [u for u in units if u.stage == "train"]
        job = work(train, by_key)
        assert job.measure == "panoramas" and job.kind == "train/controller/discrete"
        amounts[size] = job.amount
    assert amounts[13] > 1.2 * amounts[7]


def test_an_evaluation_is_planned_at_the_episode_lengths_finished_evaluations_took(
    tmp_path, monkeypatch, finished
):
    """Before any evaluation of its kind finished, an evaluation is planned at its budget
    ('at most'); after, at the mean steps episodes took at each distance and budget. A
    distance longer than a maze's longest path has no episode."""
    import pandas as pd

    from roughnav.pipeline import plan
    from roughnav.pipeline.units import expand

    # The session's finished tiny study recorded its evaluations' lengths.
    seen = plan.load_episode_steps()
    assert set(seen["evaluate/random/discrete"][10]) == {1, 2}
    assert 1 <= seen["evaluate/random/discrete"][10][1] <= 10

    monkeypatch.setenv("ROUGHNAV_CACHE_DIR", str(tmp_path / "cache"))
    doc = study_copy(TINY, name="lengths")
    doc["study"]["methods"] = [{"name": "random"}]
    doc["study"]["seeds"] = [0]
    doc["study"]["evaluation"] = {"distances": [1, 2, 40], "n_tasks": 4, "budget": 10}
    units = expand(resolve_study(write_study(tmp_path, doc)), PIPELINE)
    by_key = {u.key: u for u in units}
    (unit,) = [u for u in units if u.stage == "evaluate"]
    before = plan.work(unit, by_key, plan.load_episode_steps())
    # Two mazes, d = 1 and 2 (no pair 40 apart in a 5x5 maze), 4 tasks each, budget 10.
    assert (before.amount, before.measure) == (2 * 2 * 4 * 10, "episode steps at most")
    results = pd.DataFrame({"distance": [1, 1, 2, 2], "steps": [1, 3, 4, 30]})
    plan.record_episode_steps("evaluate/random/discrete", 10, results)
    plan.record_episode_steps("evaluate/random/discrete", 50, results.assign(steps=50))
    lengths = plan.load_episode_steps()
    assert lengths["evaluate/random/discrete"] == {10: {1: 2.0, 2: 17.0}, 50: {1: 50.0, 2: 50.0}}
    after = plan.work(unit, by_key, lengths)
    # Mean 2 steps at d = 1; 17 at d = 2 is over the budget of 10, so 10.
    assert (after.amount, after.measure) == (2 * 4 * (2 + 10), "episode steps")


def test_a_calibration_whose_smoke_unit_fails_is_a_one_line_error(tmp_path, monkeypatch, capsys):
    from roughnav.cli import main
    from roughnav.pipeline import runner

    def failing(study, *args, **kwargs):
        summary = runner.RunSummary()
        summary.statuses["train/controller"] = "failed"
        summary.errors["train/controller"] = "Traceback (most recent call last):\nValueError: boom"
        return summary

    monkeypatch.setattr(runner, "run_study", failing)
    doc = study_copy(TUNING, name="failing")
    del doc["study"]["tune"]
    path = write_study(tmp_path, doc)
    args = ["study", "plan", str(path), "--workspace", str(tmp_path / "ws"), "--recalibrate"]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].endswith("unit train/controller failed: ValueError: boom") and len(err) == 2


def test_with_a_calibration_a_run_says_its_plan_once_and_an_early_error_stays_one_line(
    tmp_path, capsys, monkeypatch
):
    from helpers import UNTRAINED

    from roughnav.cli import main
    from roughnav.pipeline import plan as costs

    monkeypatch.setenv("ROUGHNAV_CACHE_DIR", str(tmp_path / "cache"))
    path = write_study(tmp_path, UNTRAINED)
    kinds = ("evaluate/random/discrete", "evaluate/scripted/discrete", "report")
    costs.save_calibration(1, {kind: Line(1.0, 0.0) for kind in kinds})
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    assert main(["study", "run", str(path), "--workspace", str(blocker / "ws")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "not writable" in err  # no plan line before it
    assert main(["study", "run", str(path), "--workspace", str(tmp_path / "ws"), "-q"]) == 0
    lines = [line for line in capsys.readouterr().err.splitlines() if line.startswith("plan: ")]
    assert lines == ["plan: 5 units to compute, about 5 s of unit time, 5 s at 1 worker(s)"]


def test_each_worker_count_is_timed_at_the_threads_its_units_would_get(
    tmp_path, capsys, monkeypatch
):
    from helpers import UNTRAINED

    from roughnav.cli import main
    from roughnav.pipeline import plan as costs

    monkeypatch.setenv("ROUGHNAV_CACHE_DIR", str(tmp_path / "cache"))
    # Four cores: one worker's units get 4 threads, two workers' units 2 each.
    monkeypatch.setattr(costs, "default_threads", lambda study, workers=1: 4 // workers)
    kinds = ("evaluate/random/discrete", "evaluate/scripted/discrete", "report")
    fast, slow = {k: Line(1.0, 0.0) for k in kinds}, {k: Line(3.0, 0.0) for k in kinds}
    costs.save_calibration(4, fast)
    costs.save_calibration(2, slow)
    path = write_study(tmp_path, UNTRAINED)
    args = ["study", "plan", str(path), "--workspace", str(tmp_path / "ws"), "--json"]
    assert main([*args, "--workers", "1", "--workers", "2"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["threads"] == 4 and out["threads_at"] == {"1": 4, "2": 2}
    study, ws = resolve_study(path), Workspace(tmp_path / "ws")
    at_two = costs.plan_units(study, PIPELINE, ws, slow)
    assert out["wall_seconds"]["2"] == pytest.approx(costs.wall_time(at_two, 2))
    # Not the one-worker calibration divided over two workers.
    assert out["wall_seconds"]["2"] > costs.wall_time(
        costs.plan_units(study, PIPELINE, ws, fast), 2
    )
    assert out["seconds"] == pytest.approx(5.0)  # unit time at the first count's threads
    assert main([*args[:-1], "--workers", "1", "--workers", "2"]) == 0
    assert "at 2 workers (2 thread(s) a unit)" in capsys.readouterr().out


def test_a_search_plan_has_each_grid_trials_units_and_shares_the_cvae(tmp_path):
    from roughnav.pipeline.plan import EARLIER, plan_search, search_summary
    from roughnav.pipeline.tune_schema import TuneSampler
    from roughnav.pipeline.tuning import planned_params

    grid = {"space": {P: {"type": "categorical", "choices": [0.0, 0.5, 1.0]}}}
    doc = study_copy(TUNING, name="searched")
    doc["study"]["tune"].update({**grid, "sampler": {"kind": "grid"}, "n_trials": 8})
    study = resolve_study(write_study(tmp_path, doc))
    assert planned_params(study.tune) == [{P: 0.0}, {P: 0.5}, {P: 1.0}]  # the grid, not 8
    tpe = study.tune.model_copy(update={"sampler": TuneSampler(kind="tpe"), "n_trials": 2})
    assert planned_params(tpe) == [{P: 0.0}, {P: 0.5}]  # TPE: the choices in turn

    one_second = Line(fixed=1.0, per=0.0)
    lines = {k: one_second for k in ("collect", "train-cvae", "train/controller/discrete")}
    trials = plan_search(study, PIPELINE, Workspace(tmp_path / "ws"), lines)
    assert [t.params for t in trials] == [{P: 0.0}, {P: 0.5}, {P: 1.0}]
    stages = [[(u.stage, u.status) for u in t.units] for t in trials]
    assert (
        stages[0]
        == [("collect", "to compute"), ("train-cvae", "to compute")] + [("train", "to compute")] * 2
    )  # two seeds a trial; no evaluation (the objective is one-step success)
    assert (
        stages[1]
        == stages[2]
        == [("collect", EARLIER), ("train-cvae", EARLIER)] + [("train", "to compute")] * 2
    )
    summary = search_summary(trials, [1, 2])
    assert summary["n_trials"] == 3 and summary["to_compute"] == 8 and summary["seconds"] == 8
    # A trial at a time: at 2 workers trial 0 takes data, CVAE, then both seeds (3 s), each
    # later trial its two seeds side by side (1 s).
    assert summary["wall_seconds"] == {"1": 8.0, "2": 5.0}


def test_study_plan_tune_plans_the_search_and_a_study_without_one_is_an_error(
    tmp_path, monkeypatch
):
    from roughnav.pipeline.plan import save_calibration

    # A calibration of a second a unit, in a cache of its own (nothing is timed here).
    monkeypatch.setenv("ROUGHNAV_CACHE_DIR", str(tmp_path / "cache"))
    kinds = ("collect", "train-cvae", "train/controller/discrete")
    save_calibration(1, {k: Line(fixed=1.0, per=0.0) for k in kinds})
    doc = study_copy(TUNING, name="searched")
    doc["study"]["tune"].update({"n_trials": 2})
    path = write_study(tmp_path, doc)
    plan = _roughnav("study", "plan", str(path), "--tune", "--json", cwd=tmp_path)
    assert plan.returncode == 0, plan.stderr
    assert "calibrating" not in plan.stderr
    payload = json.loads(plan.stdout)
    # TPE's draws are unknown before it runs: the range's two quantile midpoints stand in.
    assert payload["trials"] == [
        {"trial": 0, "params": {P: 0.25}},
        {"trial": 1, "params": {P: 0.75}},
    ]
    trained = [u for u in payload["units"] if u["stage"] == "train"]
    assert [u["trial"] for u in trained] == [0, 0, 1, 1]
    assert payload["to_compute"] == 6 and payload["n_trials"] == 2 and payload["uncalibrated"] == []
    assert payload["seconds"] == 6.0 and payload["wall_seconds"] == {"1": 6.0}
    del doc["study"]["tune"]
    plain = write_study(tmp_path, study_copy(doc, name="plain"))
    bad = _roughnav("study", "plan", str(plain), "--tune", cwd=tmp_path)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1
    assert "--tune" in bad.stderr and "no 'tune:' section" in bad.stderr
