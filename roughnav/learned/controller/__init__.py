"""The goal-conditioned double DQN controller (paper Section 4.2, Appendix D)."""

from roughnav.learned.controller.config import CONTROLLER_CONFIGS, ControllerConfig, with_changes
from roughnav.learned.controller.dqn import double_dqn_targets, hard_update, soft_update, td_loss
from roughnav.learned.controller.network import GoalQNetwork
from roughnav.learned.controller.policy import DQNController, load_controller, save_controller
from roughnav.learned.controller.replay import IndexReplay, PixelReplay
from roughnav.learned.controller.resume import Resume
from roughnav.learned.controller.train import (
    ControllerTrainResult,
    evaluate_one_step,
    generate_pool,
    one_step_tasks,
    train_controller,
    train_controller_continuous,
)

__all__ = [
    "CONTROLLER_CONFIGS",
    "ControllerConfig",
    "ControllerTrainResult",
    "DQNController",
    "GoalQNetwork",
    "IndexReplay",
    "PixelReplay",
    "Resume",
    "double_dqn_targets",
    "evaluate_one_step",
    "generate_pool",
    "hard_update",
    "load_controller",
    "one_step_tasks",
    "save_controller",
    "soft_update",
    "td_loss",
    "train_controller",
    "train_controller_continuous",
    "with_changes",
]
