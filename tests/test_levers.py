"""The levers beyond the paper: map-noise augmentation, a noisy relabel pool,
hindsight relabelling."""

from dataclasses import replace

import numpy as np
import pytest
import torch

from roughnav.learned.controller import CONTROLLER_CONFIGS, generate_pool, train_controller
from roughnav.learned.controller.replay import IndexReplay, PixelReplay
from roughnav.learned.controller.train import FrameMemory, hindsight_frames, hindsight_goals
from roughnav.learned.cvae import CVAE, CVAE_CONFIGS, CVAEGenerator, collect_views
from roughnav.maze import generate_maze
from roughnav.roughmap import noisy_patches


@pytest.mark.parametrize("p", [0.05, 0.2])
def test_noise_augmentation_pairs_noisy_patches_with_true_views(p):
    ds = collect_views(((7, 0), (7, 1)), n_views=2000, seed=0)
    idx = np.arange(len(ds))
    views, patches, dirs = ds.batch(idx)
    noisy_views, noisy, noisy_dirs = ds.batch(idx, patch_noise=p, rng=np.random.default_rng(1))
    assert np.array_equal(views, noisy_views) and np.array_equal(dirs, noisy_dirs)  # true views
    share = float(np.mean(noisy != patches))  # entries that differ from the true patch
    assert abs(share - p) < 0.01, share
    assert set(np.unique(noisy)) <= {0, 1}
    assert np.mean(np.any(noisy != patches, axis=1)) == pytest.approx(1 - (1 - p) ** 9, abs=0.03)
    assert np.array_equal(ds.batch(idx, 0.0, np.random.default_rng(1))[1], patches)


def test_noisy_patches_rejects_a_bad_proportion():
    from roughnav.errors import RoughnavError

    with pytest.raises(RoughnavError, match="outside"):
        noisy_patches(np.zeros((2, 9), dtype=np.uint8), 1.5, np.random.default_rng(0))


def test_a_noisy_relabel_pool_draws_several_goals_even_at_z_zero():
    maze = generate_maze(5, 0)
    config = CVAE_CONFIGS["default"]
    torch.manual_seed(0)
    generator = CVAEGenerator(CVAE(config.arch), config)
    exact = generate_pool(generator, maze, pool_size=4, seed=0)
    noisy = generate_pool(generator, maze, pool_size=4, seed=0, patch_noise=0.05)
    assert exact.shape[1] == 1 and noisy.shape[1] == 4
    differs = [
        not np.array_equal(noisy[i, 0], noisy[i, k]) for i in range(len(noisy)) for k in (1, 2, 3)
    ]
    assert any(differs) and not all(differs)  # some draws kept the exact patch
    again = generate_pool(generator, maze, pool_size=4, seed=0, patch_noise=0.05)
    assert np.array_equal(noisy, again)


def test_hindsight_relabels_moves_with_the_cell_reached():
    replay = IndexReplay(1000)
    rng = np.random.default_rng(0)
    for _ in range(1000):
        cell = int(rng.integers(20))
        moved = rng.random() < 0.7
        replay.add(0, cell, int(rng.integers(4)), (cell + 1) % 20 if moved else cell, 19 - cell)
    batch = replay.sample(4000, np.random.default_rng(1))
    out = hindsight_goals(batch, 0.5, np.random.default_rng(2))
    changed = out.goal_cell != batch.goal_cell
    assert np.all(out.goal_cell[changed] == out.next_cell[changed])
    assert np.all(out.done[changed]) and np.all(out.reward[changed] == 0.0)
    bumps = batch.next_cell == batch.cell
    assert not np.any(changed & bumps)  # a move into a wall keeps its goal
    moving = ~bumps & (batch.goal_cell != batch.next_cell)
    assert np.mean(changed[moving]) == pytest.approx(0.5, abs=0.04)
    assert hindsight_goals(batch, 0.0, np.random.default_rng(2)) is batch


def test_hindsight_frames_relabel_only_steps_that_arrived_at_a_tile_centre():
    memory = FrameMemory(2000, (2,))
    rng = np.random.default_rng(0)
    frame = np.zeros(2, dtype=np.uint8)
    memory.begin(frame, {"reached_cell": 3})  # an episode starts at a tile centre
    stream = []
    for _ in range(2000):
        at = int(rng.choice([-1, -1, 5, 6]))
        memory.add(0, int(rng.integers(4)), frame, {"reached_cell": at}, 9, False)
        stream.append(at)
    stored = memory.replay.state_dict()["ints"][:, 4]
    previous = np.array([3, *stream[:-1]])
    arrived = np.array(stream) != previous
    # Arriving at a centre counts; staying within reach of it, or being between, does not.
    assert np.array_equal(stored, np.where(arrived, stream, -1))
    batch = memory.replay.sample(4000, np.random.default_rng(1))
    out = hindsight_frames(batch, 0.5, np.random.default_rng(2))
    changed = out.goal_cell != batch.goal_cell
    assert np.all(out.goal_cell[changed] == batch.reached_cell[changed])
    assert np.all(out.done[changed]) and np.all(out.reward[changed] == 0.0)
    assert not np.any(changed & (batch.reached_cell < 0))
    assert np.mean(changed[batch.reached_cell >= 0]) == pytest.approx(0.5, abs=0.04)
    assert not np.any(out.done[~changed])  # the others keep their goal and reward
    assert hindsight_frames(batch, 0.0, np.random.default_rng(2)) is batch


def test_a_pixel_replay_state_saved_without_reached_cells_reads_as_none_reached():
    replay = PixelReplay(8, (2,))
    replay.start_episode(np.zeros(2, dtype=np.uint8))
    for t in range(5):
        replay.add(t % 4, np.full(2, t, dtype=np.uint8), 0, 1, False, reached_cell=t)
    state = replay.state_dict()
    state["ints"] = state["ints"][:, :4]  # as written before the column existed
    again = PixelReplay(8, (2,))
    again.load_state_dict(state)
    batch = again.sample(20, np.random.default_rng(0))
    assert np.all(batch.reached_cell == -1)
    assert np.array_equal(batch.action, replay.sample(20, np.random.default_rng(0)).action)


@pytest.mark.parametrize("env", ["discrete", "continuous"])
def test_hindsight_training_relabels_in_both_envs(env, monkeypatch):
    import roughnav.learned.controller.train as train

    maze = generate_maze(7, 0)
    config = replace(
        CONTROLLER_CONFIGS["quick" if env == "discrete" else "continuous"],
        total_steps=100,
        learning_starts=40,
        eval_every=100,
        eval_tasks=2,
        batch_size=32,
        update_every=4,
        relabel_proportion=0.0,
        hindsight=0.5,
        goal_distance=3,
        episode_length=20,
        precision="float32",
    )
    relabelled = []
    real = train._relabel_reached

    def spy(batch, reached, proportion, rng):
        out = real(batch, reached, proportion, rng)
        relabelled.append(int(np.sum(out.goal_cell != batch.goal_cell)))
        return out

    monkeypatch.setattr(train, "_relabel_reached", spy)
    result = train_controller([maze], config, env=env)
    assert result.history[-1]["train/updates"] > 0
    assert len(relabelled) == result.history[-1]["train/updates"] and sum(relabelled) > 0


@pytest.fixture(scope="module")
def retrieval_index():
    from roughnav.planning.retrieval import RetrievalConfig, RetrievalGenerator
    from roughnav.sim import default_cache

    mazes = [generate_maze(7, 0), generate_maze(7, 1), generate_maze(9, 0)]
    panoramas = [default_cache().get(m) for m in mazes]
    return mazes, RetrievalGenerator(mazes, panoramas, RetrievalConfig(radius=2, temperature=2.0))


def test_a_retrieved_relabel_pool_holds_other_mazes_true_views(retrieval_index):
    from roughnav.roughmap import RoughMap

    mazes, index = retrieval_index
    maze = mazes[0]
    pool = generate_pool(index, maze, pool_size=3, seed=0)
    assert pool.shape[:2] == (len(maze.free_cells), 3) and pool.shape[2:] == index.views.shape[1:]
    own = index.owner == 0
    others = {v.tobytes() for v in index.views[~own]}
    assert all(pool[i, k].tobytes() in others for i in range(len(pool)) for k in range(3))
    # Drawn as navigation draws a landmark: from the best-matching windows, a few flips away.
    exact = RoughMap.from_maze(maze)
    cell = tuple(maze.free_cells[4])
    d = np.where(own, np.inf, index.distances(exact, cell))
    drawn = [
        int(np.flatnonzero((index.views == pool[4, k]).all(axis=(1, 2, 3, 4)))[0]) for k in range(3)
    ]
    assert np.mean([d[i] - d.min() for i in drawn]) < np.mean(d[~own] - d.min())
    assert not np.array_equal(pool[:, 0], pool[:, 1])  # k draws, not k copies
    assert np.array_equal(pool, generate_pool(index, maze, pool_size=3, seed=0))  # seeded
    assert not np.array_equal(pool, generate_pool(index, maze, pool_size=3, seed=1))
    noisy = generate_pool(index, maze, pool_size=3, seed=0, patch_noise=0.2)
    assert not np.array_equal(noisy, pool)  # the window is read off a noisy map


@pytest.mark.slow
def test_the_controller_trains_on_a_retrieved_pool_and_a_bad_source_is_refused(retrieval_index):
    from roughnav.errors import RoughnavError

    mazes, index = retrieval_index
    config = replace(
        CONTROLLER_CONFIGS["quick"],
        pred=True,
        total_steps=100,
        learning_starts=40,
        eval_every=100,
        eval_tasks=10,
        batch_size=8,
        pool_source="retrieval",
        precision="float32",
    )
    result = train_controller([mazes[0]], config, generator=index)
    row = result.history[-1]
    assert row["train/updates"] > 0 and 0.0 <= row["eval/one_step_success"] <= 1.0
    with pytest.raises(
        RoughnavError, match="unknown pool_source 'dream': use one of cvae, retrieval"
    ):
        replace(config, pool_source="dream")


def test_the_retrieval_pool_index_is_the_navigators_default_one(monkeypatch, tmp_path):
    import roughnav.planning.retrieval as retrieval
    from roughnav.errors import RoughnavError
    from roughnav.learned.entry import run_controller_training
    from roughnav.pipeline.stages.train import retrieval_pool_index

    seen = {}

    def fake(mazes, config):
        seen.update(n=len(mazes), config=config)
        return "index"

    monkeypatch.setattr(retrieval, "retrieval_generator", fake)
    config = replace(CONTROLLER_CONFIGS["quick"], pool_source="retrieval", pool_retrieval_radius=3)
    assert retrieval_pool_index(config) == "index"
    assert seen["n"] == 10 * len(retrieval.DEFAULT_RETRIEVAL_MAZES)
    assert seen["config"] == retrieval.RetrievalConfig(radius=3, temperature=2.0)
    with pytest.raises(RoughnavError, match="pool_source retrieval needs a retrieval index"):
        run_controller_training(config, [(7, 0)], tmp_path)
