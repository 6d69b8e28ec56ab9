"""The levers beyond the paper (issue 15): map-noise augmentation, a noisy relabel pool,
hindsight relabelling."""

from dataclasses import replace

import numpy as np
import pytest
import torch

from roughnav.learned.controller import CONTROLLER_CONFIGS, generate_pool, train_controller
from roughnav.learned.controller.replay import IndexReplay
from roughnav.learned.controller.train import hindsight_goals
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


def test_hindsight_training_runs_and_is_refused_in_the_continuous_env():
    maze = generate_maze(7, 0)
    config = replace(
        CONTROLLER_CONFIGS["quick"],
        total_steps=200,
        learning_starts=50,
        eval_every=200,
        batch_size=16,
        relabel_proportion=0.0,
        hindsight=0.5,
        goal_distance=3,
        precision="float32",
    )
    result = train_controller([maze], config)
    assert result.history[-1]["train/updates"] > 0
    with pytest.raises(ValueError, match="hindsight relabelling is for the discrete env"):
        train_controller([maze], config, env="continuous")
