"""Training entry points of the baselines: config in, checkpoint path and metrics out.

The same shape as ``roughnav.learned.entry``: the CLI and the study harness call these.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from roughnav.baselines.her import HERConfig, save_her, train_her
from roughnav.baselines.her_resume import KIND as HER_RESUME_KIND
from roughnav.baselines.mapplanner import MapPlannerConfig, save_map_planner, train_map_planner
from roughnav.baselines.mapplanner.train import RESUME_KIND as MAP_PLANNER_RESUME_KIND
from roughnav.learned.precision import runtime_info
from roughnav.learned.resume import Resume
from roughnav.maze.specs import as_mazes

Progress = Callable[[int, int, dict[str, float]], None]


def _summary(
    checkpoint: Path, history: list[dict[str, float]], precision: str, device: str
) -> dict[str, Any]:
    last = history[-1] if history else {}
    metrics = {k: float(v) for k, v in last.items() if isinstance(v, (int, float))}
    return {
        "checkpoint": str(checkpoint),
        "metrics": metrics,
        "history": history,
        "runtime": runtime_info(precision, device),
    }


def run_her_training(
    config: HERConfig,
    maze_specs: Sequence[Any],
    out_dir: str | os.PathLike[str],
    progress: Progress | None = None,
    name: str = "her",
    resume: str | os.PathLike[str] | Resume | None = None,
    resume_every_s: float = 600.0,
) -> dict[str, Any]:
    """Train SB3 DQN + HER on the mazes; write ``name``.pt.

    ``resume``: a file (or a ``Resume``) for the run's mid-run state, written every
    ``resume_every_s`` seconds, taken up by a rerun, removed at the end (either env)."""
    mazes = as_mazes(maze_specs)
    state = Resume.of(resume, resume_every_s, HER_RESUME_KIND)
    result = train_her(mazes, config, progress=progress, resume=state)
    checkpoint = save_her(result, Path(out_dir) / f"{name}.pt")
    summary = _summary(checkpoint, result.history, result.precision, result.device)
    summary["runtime"]["resumed_from_step"] = result.resumed_from
    return summary


def run_map_planner_training(
    config: MapPlannerConfig,
    maze_specs: Sequence[Any],
    out_dir: str | os.PathLike[str],
    progress: Progress | None = None,
    name: str = "map-planner",
    resume: str | os.PathLike[str] | Resume | None = None,
    resume_every_s: float = 600.0,
) -> dict[str, Any]:
    """Train Map Planner's UVFA with HER on the mazes' true states; write ``name``.pt.

    ``resume``: as for ``run_her_training``."""
    mazes = as_mazes(maze_specs)
    state = Resume.of(resume, resume_every_s, MAP_PLANNER_RESUME_KIND)
    result = train_map_planner(mazes, config, progress=progress, resume=state)
    # Map Planner's UVFA is a small MLP on true states: float32 everywhere.
    checkpoint = save_map_planner(result, Path(out_dir) / f"{name}.pt")
    summary = _summary(checkpoint, result.history, "float32", result.device)
    summary["runtime"]["resumed_from_step"] = result.resumed_from
    return summary


#: Each baseline component's training entry point, by component name.
BASELINE_TRAINING: dict[str, Callable[..., dict[str, Any]]] = {
    "her": run_her_training,
    "map-planner": run_map_planner_training,
}
