import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.env_checker import check_env

from roughnav.envs import (
    ContinuousMazeEnv,
    DiscreteMazeEnv,
    GoalMazeEnv,
    channels_to_panorama,
    panorama_to_channels,
)
from roughnav.errors import RoughnavError
from roughnav.maze import generate_maze, parse_dmlab

CORRIDOR = parse_dmlab("*******\n*     *\n*** ***\n*******\n", "corridor.txt")


def test_registered_ids_make_envs():
    for env_id in ("roughnav/Discrete-v0", "roughnav/GoalDiscrete-v0"):
        env = gym.make(env_id, size=7, maze_seed=0)
        obs, info = env.reset(seed=0)
        assert env.observation_space.contains(obs)
        assert "cell" in info


def test_walls_block_moves_and_moves_are_one_tile():
    env = DiscreteMazeEnv(maze=CORRIDOR)
    env.reset(options={"start": (1, 1), "goal": (1, 5)})
    _, reward, terminated, truncated, info = env.step(0)  # up into the wall
    assert info["cell"] == (1, 1) and reward == -1.0 and not terminated
    _, _, _, _, info = env.step(2)  # left into the wall
    assert info["cell"] == (1, 1)
    _, _, _, _, info = env.step(3)  # right
    assert info["cell"] == (1, 2)
    env.step(3)
    _, _, _, _, info = env.step(1)  # down into the side corridor
    assert info["cell"] == (2, 3)


def test_goal_gives_zero_reward_and_terminates():
    env = DiscreteMazeEnv(maze=CORRIDOR)
    obs, _ = env.reset(options={"start": (1, 1), "goal": (1, 3)})
    assert obs.shape == (8, 32, 32, 3) and obs.dtype == np.uint8
    assert np.array_equal(env.goal_panorama, env.panorama((1, 3)))
    assert env.step(3)[1:3] == (-1.0, False)
    obs, reward, terminated, truncated, info = env.step(3)
    assert (reward, terminated, truncated) == (0.0, True, False)
    assert np.array_equal(obs, env.goal_panorama) and info["is_success"]


def test_budget_truncates():
    env = DiscreteMazeEnv(maze=CORRIDOR, max_steps=5)
    env.reset(options={"start": (1, 1), "goal": (1, 5)})
    for step in range(5):
        _, _, terminated, truncated, _ = env.step(0)
        assert not terminated
        assert truncated == (step == 4)


def test_reset_samples_distinct_cells_by_seed():
    env = DiscreteMazeEnv(size=9, maze_seed=1)
    a = [env.reset(seed=s)[1] for s in range(5)]
    b = [env.reset(seed=s)[1] for s in range(5)]
    assert [(i["cell"], i["goal"]) for i in a] == [(i["cell"], i["goal"]) for i in b]
    assert all(i["cell"] != i["goal"] for i in a)


def test_start_or_goal_on_a_wall_is_rejected():
    env = DiscreteMazeEnv(maze=CORRIDOR)
    with pytest.raises(RoughnavError, match="start 0,0 is a wall"):
        env.reset(options={"start": (0, 0), "goal": (1, 1)})
    with pytest.raises(RoughnavError, match="goal 2,1 is a wall"):
        env.reset(options={"start": (1, 1), "goal": (2, 1)})


def test_naive_render_matches_the_cache():
    maze = generate_maze(7, 3)
    cached = DiscreteMazeEnv(maze=maze)
    naive = DiscreteMazeEnv(maze=maze, naive_render=True)
    for env in (cached, naive):
        env.reset(seed=4)
    for action in [0, 3, 1, 2, 3]:
        assert np.array_equal(cached.step(action)[0], naive.step(action)[0])
    naive.close()


def test_goal_env_passes_sb3_check_and_rewards_vectorised():
    env = GoalMazeEnv(size=7, maze_seed=2)
    check_env(env, warn=False)
    cells = env.maze.free_cells
    obs, _ = env.reset(options={"start": tuple(cells[0]), "goal": tuple(cells[-1])})
    assert obs["observation"].shape == (24, 32, 32)
    achieved = np.stack([obs["achieved_goal"], obs["desired_goal"]])
    desired = np.stack([obs["desired_goal"], obs["desired_goal"]])
    assert env.compute_reward(achieved, desired, None).tolist() == [-1.0, 0.0]
    assert env.compute_reward(obs["desired_goal"], obs["desired_goal"], {}) == 0.0


def test_channel_layout_round_trips():
    pano = np.random.default_rng(0).integers(0, 255, (2, 8, 4, 4, 3), dtype=np.uint8)
    channels = panorama_to_channels(pano)
    assert channels.shape == (2, 24, 4, 4)
    assert np.array_equal(channels[0, 3:6], np.moveaxis(pano[0, 1], -1, 0))
    assert np.array_equal(channels_to_panorama(channels), pano)


def test_every_cell_panorama_is_unique():
    for seed in range(3):
        env = DiscreteMazeEnv(size=13, maze_seed=seed)
        assert len({p.tobytes() for p in env.panoramas}) == len(env.panoramas)


def test_continuous_env_accelerates_collides_and_reaches():
    env = ContinuousMazeEnv(maze=CORRIDOR, reach_radius=0.3)
    obs, info = env.reset(options={"start": (1, 1), "goal": (1, 4)})
    assert obs.shape == (8, 32, 32, 3) and info["position"] == (1.5, 2.5)
    speeds = []
    for _ in range(3):
        _, _, _, _, info = env.step(3)  # accelerate east
        speeds.append(info["velocity"][0])
    assert speeds[0] > 0 and speeds[2] > speeds[0]  # acceleration, not a fixed step
    for _ in range(30):  # push north into the wall: the agent stays in the corridor
        _, _, terminated, _, info = env.step(0)
        assert env.maze.is_free(info["cell"])
        assert info["position"][1] <= 3.0 - env.physics.settings.agent_radius + 0.02
    env.reset(options={"start": (1, 1), "goal": (1, 2)})
    for _ in range(40):
        _, reward, terminated, truncated, info = env.step(3)
        if terminated:
            break
    assert terminated and reward == 0.0 and env.distance_to_goal() <= 0.3
    assert info["reached_cell"] == env.maze.index_of((1, 2))  # the tile whose centre it reached
    env.close()


def test_continuous_env_says_which_tile_centre_the_agent_is_within_reach_of():
    env = ContinuousMazeEnv(maze=CORRIDOR, reach_radius=0.3)
    _, info = env.reset(options={"start": (1, 1), "goal": (1, 4)})
    assert info["reached_cell"] == env.maze.index_of((1, 1))  # at rest on the start's centre
    seen = []
    for _ in range(40):
        _, _, terminated, _, info = env.step(3)
        x = info["position"][0] - int(info["position"][0]) - 0.5  # offset from a centre
        y = info["position"][1] - int(info["position"][1]) - 0.5
        expected = env.maze.index_of(info["cell"]) if np.hypot(x, y) <= 0.3 else -1
        assert info["reached_cell"] == expected
        seen.append(info["reached_cell"])
        if terminated:
            break
    assert -1 in seen and env.maze.index_of((1, 2)) in seen
    env.close()


def test_continuous_env_is_deterministic():
    def rollout():
        env = ContinuousMazeEnv(size=9, maze_seed=0)
        env.reset(seed=3)
        actions = np.random.default_rng(0).integers(0, 4, 40)
        frames = [env.step(int(a))[0] for a in actions]
        env.close()
        return np.stack(frames), env.physics.position

    (a, pa), (b, pb) = rollout(), rollout()
    assert np.array_equal(a, b) and np.array_equal(pa, pb)


def test_a_fresh_physics_world_given_a_state_takes_the_same_steps():
    from roughnav.maze import make_maze
    from roughnav.sim import MazePhysics, cell_centre, world_to_cell

    # What a resumed continuous run relies on: position and velocity are the whole state,
    # against the walls too.
    maze, rng = make_maze(13, 0, "paper"), np.random.default_rng(0)
    free = [tuple(int(v) for v in c) for c in np.argwhere(~maze.walls)]

    def touching(x: float, y: float) -> bool:  # the sphere (radius 0.2) at a wall
        near = [world_to_cell(maze, x + dx, y + dy) for dx, dy in ((0.21, 0), (-0.21, 0))]
        near += [world_to_cell(maze, x + dx, y + dy) for dx, dy in ((0, 0.21), (0, -0.21))]
        return not all(maze.is_free(cell) for cell in near)

    first, differed, contacts = MazePhysics(maze), 0, 0
    for _ in range(10):
        first.reset(*cell_centre(maze, free[rng.integers(len(free))]))
        for _ in range(int(rng.integers(5, 60))):
            first.step(int(rng.integers(4)))
        fresh = MazePhysics(maze)
        fresh.set_state(*first.position, *first.velocity)
        for _ in range(60):
            action = int(rng.integers(4))
            a, b = first.step(action), fresh.step(action)
            differed += not (
                np.array_equal(a, b) and np.array_equal(first.velocity, fresh.velocity)
            )
            contacts += touching(*a)
        fresh.close()
    assert differed == 0 and contacts > 50


@pytest.mark.parametrize("style", ["labmaze", "paper"])
def test_every_wall_of_a_large_maze_stops_the_sphere(style):
    from roughnav.maze import make_maze
    from roughnav.sim import MazePhysics, cell_centre, world_to_cell
    from roughnav.sim.physics import wall_boxes
    from roughnav.sim.quiet import pybullet as p

    # pybullet keeps 16 children of a compound shape; walls past the 16th had no collision.
    maze = make_maze(21, 0, style)
    physics = MazePhysics(maze)
    boxes = wall_boxes(maze)
    assert len(boxes) > 3 * 16  # several compound shapes
    for cx, cy, _, _ in boxes:  # a ray down through each wall run's centre meets a wall
        hit = p.rayTest([cx, cy, 3.0], [cx, cy, -1.0], physicsClientId=physics._client)[0]
        assert hit[0] not in (-1, physics._agent), (cx, cy)
    for cell in [tuple(int(v) for v in c) for c in np.argwhere(~maze.walls)][::7]:
        for action in range(4):  # pushed into whatever lies that way, it stays on free tiles
            physics.reset(*cell_centre(maze, cell))
            for _ in range(25):
                x, y = physics.step(action)
                assert maze.is_free(world_to_cell(maze, x, y)), (cell, action, x, y)
    physics.close()


def test_one_env_kind_everywhere_and_a_bad_one_is_one_line():
    from roughnav.baselines.her import HERConfig
    from roughnav.baselines.mapplanner import MapPlannerConfig
    from roughnav.env_kind import ENVS, EnvKind, check_env
    from roughnav.errors import RoughnavError
    from roughnav.evaluation import EvaluationConfig

    assert ENVS == ("discrete", "continuous") and check_env("continuous") is EnvKind.CONTINUOUS
    for build in (HERConfig, MapPlannerConfig, EvaluationConfig):
        with pytest.raises(
            RoughnavError, match="unknown env 'tiles': use one of discrete, continuous"
        ):
            build(env="tiles")
