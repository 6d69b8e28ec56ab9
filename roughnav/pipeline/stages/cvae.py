"""The train-cvae stage: the CVAE landmark generator on the collected views."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from roughnav.pipeline.registry import component_config, cvae_maze_specs
from roughnav.pipeline.stages import UnitInput, trained_result


def train_cvae(
    spec: dict[str, Any], inputs: dict[str, UnitInput], out: Path, **context: Any
) -> dict[str, Any]:
    """Train the CVAE on the collected views; quality on the held-out mazes."""
    from roughnav.learned.entry import run_cvae_training

    (data,) = inputs.values()
    config = component_config("cvae", spec["config"], spec["changes"])
    progress = context.get("progress")
    summary = run_cvae_training(
        config,
        out,
        held_out=cvae_maze_specs(spec["held_out"]),
        dataset_path=data.output("dataset"),
        progress=progress and (lambda n, t: progress(n, t, None, "updates")),
        # A killed run takes up its last state (written every execution.resume_every_s).
        resume=context.get("resume"),
        resume_every_s=context.get("resume_every_s", 600.0),
    )
    return trained_result(summary)
