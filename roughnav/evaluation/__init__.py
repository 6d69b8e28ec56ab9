"""The evaluation protocol: task sets, methods, lockstep evaluation and results tables."""

from roughnav.evaluation.methods import (
    METHODS,
    REGISTRY,
    Method,
    MethodSetup,
    MethodSpec,
    make_method,
)
from roughnav.evaluation.protocol import (
    BlockOutcome,
    EvaluationConfig,
    EvaluationResult,
    evaluate,
    rough_map_for,
)
from roughnav.evaluation.results import COLUMNS, read_table, success_by_distance, write_table
from roughnav.evaluation.tasks import DEFAULT_DISTANCES, DEFAULT_TASKS, Task, TaskSet, sample_tasks

__all__ = [
    "COLUMNS",
    "DEFAULT_DISTANCES",
    "DEFAULT_TASKS",
    "METHODS",
    "REGISTRY",
    "MethodSpec",
    "BlockOutcome",
    "EvaluationConfig",
    "EvaluationResult",
    "Method",
    "MethodSetup",
    "Task",
    "TaskSet",
    "evaluate",
    "make_method",
    "read_table",
    "rough_map_for",
    "sample_tasks",
    "success_by_distance",
    "write_table",
]
