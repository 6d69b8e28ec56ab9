"""Training the goal-conditioned double DQN controller on local tasks (Section 4.2, App. D).

Local tasks: a random start and a goal at true distance 1..k. Multi-maze training alternates
mazes every ``switch_every`` episodes (Appendix A). With proportion p a sampled transition's
true goal panorama is replaced by a generated panorama of the goal cell's patch, from a pool
of generated panoramas per cell, refreshed periodically (Appendix D).

Speed levers (NOTES 3), discrete env: the replay stores indices; each update encodes every
distinct panorama of the batch once; with hard target updates the target network's features
of every cell (and of every pooled generated goal) are computed once per target copy.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from roughnav.envs import DiscreteMazeEnv
from roughnav.learned.controller.config import ControllerConfig
from roughnav.learned.controller.dqn import double_dqn_targets, hard_update, soft_update, td_loss
from roughnav.learned.controller.network import GoalQNetwork
from roughnav.learned.controller.replay import IndexReplay
from roughnav.learned.runtime import deterministic_torch
from roughnav.maze import Maze
from roughnav.roughmap import RoughMap
from roughnav.sim import default_cache

Progress = Callable[[int, int, dict[str, float]], None]


def generate_pool(generator: Any, maze: Maze, pool_size: int, seed: int) -> np.ndarray:
    """(n_cells, pool_size, 8, H, W, 3) generated panoramas of every cell's exact patch."""
    rough = RoughMap.from_maze(maze)
    cells = maze.free_cells
    patches = rough.patches[cells[:, 0], cells[:, 1]].reshape(len(cells), 9)
    draws = []
    for k in range(pool_size):
        if hasattr(generator, "panoramas"):
            g = torch.Generator().manual_seed(seed * 1_000 + k)
            draws.append(_panoramas_with(generator, patches, g))
        else:
            draws.append(np.stack([generator.panorama(p.reshape(3, 3)) for p in patches]))
    return np.stack(draws, axis=1)


def _panoramas_with(generator: Any, patches: np.ndarray, g: torch.Generator) -> np.ndarray:
    try:
        return generator.panoramas(patches, generator=g)
    except TypeError:
        return generator.panoramas(patches)


@dataclass
class TaskSampler:
    """Local tasks in one maze: start uniformly, goal at true distance 1..k."""

    maze: Maze
    max_distance: int

    def __post_init__(self) -> None:
        d = self.maze.distances
        self._pairs = [
            np.flatnonzero((d[i] >= 1) & (d[i] <= self.max_distance)) for i in range(len(d))
        ]

    def sample(self, rng: np.random.Generator) -> tuple[int, int]:
        """(start index, goal index) into the maze's free cells."""
        while True:
            start = int(rng.integers(len(self._pairs)))
            if len(self._pairs[start]):
                return start, int(rng.choice(self._pairs[start]))


def one_step_tasks(maze: Maze, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """n fixed (start, adjacent goal) index pairs for the training curve."""
    rng = np.random.default_rng([seed, int(maze.digest[:8], 16)])
    i, j = np.nonzero(maze.distances == 1)
    pick = rng.choice(len(i), size=n, replace=len(i) < n)
    return i[pick], j[pick]


@dataclass
class ControllerTrainResult:
    """The trained network, its config, the training mazes and the curves."""

    network: GoalQNetwork
    config: ControllerConfig
    maze_specs: tuple[str, ...]
    history: list[dict[str, float]] = field(default_factory=list)


def key_codes(keys: np.ndarray) -> np.ndarray:
    """One int64 per (maze, cell, pool slot or -1) key row, ordered like the rows."""
    keys = np.asarray(keys, dtype=np.int64).reshape(-1, 3)
    return (keys[:, 0] << 44) | (keys[:, 1] << 20) | (keys[:, 2] + 1)


def _decode(codes: np.ndarray) -> np.ndarray:
    return np.stack(
        [codes >> 44, (codes >> 20) & ((1 << 24) - 1), (codes & ((1 << 20) - 1)) - 1], 1
    )


def _rows_of(codes: np.ndarray, table: np.ndarray) -> np.ndarray:
    """Row of each code in ``table`` (distinct codes, any order); every code must be present."""
    order = np.argsort(table, kind="stable")
    return order[np.searchsorted(table, codes, sorter=order)]


def _distinct_features(
    feats: torch.Tensor, encoded: np.ndarray, codes: np.ndarray
) -> tuple[torch.Tensor, torch.Tensor]:
    """Features of the distinct ``codes`` (rows of ``feats`` keyed by ``encoded``), and the
    row among them of each code."""
    distinct, inverse = np.unique(codes, return_inverse=True)
    rows = torch.as_tensor(_rows_of(distinct, encoded))
    return feats[rows], torch.as_tensor(inverse.reshape(-1))


class _Features:
    """Encodes distinct panoramas of a batch once; keys are (maze, cell, pool slot or -1)."""

    def __init__(self, panoramas: list[np.ndarray], pools: list[np.ndarray | None]) -> None:
        self.panoramas = panoramas
        self.pools = pools

    def images(self, codes: np.ndarray) -> np.ndarray:
        """The panoramas of key codes, stacked in their order."""
        return np.stack(
            [
                self.panoramas[m][c] if k < 0 else self.pools[m][c, k]  # type: ignore[index]
                for m, c, k in _decode(np.asarray(codes, dtype=np.int64)).tolist()
            ]
        )

    def gather(self, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distinct panoramas for keys (N, 3), and each key's row among them."""
        unique, inverse = np.unique(key_codes(keys), return_inverse=True)
        return self.images(unique), inverse.reshape(-1)


def relabel_slots(
    batch_size: int, proportion: float, pool_size: int, rng: np.random.Generator
) -> np.ndarray:
    """Per row: -1 keeps the true goal; k >= 0 uses generated pool entry k (proportion p)."""
    relabel = rng.random(batch_size) < proportion
    return np.where(relabel, rng.integers(0, pool_size, batch_size), -1)


class TargetProjector:
    """The target network's first-layer projections for batch keys.

    With hard target updates every cell's (and pooled goal's) projections are computed once
    per target copy (``rebuild``); otherwise each call encodes the batch's distinct panoramas.
    """

    def __init__(self, target: GoalQNetwork, features: _Features) -> None:
        self.target = target
        self.features = features
        self._codes: np.ndarray | None = None
        self._obs: torch.Tensor | None = None
        self._goal: torch.Tensor | None = None

    def invalidate(self) -> None:
        """Forget the cached projections (the target or the goal pool changed)."""
        self._codes = None

    @property
    def cached(self) -> bool:
        """Whether projections are cached."""
        return self._codes is not None

    @torch.no_grad()
    def rebuild(self, keys: np.ndarray) -> None:
        """Cache the projections of every key (distinct rows of keys)."""
        codes = np.unique(key_codes(keys))
        images = self.features.images(codes)
        feats = torch.cat(
            [self.target.encode(images[i : i + 512]) for i in range(0, len(images), 512)]
        )
        self._obs, self._goal = self.target.project_obs(feats), self.target.project_goal(feats)
        self._codes = codes

    @torch.no_grad()
    def __call__(self, next_keys: np.ndarray, goal_keys: np.ndarray) -> torch.Tensor:
        """Target Q-values Q_target(s', ., g) for the batch."""
        next_codes, goal_codes = key_codes(next_keys), key_codes(goal_keys)
        if self._codes is not None:
            n = torch.as_tensor(_rows_of(next_codes, self._codes))
            g = torch.as_tensor(_rows_of(goal_codes, self._codes))
            return self.target.q_from_projections(self._obs[n], self._goal[g])  # type: ignore[index]
        codes = np.union1d(next_codes, goal_codes)
        feats = self.target.encode(self.features.images(codes))
        f_next, i_next = _distinct_features(feats, codes, next_codes)
        f_goal, i_goal = _distinct_features(feats, codes, goal_codes)
        p_obs, p_goal = self.target.project_obs(f_next), self.target.project_goal(f_goal)
        return self.target.q_from_projections(p_obs[i_next], p_goal[i_goal])


def index_batch_loss(
    network: GoalQNetwork,
    target_q: Callable[[np.ndarray, np.ndarray], torch.Tensor],
    features: _Features,
    batch: Any,
    slots: np.ndarray,
    config: ControllerConfig,
    deduplicate: bool = True,
) -> tuple[torch.Tensor, float | None]:
    """Double-DQN TD loss (+ the reach head's NLL for pred) of an index batch.

    With ``deduplicate`` every distinct panorama of the batch is encoded and projected once;
    without it every row is encoded as it comes and the heads run on concatenated features
    (the plain implementation, kept to test the equivalence).
    """
    minus = np.full_like(batch.cell, -1)
    obs_keys = np.stack([batch.maze, batch.cell, minus], 1)
    next_keys = np.stack([batch.maze, batch.next_cell, minus], 1)
    goal_keys = np.stack([batch.maze, batch.goal_cell, slots], 1)
    b = len(batch.cell)
    next_target = target_q(next_keys, goal_keys)
    if deduplicate:
        # Gradients flow through observations and goals (and next observations for the reach
        # head); other next observations only feed the double-DQN argmax, so they are encoded
        # without a graph. Each distinct panorama is projected once through the half of each
        # head's first layer it is used for.
        obs_codes, next_codes = key_codes(obs_keys), key_codes(next_keys)
        goal_codes = key_codes(goal_keys)
        parts = [obs_codes, goal_codes] + ([next_codes] if config.pred else [])
        grad_codes = np.unique(np.concatenate(parts))
        extra = np.setdiff1d(next_codes, grad_codes)
        feats = network.encode(features.images(grad_codes))
        if len(extra):
            with torch.no_grad():
                extra_feats = network.encode(features.images(extra))
            feats = torch.cat([feats, extra_feats])
        encoded = np.concatenate([grad_codes, extra])
        # Observation halves for observations and next observations, goal halves for goals.
        f_obs, i_both = _distinct_features(feats, encoded, np.concatenate([obs_codes, next_codes]))
        f_goal, i_goal = _distinct_features(feats, encoded, goal_codes)
        p_obs, p_goal = network.project_obs(f_obs), network.project_goal(f_goal)
        i_obs, i_next = i_both[:b], i_both[b:]
        q = network.q_from_projections(p_obs[i_obs], p_goal[i_goal])
        with torch.no_grad():
            next_online = network.q_from_projections(
                p_obs.detach()[i_next], p_goal.detach()[i_goal]
            )
        logp = None
        if config.pred:
            f_next, i_reach = _distinct_features(feats, encoded, next_codes)
            r_obs = network.project_obs(f_next, head="reach")
            r_goal = network.project_goal(f_goal, head="reach")
            logp = network.reach_from_projections(r_obs[i_reach], r_goal[i_goal])
    else:
        keys = np.concatenate([obs_keys, next_keys, goal_keys])
        images, inverse = features.gather(keys)
        feats = network.encode(images[inverse])
        f_obs, f_next, f_goal = feats[:b], feats[b : 2 * b], feats[2 * b :]
        q = network.q_values(f_obs, f_goal)
        with torch.no_grad():
            next_online = network.q_values(f_next, f_goal)
        logp = network.reach_logits(f_next, f_goal) if config.pred else None
    y = double_dqn_targets(
        torch.as_tensor(batch.reward),
        torch.as_tensor(batch.done),
        next_online,
        next_target,
        config.gamma,
    )
    loss = td_loss(q, torch.as_tensor(batch.action), y, config.loss)
    accuracy = None
    if logp is not None:
        label = torch.as_tensor(batch.done).long()
        loss = loss + config.reach_weight * F.nll_loss(logp, label)
        accuracy = float((logp.argmax(1) == label).float().mean())
    return loss, accuracy


def _greedy_actions(
    network: GoalQNetwork, observations: np.ndarray, goals: np.ndarray
) -> np.ndarray:
    with torch.no_grad():
        return network(observations, goals).argmax(dim=1).numpy()


def evaluate_one_step(
    network: GoalQNetwork,
    maze: Maze,
    panoramas: np.ndarray,
    starts: np.ndarray,
    goals: np.ndarray,
    goal_views: np.ndarray | None = None,
) -> float:
    """Greedy one-step success on fixed tasks (goal views default to the true panoramas)."""
    views = panoramas[goals] if goal_views is None else goal_views
    actions = _greedy_actions(network, panoramas[starts], views)
    cells = maze.free_cells
    ok = [
        maze.step(tuple(cells[s]), int(a)) == tuple(cells[g])
        for s, a, g in zip(starts, actions, goals, strict=True)
    ]
    return float(np.mean(ok))


def _setup(
    config: ControllerConfig, generator: Any | None
) -> tuple[np.random.Generator, GoalQNetwork, GoalQNetwork, torch.optim.Optimizer]:
    """Seeding, the online and target networks and the optimiser of a training run."""
    if config.relabel_proportion > 0 and generator is None:
        raise ValueError("relabel_proportion > 0 needs a generator for the relabelled goals")
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    network = GoalQNetwork(pred=config.pred, fast=config.fast)
    target = copy.deepcopy(network)
    for p in target.parameters():
        p.requires_grad_(False)
    optimiser = torch.optim.Adam(network.parameters(), lr=config.lr, fused=True)
    return rng, network, target, optimiser


def train_controller(
    mazes: Sequence[Maze],
    config: ControllerConfig,
    generator: Any | None = None,
    progress: Progress | None = None,
) -> ControllerTrainResult:
    """Train on the discrete env of the mazes; returns the network and its curves."""
    with deterministic_torch():
        return _train_controller(mazes, config, generator, progress)


def _train_controller(
    mazes: Sequence[Maze],
    config: ControllerConfig,
    generator: Any | None,
    progress: Progress | None,
) -> ControllerTrainResult:
    rng, network, target, optimiser = _setup(config, generator)
    cache = default_cache()
    panoramas = [cache.get(m) for m in mazes]
    envs = [
        DiscreteMazeEnv(maze=m, panoramas=p, max_steps=config.episode_length)
        for m, p in zip(mazes, panoramas, strict=True)
    ]
    samplers = [TaskSampler(m, config.goal_distance) for m in mazes]
    replay = IndexReplay(config.buffer_size)
    pools: list[np.ndarray | None] = [None] * len(mazes)
    eval_sets = [one_step_tasks(m, config.eval_tasks, config.seed) for m in mazes]
    eval_views: list[np.ndarray | None] = [None] * len(mazes)

    def refresh_pools(round_: int) -> None:
        if generator is None:
            return
        for i, maze in enumerate(mazes):
            pools[i] = generate_pool(generator, maze, config.pool_size, config.seed + round_)
            if eval_views[i] is None:
                eval_views[i] = pools[i][eval_sets[i][1], 0]

    features = _Features(panoramas, pools)
    target_q = TargetProjector(target, features)

    def all_keys() -> np.ndarray:
        keys = [(m, c, -1) for m, p in enumerate(panoramas) for c in range(len(p))]
        for m, pool in enumerate(pools):
            if pool is not None:
                keys += [(m, c, k) for c in range(pool.shape[0]) for k in range(pool.shape[1])]
        return np.asarray(keys)

    refresh_pools(0)
    history: list[dict[str, float]] = []
    maze_i, episode, steps_in_episode = 0, 0, 0
    start_i, goal_i = samplers[0].sample(rng)
    envs[0].reset(
        options={
            "start": tuple(mazes[0].free_cells[start_i]),
            "goal": tuple(mazes[0].free_cells[goal_i]),
        }
    )
    cell_i = start_i
    losses: list[float] = []
    reach_acc: list[float] = []
    started = time.perf_counter()
    updates = 0
    for step in range(1, config.total_steps + 1):
        env = envs[maze_i]
        eps = config.epsilon(step)
        if rng.random() < eps:
            action = int(rng.integers(4))
        else:
            action = int(
                _greedy_actions(network, panoramas[maze_i][[cell_i]], panoramas[maze_i][[goal_i]])[
                    0
                ]
            )
        _, _, terminated, truncated, info = env.step(action)
        next_i = int(info["cell_index"])
        replay.add(maze_i, cell_i, action, next_i, goal_i)
        cell_i = next_i
        steps_in_episode += 1
        if terminated or truncated:
            episode += 1
            if len(mazes) > 1 and episode % config.switch_every == 0:
                maze_i = (maze_i + 1) % len(mazes)
            start_i, goal_i = samplers[maze_i].sample(rng)
            cells = mazes[maze_i].free_cells
            envs[maze_i].reset(
                options={"start": tuple(cells[start_i]), "goal": tuple(cells[goal_i])}
            )
            cell_i, steps_in_episode = start_i, 0
        if generator is not None and step % config.pool_refresh == 0:
            refresh_pools(step // config.pool_refresh)
            target_q.invalidate()
        if step >= config.learning_starts and step % config.update_every == 0:
            if config.target_update == "hard" and not target_q.cached:
                target_q.rebuild(all_keys())
            batch = replay.sample(config.batch_size, rng)
            slots = relabel_slots(
                config.batch_size, config.relabel_proportion, config.pool_size, rng
            )
            loss, accuracy = index_batch_loss(network, target_q, features, batch, slots, config)
            if accuracy is not None:
                reach_acc.append(accuracy)
            optimiser.zero_grad(set_to_none=True)
            loss.backward()
            optimiser.step()
            losses.append(float(loss.detach()))
            updates += 1
            if config.target_update == "soft":
                soft_update(target, network, config.tau)
        if config.target_update == "hard" and step % config.target_period == 0:
            hard_update(target, network)
            target_q.invalidate()
        if step % config.eval_every == 0 or step == config.total_steps:
            row = {
                "step": float(step),
                "train/updates": float(updates),
                "train/epsilon": eps,
                "train/loss": float(np.mean(losses)) if losses else float("nan"),
                "time/elapsed_s": time.perf_counter() - started,
            }
            if reach_acc:
                row["train/reach_accuracy"] = float(np.mean(reach_acc))
            true_rates, gen_rates = [], []
            for i, maze in enumerate(mazes):
                starts, goals = eval_sets[i]
                true_rates.append(evaluate_one_step(network, maze, panoramas[i], starts, goals))
                if eval_views[i] is not None:
                    gen_rates.append(
                        evaluate_one_step(network, maze, panoramas[i], starts, goals, eval_views[i])
                    )
            row["eval/one_step_success_true_goal"] = float(np.mean(true_rates))
            if gen_rates:
                row["eval/one_step_success"] = float(np.mean(gen_rates))
            else:
                row["eval/one_step_success"] = row["eval/one_step_success_true_goal"]
            history.append(row)
            losses, reach_acc = [], []
            if progress is not None:
                progress(step, config.total_steps, row)
    network.eval()
    return ControllerTrainResult(
        network=network, config=config, maze_specs=tuple(m.name for m in mazes), history=history
    )


def evaluate_landmark_continuous(
    network: GoalQNetwork,
    env: Any,
    tasks: Sequence[tuple[int, int]],
    steps: int,
    goal_views: np.ndarray | None = None,
) -> float:
    """Greedy success at reaching an adjacent landmark within ``steps`` continuous steps."""
    cells = env.maze.free_cells
    wins = 0
    for k, (start, goal) in enumerate(tasks):
        obs, _ = env.reset(options={"start": tuple(cells[start]), "goal": tuple(cells[goal])})
        view = env.goal_panorama if goal_views is None else goal_views[k]
        for _ in range(steps):
            action = int(_greedy_actions(network, obs[None], view[None])[0])
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated:
                wins += 1
                break
            if truncated:
                break
    return wins / max(1, len(tasks))


def train_controller_continuous(
    mazes: Sequence[Maze],
    config: ControllerConfig,
    generator: Any | None = None,
    progress: Progress | None = None,
) -> ControllerTrainResult:
    """Train on the continuous env: pixels in replay, goals reached within a radius."""
    with deterministic_torch():
        return _train_continuous(mazes, config, generator, progress)


def _train_continuous(
    mazes: Sequence[Maze],
    config: ControllerConfig,
    generator: Any | None,
    progress: Progress | None,
) -> ControllerTrainResult:
    from roughnav.envs import ContinuousMazeEnv
    from roughnav.learned.controller.replay import PixelReplay

    rng, network, target, optimiser = _setup(config, generator)
    envs = [
        ContinuousMazeEnv(maze=m, max_steps=config.episode_length, reach_radius=config.reach_radius)
        for m in mazes
    ]
    panoramas = [env.panoramas for env in envs]
    samplers = [TaskSampler(m, config.goal_distance) for m in mazes]
    replay = PixelReplay(config.buffer_size, panoramas[0].shape[1:])
    pools: list[np.ndarray | None] = [
        generate_pool(generator, m, config.pool_size, config.seed) if generator else None
        for m in mazes
    ]
    features = _Features(panoramas, pools)
    eval_tasks = [
        list(zip(*one_step_tasks(m, config.eval_tasks, config.seed), strict=True)) for m in mazes
    ]

    def reset(i: int) -> tuple[np.ndarray, int]:
        start, goal = samplers[i].sample(rng)
        cells = mazes[i].free_cells
        obs, _ = envs[i].reset(options={"start": tuple(cells[start]), "goal": tuple(cells[goal])})
        replay.start_episode(obs)
        return obs, goal

    history: list[dict[str, float]] = []
    maze_i, episode, updates = 0, 0, 0
    obs, goal_i = reset(0)
    losses: list[float] = []
    started = time.perf_counter()
    for step in range(1, config.total_steps + 1):
        eps = config.epsilon(step)
        if rng.random() < eps:
            action = int(rng.integers(4))
        else:
            action = int(_greedy_actions(network, obs[None], panoramas[maze_i][[goal_i]])[0])
        obs, _, terminated, truncated, _ = envs[maze_i].step(action)
        replay.add(action, obs, maze_i, goal_i, terminated)
        if terminated or truncated:
            episode += 1
            if len(mazes) > 1 and episode % config.switch_every == 0:
                maze_i = (maze_i + 1) % len(mazes)
            obs, goal_i = reset(maze_i)
        if step >= config.learning_starts and step % config.update_every == 0:
            batch = replay.sample(config.batch_size, rng)
            slots = relabel_slots(
                config.batch_size, config.relabel_proportion, config.pool_size, rng
            )
            goal_keys = np.stack([batch.maze, batch.goal_cell, slots], 1)
            goal_images, inverse = features.gather(goal_keys)
            b = config.batch_size
            f_both = network.encode(np.concatenate([batch.obs, batch.next_obs]))
            f_obs, f_next = f_both[:b], f_both[b:]
            f_goal = network.encode(goal_images)[torch.as_tensor(inverse)]
            q = network.q_values(f_obs, f_goal)
            with torch.no_grad():
                next_online = network.q_values(f_next, f_goal)
                tf_goal = target.encode(goal_images)[torch.as_tensor(inverse)]
                next_target = target.q_values(target.encode(batch.next_obs), tf_goal)
            y = double_dqn_targets(
                torch.as_tensor(batch.reward),
                torch.as_tensor(batch.done),
                next_online,
                next_target,
                config.gamma,
            )
            loss = td_loss(q, torch.as_tensor(batch.action), y, config.loss)
            if config.pred:
                label = torch.as_tensor(batch.done).long()
                loss = loss + config.reach_weight * F.nll_loss(
                    network.reach_logits(f_next, f_goal), label
                )
            optimiser.zero_grad(set_to_none=True)
            loss.backward()
            optimiser.step()
            losses.append(float(loss.detach()))
            updates += 1
            if config.target_update == "soft":
                soft_update(target, network, config.tau)
        if config.target_update == "hard" and step % config.target_period == 0:
            hard_update(target, network)
        if step % config.eval_every == 0 or step == config.total_steps:
            rates = [
                evaluate_landmark_continuous(network, env, tasks, config.episode_length)
                for env, tasks in zip(envs, eval_tasks, strict=True)
            ]
            row = {
                "step": float(step),
                "train/updates": float(updates),
                "train/epsilon": eps,
                "train/loss": float(np.mean(losses)) if losses else float("nan"),
                "eval/one_step_success": float(np.mean(rates)),
                "eval/one_step_success_true_goal": float(np.mean(rates)),
                "train/replay_bytes_per_transition": replay.bytes_per_transition,
                "time/elapsed_s": time.perf_counter() - started,
            }
            history.append(row)
            losses = []
            obs, goal_i = reset(maze_i)  # evaluation moved the env
            if progress is not None:
                progress(step, config.total_steps, row)
    for env in envs:
        env.close()
    network.eval()
    return ControllerTrainResult(
        network=network, config=config, maze_specs=tuple(m.name for m in mazes), history=history
    )
