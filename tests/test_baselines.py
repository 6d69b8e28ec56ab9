import numpy as np
import pytest
import torch
from torch import nn

from roughnav.baselines.her import HERConfig, HERController, load_her, make_her_model
from roughnav.baselines.mapplanner import (
    MapPlannerConfig,
    MapPlannerController,
    choose_subgoal,
    clip_edges,
    farthest_point_sampling,
    load_map_planner,
    q_to_steps,
    select_landmarks,
    shortest_route,
    value_iteration,
)
from roughnav.baselines.mapplanner.uvfa import normaliser
from roughnav.envs import GoalMazeEnv
from roughnav.errors import RoughnavError
from roughnav.evaluation import EvaluationConfig, evaluate, make_method
from roughnav.maze import generate_maze
from roughnav.planning import run_lockstep
from roughnav.sim.renderer import cell_centre, world_to_cell


def test_farthest_point_sampling_spreads_landmarks():
    rng = np.random.default_rng(0)
    cluster = rng.normal(0.0, 0.01, size=(50, 2))
    corners = np.array([[10.0, 0.0], [0.0, 10.0], [10.0, 10.0]])
    points = np.concatenate([cluster, corners])
    picked = set(farthest_point_sampling(points, 4, np.random.default_rng(1)).tolist())
    assert {50, 51, 52} <= picked  # all three far corners, one point of the cluster
    assert len(picked & set(range(50))) == 1
    landmarks = select_landmarks(points, initial_sample=53, n_landmarks=4, rng=rng)
    assert len(landmarks) == 4 and len({tuple(p) for p in landmarks}) == 4


def test_clipping_keeps_each_nodes_nearest_incoming_edge():
    w = np.array(
        [
            [0.0, 1.0, 9.0, 2.0],
            [1.0, 0.0, 7.0, 8.0],
            [6.0, 9.0, 0.0, 1.0],
            [2.0, 8.0, 1.0, 0.0],
        ]
    )
    out = clip_edges(w, clip=1.5, goal=3)
    # 3 is the goal: its outgoing edges go (3->2 included). Node 2's remaining incoming edges
    # (0->2: 9, 1->2: 7) are past the clip; the nearest, 1->2, is kept.
    assert np.isinf(out[3]).all()
    assert out[1, 2] == 7.0 and np.isinf(out[0, 2])
    assert out[0, 1] == 1.0 and out[1, 0] == 1.0 and out[2, 3] == 1.0
    assert np.isinf(out[0, 3]) and np.isinf(out[1, 3])  # past the clip, not the nearest
    assert np.isinf(np.diag(out)).all()


def _maze_distance_table(maze, cells):
    return np.array([[maze.distance(a, b) for b in cells] for a in cells], dtype=float)


def test_plan_follows_the_shortest_landmark_route_of_a_known_distance_table():
    maze = generate_maze(9, 2)
    cells = [tuple(int(v) for v in c) for c in maze.free_cells]
    table = _maze_distance_table(maze, cells)
    goal = len(cells) - 1
    weights = clip_edges(table, clip=1.0, goal=goal)  # only tile neighbours stay connected
    to_goal = value_iteration(weights, goal, iterations=100)
    np.testing.assert_allclose(to_goal, table[:, goal])
    route = shortest_route(weights, 0, goal)
    assert len(route) - 1 == table[0, goal]
    assert all(table[a, b] == 1 for a, b in zip(route, route[1:], strict=False))
    # A cold softmax picks a node on a shortest route; the goal itself once it is near.
    rng = np.random.default_rng(0)
    node = choose_subgoal(table[0], to_goal, goal, goal_near=0.5, heat=1e-6, rng=rng)
    assert table[0, node] + to_goal[node] == table[0, goal]
    assert choose_subgoal(table[0], to_goal, goal, goal_near=99, heat=1.0, rng=rng) == goal


def test_value_iteration_stops_at_its_round_count():
    chain = np.full((4, 4), np.inf)
    for i in range(3):
        chain[i, i + 1] = 1.0
    assert np.isinf(value_iteration(chain, 3, iterations=2)[0])
    assert value_iteration(chain, 3, iterations=3)[0] == 3.0


class ExactQ(nn.Module):
    """A hand-built UVFA: Q(s, a, g) = -(1 - gamma^D(s', g)) / (1 - gamma) from maze distances."""

    def __init__(self, maze, gamma):
        super().__init__()
        self.maze, self.gamma, self.state_dim = maze, gamma, 2
        self.scale = torch.as_tensor(normaliser(maze)[0])

    def forward(self, states, goals):
        out = torch.empty(len(states), 4)
        for i, (s, g) in enumerate(zip(states * self.scale, goals * self.scale, strict=True)):
            cell = world_to_cell(self.maze, float(s[0]), float(s[1]))
            target = world_to_cell(self.maze, float(g[0]), float(g[1]))
            for a in range(4):
                d = self.maze.distance(self.maze.step(cell, a), target)
                out[i, a] = -(1 - self.gamma**d) / (1 - self.gamma)
        return out


def test_q_is_read_as_step_counts():
    gamma = 0.98
    q = -(1 - gamma ** np.array([0, 1, 5, 30])) / (1 - gamma)  # 1, 2, 6 and 31 actions
    np.testing.assert_allclose(q_to_steps(q, gamma), [1, 2, 6, 31], atol=1e-6)
    assert np.isinf(q_to_steps(np.array([-1.0 / (1 - gamma)]), gamma)[0])


def test_map_planner_with_an_exact_q_walks_shortest_paths():
    maze = generate_maze(9, 2)
    config = MapPlannerConfig(n_landmarks=30, clip=2.0, goal_near=3.0, heat=1e-3)
    controller = MapPlannerController(ExactQ(maze, config.gamma), config, maze, pool=None)
    assert not controller.seen and len(controller.landmarks) <= config.seed_states
    cells = [tuple(int(v) for v in c) for c in maze.free_cells]
    start, goal = max(((a, b) for a in cells for b in cells), key=lambda p: maze.distance(*p))
    cell, steps = start, 0
    goal_xy = np.array([cell_centre(maze, goal)], np.float32)
    while cell != goal and steps < 100:
        state = np.array([cell_centre(maze, cell)], np.float32)
        cell = maze.step(cell, int(controller.act_from_states(state, goal_xy, [0])[0]))
        steps += 1
    assert cell == goal and steps == maze.distance(start, goal)


def test_map_planner_trains_checkpoints_and_evaluates(tmp_path):
    from roughnav.baselines.entry import run_map_planner_training
    from roughnav.baselines.mapplanner import map_planner_config

    config = map_planner_config("smoke")
    summary = run_map_planner_training(config, [(7, 0)], tmp_path)
    assert {"success_rate", "loss", "epsilon"} <= set(summary["metrics"])
    trained = load_map_planner(summary["checkpoint"])
    maze = generate_maze(7, 0)
    assert maze.digest in trained.pools and trained.config == config
    method = make_method("map-planner", checkpoint=summary["checkpoint"], n_landmarks=10)
    cfg = EvaluationConfig(distances=(1, 3), n_tasks=5, budget=30)
    a = evaluate(method, [maze, generate_maze(7, 1)], cfg).results
    b = evaluate(method, [maze, generate_maze(7, 1)], cfg).results
    assert len(a) == 20 and set(a.method) == {"map-planner"}
    assert a.equals(b)  # seeded subgoal draws


def test_map_planner_config_errors():
    with pytest.raises(RoughnavError, match="unknown env"):
        MapPlannerConfig(env="flying")
    with pytest.raises(RoughnavError, match="unknown map-planner option"):
        make_method("map-planner", checkpoint="x.pt", temperature=3)
    with pytest.raises(RoughnavError, match="does not exist"):
        make_method("map-planner", checkpoint="missing.pt")


class FixedGoalEnv(GoalMazeEnv):
    """Always the same far goal, so a sampled goal differs from it only when relabelled."""

    def reset(self, *, seed=None, options=None):
        cells = self.maze.free_cells
        return super().reset(
            seed=seed, options={"start": tuple(cells[0]), "goal": tuple(cells[-1])}
        )


@pytest.mark.parametrize("p", [0.0, 0.5, 0.8])
def test_her_relabel_ratio_sets_the_relabelled_fraction(p):
    maze = generate_maze(7, 0)
    config = HERConfig(relabel_ratio=p, learning_starts=2_000, episode_length=10, buffer_size=500)
    env = FixedGoalEnv(maze=maze, max_steps=config.episode_length)
    model = make_her_model([maze], config, env=env)
    model.learn(total_timesteps=400)  # before learning_starts: filling only
    goal = env.panorama(tuple(maze.free_cells[-1])).transpose(0, 3, 1, 2).reshape(24, 32, 32)
    samples = model.replay_buffer.sample(4_000)
    desired = samples.observations["desired_goal"].numpy()  # raw 0..255, as floats
    relabelled = np.any(np.abs(desired - goal[None]) > 0.5, axis=(1, 2, 3)).mean()
    assert relabelled == pytest.approx(p, abs=0.04)


@pytest.mark.slow
def test_her_trains_checkpoints_without_env_and_evaluates(tmp_path):
    from roughnav.baselines.entry import run_her_training
    from roughnav.baselines.her import her_config

    config = her_config("smoke")
    summary = run_her_training(config, [(5, 0)], tmp_path)
    assert "success_rate" in summary["metrics"] and summary["history"]
    loaded = load_her(summary["checkpoint"])
    assert loaded.config == config
    # The head's first layers follow the precision the CPU allows, like our controller's.
    from roughnav.learned.bf16 import Bf16Linear
    from roughnav.learned.precision import resolve_precision

    bf16 = resolve_precision(config.precision) == "bfloat16"
    assert loaded.precision == summary["runtime"]["precision"]
    assert isinstance(loaded.policy.q_net.q_net[0], Bf16Linear) == bf16
    assert isinstance(loaded.policy.q_net_target.q_net[0], Bf16Linear) == bf16
    forced = load_her(summary["checkpoint"], precision="bfloat16")
    assert isinstance(forced.policy.q_net.q_net[0], Bf16Linear)
    assert forced.policy.q_net.features_extractor.bf16
    maze = generate_maze(5, 0)
    env = GoalMazeEnv(maze=maze)
    obs, _ = env.reset(seed=0)
    a = loaded.policy.predict(obs, deterministic=True)[0]
    panorama = env.panorama(env.cell)[None]
    controller = HERController(loaded.policy)
    assert controller.act(panorama, env.goal_panorama[None], [0])[0] == a
    method = make_method("her", checkpoint=summary["checkpoint"], epsilon=0.1)
    cfg = EvaluationConfig(distances=(1, 2), n_tasks=4, budget=20)
    results = evaluate(method, [maze], cfg).results
    assert len(results) == 8 and results.success.dtype == bool
    assert results.equals(evaluate(method, [maze], cfg).results)


def test_her_config_errors():
    with pytest.raises(RoughnavError, match="learning_starts"):
        HERConfig(learning_starts=10, episode_length=50)
    with pytest.raises(RoughnavError, match="relabel_ratio"):
        HERConfig(relabel_ratio=1.0)
    with pytest.raises(RoughnavError, match="not a HER checkpoint"):
        torch.save({"kind": "other"}, "/tmp/roughnav-not-her.pt")
        load_her("/tmp/roughnav-not-her.pt")


def test_state_controllers_get_true_states_from_the_navigator():
    from roughnav.envs import DiscreteMazeEnv
    from roughnav.planning import NavigatorConfig, Planner, TopologicalMap, navigate
    from roughnav.roughmap import RoughMap

    maze = generate_maze(7, 0)
    seen = []

    class Recorder:
        def act_from_states(self, states, goal_states, keys):
            seen.append((states.copy(), goal_states.copy()))
            return np.zeros(len(states), dtype=int)

        def reach_probability(self, observations, goals, keys):
            return None

    cells = [tuple(int(v) for v in c) for c in maze.free_cells]
    env = DiscreteMazeEnv(maze=maze, max_steps=3)
    episode = navigate(
        env,
        TopologicalMap(RoughMap.from_maze(maze)),
        None,
        NavigatorConfig(planner=Planner.NONE, budget=3),
        cells[0],
        cells[-1],
    )
    run_lockstep([episode], Recorder())
    assert len(seen) == 3
    np.testing.assert_allclose(seen[0][0][0], cell_centre(maze, cells[0]))
    np.testing.assert_allclose(seen[0][1][0], cell_centre(maze, cells[-1]))


@pytest.mark.parametrize("method", ["her", "map-planner", "random"])
def test_every_baseline_runs_on_the_continuous_env(method, tmp_path):
    from dataclasses import replace

    from roughnav.baselines.entry import run_her_training, run_map_planner_training
    from roughnav.baselines.her import her_config
    from roughnav.baselines.mapplanner import map_planner_config

    options = {}
    if method == "her":
        cfg = her_config("smoke", env="continuous", total_steps=100)
        options["checkpoint"] = run_her_training(cfg, [(5, 0)], tmp_path)["checkpoint"]
    elif method == "map-planner":
        cfg = replace(map_planner_config("smoke", env="continuous", threshold=0.3), clip=15.0)
        options["checkpoint"] = run_map_planner_training(cfg, [(5, 0)], tmp_path)["checkpoint"]
    config = EvaluationConfig(env="continuous", distances=(1,), n_tasks=2, budget=15)
    results = evaluate(make_method(method, **options), [generate_maze(5, 0)], config).results
    assert len(results) == 2 and (results.steps <= 15).all()


@pytest.mark.slow
def test_cli_trains_and_evaluates_baselines(tmp_path, capsys):
    import json

    from roughnav.cli import main

    out = tmp_path / "mp"
    args = ["train", "map-planner", "--config", "smoke", "--mazes", "7:0", "--out", str(out)]
    assert main([*args, "--json"]) == 0
    checkpoint = json.loads(capsys.readouterr().out)["checkpoint"]
    base = ["evaluate", "--mazes", "7:0", "--distances", "1,2", "--tasks", "3", "--json"]
    assert main([*base, "--method", "map-planner", "--checkpoint", checkpoint]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert payload["episodes"] == 6 and set(payload["success_by_distance"]) == {"1", "2"}
    train = ["--train-config", "smoke", "--train-out", str(tmp_path / "her")]
    assert main([*base, "--method", "her", *train, "--epsilon", "0.1"]) == 0
    assert json.loads(capsys.readouterr().out)["episodes"] == 6
    assert (tmp_path / "her" / "her.pt").is_file()


@pytest.mark.parametrize(
    "args, message",
    [
        (["evaluate", "--method", "her", "--mazes", "7:0"], "needs --checkpoint or --train-config"),
        (
            ["evaluate", "--method", "map-planner", "--mazes", "7:0", "--train-config", "fast"],
            "unknown map-planner config 'fast'",
        ),
        (["evaluate", "--method", "random", "--mazes", "7:0", "--epsilon", "0.2"], "--epsilon"),
        (["train", "her", "--config", "quick", "--env", "continuous"], "is for the discrete env"),
        (["train", "map-planner", "--env", "water"], "unknown env 'water'"),
    ],
)
def test_cli_baseline_bad_inputs(args, message, capsys):
    from roughnav.cli import main

    assert main(args) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
