import json

import numpy as np
import pandas as pd
import pytest

from roughnav.cli import main
from roughnav.errors import RoughnavError
from roughnav.evaluation import (
    EvaluationConfig,
    evaluate,
    make_method,
    read_table,
    sample_tasks,
    success_by_distance,
    write_table,
)
from roughnav.maze import generate_maze
from roughnav.planning import NavigatorConfig, Planner


def test_task_sets_are_at_exact_distances_and_reproducible():
    maze = generate_maze(13, 1)
    a = sample_tasks(maze, (1, 5, 10, 60), n_tasks=20, seed=3)
    b = sample_tasks(maze, (1, 5, 10, 60), n_tasks=20, seed=3)
    c = sample_tasks(maze, (1, 5, 10, 60), n_tasks=20, seed=4)
    assert a == b and a != c
    assert a.missing == (60,)
    for d in (1, 5, 10):
        assert len(a.tasks[d]) == 20
        assert all(maze.distance(t.start, t.goal) == d for t in a.tasks[d])
    starts = [maze.index_of(t.start) < maze.index_of(t.goal) for t in a.tasks[5]]
    assert 0 < sum(starts) < 20  # some pairs reversed, some not


def test_success_by_distance_is_mean_and_stderr_over_training_seeds():
    rows = []
    for seed, successes in ((0, [1, 1, 0, 0]), (1, [1, 1, 1, 1])):
        for s in successes:
            rows.append(
                {"method": "m", "maze_size": 7, "distance": 1, "train_seed": seed, "success": s}
            )
    summary = success_by_distance(pd.DataFrame(rows))
    row = summary.iloc[0]
    assert row["mean"] == pytest.approx(0.75)
    assert row["stderr"] == pytest.approx(np.std([0.5, 1.0], ddof=1) / np.sqrt(2))
    assert row["seeds"] == 2 and row["episodes"] == 8


def test_missing_distances_are_reported():
    mazes = [generate_maze(9, 0)]
    result = evaluate(make_method("random"), mazes, EvaluationConfig(distances=(1, 40), n_tasks=3))
    assert set(result.results.distance) == {1}
    assert result.missing.distance.tolist() == [40]
    summary = success_by_distance(result.results, result.missing)
    assert summary.set_index("distance").loc[40, "missing"]
    assert np.isnan(summary.set_index("distance").loc[40, "mean"])


@pytest.mark.parametrize(
    ("name", "options"),
    [
        ("random", {}),
        ("scripted", {"fail_edges": 0.3}),
        ("scripted", {"fail_edges": 0.3, "navigator": NavigatorConfig(planner=Planner.OPEN_LOOP)}),
    ],
)
def test_batched_and_one_at_a_time_evaluation_agree(name, options):
    mazes = [generate_maze(11, 0), generate_maze(11, 1)]
    method = make_method(name, **options)
    base = {"distances": (1, 5, 10), "n_tasks": 6, "noise": 0.1}
    batched = evaluate(method, mazes, EvaluationConfig(**base, batched=True), train_seeds=(0, 1))
    single = evaluate(method, mazes, EvaluationConfig(**base, batched=False), train_seeds=(0, 1))
    keys = ["maze", "train_seed", "distance", "task"]
    a = batched.results.sort_values(keys).reset_index(drop=True)
    b = single.results.sort_values(keys).reset_index(drop=True)
    pd.testing.assert_frame_equal(a, b)
    assert len(a) == 2 * 2 * 3 * 6


def test_scripted_instruments_are_perfect_on_the_true_map():
    mazes = [generate_maze(13, 2)]
    result = evaluate(make_method("scripted"), mazes, EvaluationConfig(n_tasks=10))
    assert result.results.success.all()
    assert (result.results.steps == result.results.distance).all()


def test_scripted_instruments_cross_every_edge_of_a_corridor_maze_in_the_continuous_env():
    # Inside the goal's tile the instrument steers to the centre (the reach radius's); it
    # used to push north there, and crossed about half of a corridor maze's edges.
    from roughnav.evaluation.methods import navigator_for
    from roughnav.maze.generate import make_maze

    config = EvaluationConfig(distances=(1, 3, 6), n_tasks=6, env="continuous")
    method = make_method("scripted", navigator=navigator_for("continuous", {}))  # 20 a landmark
    result = evaluate(method, [make_maze(9, 0, "paper")], config)
    assert result.results.success.all()
    assert (result.edges.successes == result.edges.attempts).all()
    assert not result.edges.deleted.any()
    assert (result.results.steps <= 7 * result.results.distance).all()  # about 6 a tile


def test_a_tile_navigator_is_refused_in_the_continuous_env():
    # make_method("scripted") carries the tile navigator (one step per landmark); in the
    # continuous env it would fail every edge silently.
    config = EvaluationConfig(distances=(1,), n_tasks=1, env="continuous")
    with pytest.raises(RoughnavError, match="method 'scripted': steps_per_landmark 1 .*>= 2"):
        evaluate(make_method("scripted"), [generate_maze(7, 0)], config)
    # Without a planner (random, HER, Map Planner) the setting is unused, and allowed.
    assert len(evaluate(make_method("random"), [generate_maze(7, 0)], config).results) == 1


def test_results_table_round_trips(tmp_path):
    result = evaluate(make_method("random"), [generate_maze(7, 0)], EvaluationConfig(n_tasks=2))
    for suffix in (".parquet", ".csv"):
        path = write_table(result.results, tmp_path / f"r{suffix}")
        back = read_table(path)
        assert back["success"].tolist() == result.results["success"].tolist()
    with pytest.raises(RoughnavError, match="use a .parquet or .csv suffix"):
        write_table(result.results, tmp_path / "r.txt")


def test_unknown_method_is_rejected():
    with pytest.raises(RoughnavError, match="unknown method 'magic'"):
        make_method("magic")


def test_cli_evaluate_json(tmp_path, capsys):
    out = tmp_path / "r.parquet"
    args = ["evaluate", "--method", "scripted", "--mazes", "9:0-1", "--distances", "1,5,99"]
    assert main([*args, "--tasks", "4", "--out", str(out), "--json"]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert payload["success_by_distance"] == {"1": 1.0, "5": 1.0, "99": None}
    assert payload["episodes"] == 16 and out.exists()
    assert ["labmaze-9-0", 99] in payload["missing"]


def test_cli_navigate_writes_figures(tmp_path, capsys):
    rollout, topo = tmp_path / "r.png", tmp_path / "t.png"
    maze = generate_maze(11, 0)
    start, goal = (tuple(int(v) for v in c) for c in (maze.free_cells[0], maze.free_cells[-1]))
    args = ["navigate", "11", "0", "--start", f"{start[0]},{start[1]}"]
    args += ["--goal", f"{goal[0]},{goal[1]}", "--fail-edges", "0.2", "--seed", "1"]
    assert main([*args, "--out", str(rollout), "--topomap-out", str(topo), "--json"]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert payload["distance"] == maze.distance(start, goal)
    assert rollout.exists() and topo.exists()
    assert len(payload["trajectory"]) == payload["steps"] + 1


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["navigate", "9", "0", "--start", "0,0", "--goal", "1,1"], "--start 0,0 is a wall"),
        (["evaluate", "--method", "magic", "--mazes", "9:0"], "unknown method 'magic'"),
        (["evaluate", "--method", "random", "--mazes", "9"], "is not SIZE:SEEDS"),
        (["evaluate", "--method", "random", "--mazes", "9:a-b"], "are not LO-HI integers"),
        (["evaluate", "--method", "random", "--mazes", "8:0"], "maze size 8 is invalid"),
        (["evaluate", "--method", "scripted", "--mazes", "9:0", "--planner", "x"], "planner"),
        (["evaluate", "--method", "random", "--mazes", "9:0", "--env", "x"], "unknown env"),
        (["evaluate", "--method", "random", "--mazes", "9:0", "--tasks", "0"], "n_tasks 0 must"),
        (["evaluate", "--method", "random", "--mazes", "9:0", "--budget", "-3"], "budget -3 must"),
    ],
)
def test_cli_bad_inputs(args, message, capsys):
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


class _Captured(Exception):
    pass


def _capture_method(monkeypatch) -> dict:
    import roughnav.evaluation as evaluation

    captured: dict = {}

    def fake(method, mazes, config, seeds):
        captured.update(method=method, mazes=mazes, seeds=seeds)
        raise _Captured

    monkeypatch.setattr(evaluation, "evaluate", fake)
    return captured


@pytest.mark.parametrize("env", ["discrete", "continuous"])
def test_the_cli_and_the_pipeline_build_the_same_method(tmp_path, monkeypatch, env):
    from roughnav.cli import main
    from roughnav.pipeline.registry import build_method

    captured = _capture_method(monkeypatch)
    ctrl, cvae = tmp_path / "c.pt", tmp_path / "v.pt"
    args = ["evaluate", "--method", "our-oracle", "--mazes", "5:0", "--env", env]
    with pytest.raises(_Captured):
        main([*args, "--controller", str(ctrl), "--cvae", str(cvae)])
    checkpoints = {"controller": str(ctrl), "cvae": str(cvae)}
    # A study entry {name: our-oracle} with no options, as the evaluate stage builds it.
    staged = build_method("our-oracle", None, "our-oracle", {}, env, checkpoints)
    assert captured["method"] == staged
    nav = staged.navigator
    assert (nav.steps_per_landmark, nav.max_failures) == (
        (20, 3) if env == "continuous" else (1, 10)
    )


def test_train_seeds_need_one_checkpoint_per_seed(tmp_path, monkeypatch, capsys):
    from roughnav.cli import main

    captured = _capture_method(monkeypatch)
    ctrl = tmp_path / "c.pt"
    args = ["evaluate", "--method", "our-oracle", "--mazes", "5:0", "--cvae", str(ctrl)]
    assert main([*args, "--controller", str(ctrl), "--train-seeds", "0,1"]) == 2
    assert "--train-seeds 0,1 needs one --controller per seed, got 1" in capsys.readouterr().err
    other = tmp_path / "d.pt"
    with pytest.raises(_Captured):
        main([*args, "--controller", str(ctrl), "--controller", str(other), "--train-seeds", "0,1"])
    method = captured["method"]
    assert dict(method.controller) == {0: str(ctrl), 1: str(other)}
    assert captured["seeds"] == (0, 1) or list(captured["seeds"]) == [0, 1]


def test_evaluate_reads_deepmind_lab_maze_files_and_globs(tmp_path, capsys):
    import json

    from roughnav.cli import main
    from roughnav.maze import generate_maze, write_dmlab

    for seed in (0, 1):
        write_dmlab(generate_maze(7, seed), tmp_path / f"maze{seed}.txt")
    base = ["evaluate", "--method", "random", "--distances", "1", "--tasks", "3", "--json"]
    assert main([*base, "--mazes", f"file:{tmp_path / 'maze0.txt'}"]) == 0
    assert json.loads(capsys.readouterr().out)["episodes"] == 3
    assert main([*base, "--mazes", f"file:{tmp_path}/maze*.txt"]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert payload["episodes"] == 6 and len(payload["mazes"]) == 2
    assert main([*base, "--mazes", f"file:{tmp_path}/none*.txt"]) == 2
    assert "no file matches" in capsys.readouterr().err


def test_the_method_registry_describes_each_method_once():
    from roughnav.evaluation import METHODS, REGISTRY
    from roughnav.pipeline.registry import PLANNING_METHODS, MethodKind, method_kind

    assert set(REGISTRY) == set(METHODS) and all(s.description for s in REGISTRY.values())
    assert PLANNING_METHODS == ("scripted", "our-oracle", "our-pred")
    assert method_kind("our-pred") == MethodKind(("cvae", "controller"), pred=True)
    assert method_kind("map-planner") == MethodKind(("map-planner",))
    assert method_kind("random") == MethodKind()
    baselines = {n: s.checkpoint for n, s in REGISTRY.items() if s.checkpoint}
    assert baselines == {"her": "her", "map-planner": "map-planner"}
