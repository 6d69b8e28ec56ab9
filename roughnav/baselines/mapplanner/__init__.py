"""Map Planner (Huang, Liu and Su, NeurIPS 2019) in PyTorch, after its authors' code
(docs/field-notes.md)."""

from roughnav.baselines.mapplanner.config import (
    MAP_PLANNER_CONFIGS,
    MapPlannerConfig,
    map_planner_config,
)
from roughnav.baselines.mapplanner.controller import MapPlannerController
from roughnav.baselines.mapplanner.graph import (
    choose_subgoal,
    clip_edges,
    farthest_point_sampling,
    select_landmarks,
    shortest_route,
    value_iteration,
)
from roughnav.baselines.mapplanner.train import (
    EpisodeReplay,
    MapPlannerTrainResult,
    load_map_planner,
    save_map_planner,
    train_map_planner,
)
from roughnav.baselines.mapplanner.uvfa import UVFA, q_to_steps

__all__ = [
    "EpisodeReplay",
    "MAP_PLANNER_CONFIGS",
    "MapPlannerConfig",
    "MapPlannerController",
    "MapPlannerTrainResult",
    "UVFA",
    "choose_subgoal",
    "clip_edges",
    "farthest_point_sampling",
    "load_map_planner",
    "map_planner_config",
    "q_to_steps",
    "save_map_planner",
    "select_landmarks",
    "shortest_route",
    "train_map_planner",
    "value_iteration",
]
