"""gymnasium envs over the simulator: discrete, goal-conditioned Dict and continuous.

Registered ids: ``roughnav/Discrete-v0``, ``roughnav/GoalDiscrete-v0``,
``roughnav/Continuous-v0``; their keyword arguments are those of the env classes.
"""

from gymnasium.envs.registration import register, registry

from roughnav.envs.common import channels_to_panorama, choose_start_goal, panorama_to_channels
from roughnav.envs.continuous import ContinuousMazeEnv
from roughnav.envs.discrete import DEFAULT_MAX_STEPS, DiscreteMazeEnv
from roughnav.envs.goal import AlternatingGoalEnv, GoalContinuousEnv, GoalMazeEnv

ENV_IDS = {
    "roughnav/Discrete-v0": "roughnav.envs.discrete:DiscreteMazeEnv",
    "roughnav/GoalDiscrete-v0": "roughnav.envs.goal:GoalMazeEnv",
    "roughnav/Continuous-v0": "roughnav.envs.continuous:ContinuousMazeEnv",
    "roughnav/GoalContinuous-v0": "roughnav.envs.goal:GoalContinuousEnv",
}


def register_envs() -> None:
    """Register roughnav's env ids with gymnasium (idempotent)."""
    for env_id, entry_point in ENV_IDS.items():
        if env_id not in registry:
            # The budget lives in the env (max_steps), not in a TimeLimit wrapper.
            register(id=env_id, entry_point=entry_point, disable_env_checker=True)


register_envs()

__all__ = [
    "AlternatingGoalEnv",
    "GoalContinuousEnv",
    "DEFAULT_MAX_STEPS",
    "ENV_IDS",
    "ContinuousMazeEnv",
    "DiscreteMazeEnv",
    "GoalMazeEnv",
    "channels_to_panorama",
    "choose_start_goal",
    "panorama_to_channels",
    "register_envs",
]
