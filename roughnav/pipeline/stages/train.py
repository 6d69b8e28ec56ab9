"""The train stage: one controller or baseline on a group's training mazes."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from roughnav.env_kind import EnvKind
from roughnav.errors import RoughnavError
from roughnav.pipeline.registry import component_config, resolve_mazes
from roughnav.pipeline.stages import UnitInput, trained_result


def train(
    spec: dict[str, Any], inputs: dict[str, UnitInput], out: Path, **context: Any
) -> dict[str, Any]:
    """Train one controller or baseline on the group's training mazes."""
    from roughnav.baselines.entry import BASELINE_TRAINING
    from roughnav.learned.entry import run_controller_training

    component = spec["component"]
    changes = dict(spec["changes"])
    mazes = resolve_mazes(spec["mazes"])
    if component == "controller":
        config = component_config("controller", spec["config"], changes)
        cvae = next(iter(inputs.values())).output("checkpoint") if inputs else None
        if config.relabel_proportion > 0 and cvae is None:
            raise RoughnavError("controller relabelling needs the CVAE")
        summary = run_controller_training(
            config,
            mazes,
            out,
            # With p = 0 the CVAE still makes the curve's generated goals (Appendix D measures
            # every proportion's one-step success on generated goals).
            cvae,
            progress=context.get("progress"),
            env=spec["env"],
            pool_index=retrieval_pool_index(config) if config.pool_source == "retrieval" else None,
            # A killed run takes up its last state (written every execution.resume_every_s).
            resume=context.get("resume"),
            resume_every_s=context.get("resume_every_s", 600.0),
        )
    elif component in BASELINE_TRAINING:
        changes.setdefault("env", spec["env"])
        if spec["env"] == EnvKind.CONTINUOUS and component == "map-planner":
            changes.setdefault("threshold", 0.3)
        config = component_config(component, spec["config"], changes)
        # A killed run takes up its last state.
        summary = BASELINE_TRAINING[component](
            config,
            mazes,
            out,
            progress=context.get("progress"),
            resume=context.get("resume"),
            resume_every_s=context.get("resume_every_s", 600.0),
        )
    else:
        raise RoughnavError(f"unknown component {component!r}")
    return trained_result(summary)


def retrieval_pool_index(config: Any) -> Any:
    """The index a ``pool_source: retrieval`` controller relabels from: the one ``landmarks:
    retrieval`` navigates with by default (the CVAE's paper-style data suite), matched with
    the config's pool_retrieval_radius and pool_retrieval_temperature."""
    from roughnav.maze.specs import generated_mazes
    from roughnav.planning import retrieval

    settings = retrieval.RetrievalConfig(
        radius=config.pool_retrieval_radius, temperature=config.pool_retrieval_temperature
    )
    mazes = [maze for ref in retrieval.DEFAULT_RETRIEVAL_MAZES for maze in generated_mazes(ref)]
    return retrieval.retrieval_generator(mazes, settings)
