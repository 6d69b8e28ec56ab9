"""Resuming SB3 DQN + HER training mid-run: the learner's, buffer's and envs' whole state.

A quick HER unit takes about 1 h 25 min on a float32 CPU; like a controller unit
(``roughnav.learned.controller.resume``) it should not start over when its session ends.
The state is taken at a rollout's start, the one point of SB3's ``learn`` loop where the
previous rollout's gradient steps are done and the next one's first action is not drawn:
the Q-network and its target, Adam, the counters SB3 keeps on the model (timesteps, calls,
updates, episodes, exploration rate, progress, the last observation, the episode-info
buffers), the logger's pending values (the curve reads the loss from them), the HER replay
buffer (SB3's own pickled state, episode bookkeeping included, without its env), the random
states (python, numpy, torch and the action space's) and each env's state (Monitor's episode
accumulators, the maze rotation, each maze's cell, goal, step count and generator). The
resumed ``learn`` (``reset_num_timesteps=False``) then takes the same steps to the bit
(``tests/test_resume.py``). The continuous env's state is its sphere's position and
velocity (``ContinuousMazeEnv.state``), from which a fresh physics world takes the same
steps. The file is as large as the buffer (about 147 KB a transition: 805 MB with the
networks for quick's 5,000), so it is written every ``execution.resume_every_s`` seconds.
"""

from __future__ import annotations

import copy
import random
from typing import Any

import numpy as np
import torch

from roughnav.envs import AlternatingGoalEnv, ContinuousMazeEnv

#: The kind HER resume files carry (``roughnav.learned.resume.Resume``).
KIND = "her-resume"

#: What SB3 keeps on the model between rollouts and ``learn`` does not reset when resumed.
MODEL_ATTRS = (
    "num_timesteps",
    "_n_calls",
    "_n_updates",
    "_episode_num",
    "exploration_rate",
    "_current_progress_remaining",
    "ep_info_buffer",
    "ep_success_buffer",
    "_last_obs",
    "_last_episode_starts",
    "_last_original_obs",
)
#: Monitor's episode accumulators (its start time is wall clock, not state).
MONITOR_ATTRS = (
    "rewards",
    "episode_returns",
    "episode_lengths",
    "episode_times",
    "needs_reset",
    "total_steps",
)


def _generator_state(owner: Any) -> Any:
    """An env's or space's generator state, None if it has none yet (reading gymnasium's
    ``np_random`` property would seed a missing one, changing the run)."""
    rng = getattr(owner, "_np_random", None)
    return None if rng is None else rng.bit_generator.state


def _maze_env_state(env: Any) -> dict[str, Any]:
    if isinstance(env, AlternatingGoalEnv):
        return {
            "episodes": env.episodes,
            "current": env.envs.index(env.current),
            "envs": [_maze_env_state(e) for e in env.envs],
        }
    if isinstance(env, ContinuousMazeEnv):
        return {"continuous": env.state(), "np_random": _generator_state(env)}
    return {
        "cell": getattr(env, "cell", None),
        "goal": getattr(env, "goal", None),
        "steps": env.steps,
        "np_random": _generator_state(env),
    }


def _set_maze_env_state(env: Any, state: dict[str, Any]) -> None:
    if isinstance(env, AlternatingGoalEnv):
        env.episodes = state["episodes"]
        env.current = env.envs[state["current"]]
        for e, s in zip(env.envs, state["envs"], strict=True):
            _set_maze_env_state(e, s)
        return
    if "continuous" in state:
        env.set_state(state["continuous"])
    else:
        env.cell, env.goal, env.steps = state["cell"], state["goal"], state["steps"]
    if state["np_random"] is not None:
        env.np_random.bit_generator.state = state["np_random"]


#: The HER buffer's contents and bookkeeping (its settings come from the config).
BUFFER_ATTRS = (
    "pos",
    "full",
    "observations",
    "next_observations",
    "actions",
    "rewards",
    "dones",
    "timeouts",
    "ep_start",
    "ep_length",
    "_current_ep_start",
)


def _numpy(obj: Any) -> Any:
    """Tensors back to numpy arrays through dicts, lists and tuples (what ``plain`` stored)."""
    if isinstance(obj, torch.Tensor):
        return obj.numpy()
    if isinstance(obj, dict):
        return {k: _numpy(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return type(obj)(_numpy(v) for v in obj)
    return obj


def model_state(model: Any) -> dict[str, Any]:
    """Everything the rest of an SB3 DQN + HER ``learn`` depends on, at a rollout's start,
    as plain data (tensors, numbers, lists, dicts: resume files load with weights_only)."""
    vec = model.get_env()
    logger = model.logger
    buffer = model.replay_buffer
    attrs = {k: copy.deepcopy(getattr(model, k)) for k in MODEL_ATTRS}
    for k in ("ep_info_buffer", "ep_success_buffer"):
        attrs[k] = list(attrs[k]) if attrs[k] is not None else None
    return {
        "policy": copy.deepcopy(model.policy.state_dict()),
        "optimizer": copy.deepcopy(model.policy.optimizer.state_dict()),
        "attrs": attrs,
        "logger": {
            "values": dict(logger.name_to_value),
            "counts": dict(logger.name_to_count),
            "excluded": {k: list(v) for k, v in logger.name_to_excluded.items()},
        },
        # Not copied: the state is written at once, and the buffer is hundreds of MB.
        "buffer": {k: getattr(buffer, k) for k in BUFFER_ATTRS},
        "infos": buffer.infos.tolist(),
        "rng": {
            "python": random.getstate(),
            "numpy": np.random.get_state(),
            "torch": torch.get_rng_state(),
            "action_space": _generator_state(model.action_space),
        },
        "envs": [
            {
                "monitor": {k: copy.deepcopy(getattr(m, k)) for k in MONITOR_ATTRS},
                "env": _maze_env_state(m.env),
            }
            for m in vec.envs
        ],
    }


def set_model_state(model: Any, state: dict[str, Any]) -> None:
    """Put a freshly built model (same config, mazes, seed) where ``model_state`` found one."""
    from collections import deque

    vec = model.get_env()
    model.policy.load_state_dict(state["policy"])
    model.policy.optimizer.load_state_dict(state["optimizer"])
    for k, v in state["attrs"].items():
        if k in ("ep_info_buffer", "ep_success_buffer") and v is not None:
            v = deque(v, maxlen=model._stats_window_size)
        setattr(model, k, _numpy(v))
    logger = model.logger
    logger.name_to_value.update(state["logger"]["values"])
    logger.name_to_count.update(state["logger"]["counts"])
    logger.name_to_excluded.update({k: tuple(v) for k, v in state["logger"]["excluded"].items()})
    buffer = model.replay_buffer
    for k, v in state["buffer"].items():
        setattr(buffer, k, _numpy(v))
    infos = np.empty(buffer.infos.shape, dtype=object)
    for index, info in np.ndenumerate(np.asarray(state["infos"], dtype=object)):
        infos[index] = _numpy(info)
    buffer.infos = infos
    random.setstate(state["rng"]["python"])
    np.random.set_state(_numpy(state["rng"]["numpy"]))
    torch.set_rng_state(state["rng"]["torch"])
    if state["rng"]["action_space"] is not None:
        model.action_space.np_random.bit_generator.state = state["rng"]["action_space"]
    for m, s in zip(vec.envs, state["envs"], strict=True):
        for k, v in s["monitor"].items():
            setattr(m, k, v)
        _set_maze_env_state(m.env, s["env"])
    # The model's seed asked the VecEnv to seed its next reset; the run already had it.
    vec._reset_seeds()
    vec._reset_options()
