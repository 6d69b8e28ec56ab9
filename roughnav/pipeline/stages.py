"""The stage functions: one unit's spec and inputs in, files in its folder and metrics out.

Each function gets the unit's resolved spec, its input units (key -> ``UnitInput``), a
private staging folder and keyword context (``tracking``: the MLflow run to read from). It
returns ``{"outputs": {name: file}, "metrics": {...}, "history": [...]}``. They call the same
entry points as ``roughnav train`` and ``roughnav evaluate``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from roughnav.errors import RoughnavError
from roughnav.pipeline.registry import (
    build_method,
    component_config,
    maze_specs,
    resolve_mazes,
)


@dataclass(frozen=True)
class UnitInput:
    """A finished input unit: its folder and manifest."""

    folder: Path
    manifest: dict[str, Any]

    def output(self, name: str) -> Path:
        """The path of one of its outputs."""
        return self.folder / self.manifest["outputs"][name]


def _specs(refs: list[str]) -> list[tuple]:
    """The CVAE data's mazes as (size, seed) or (size, seed, style): generated mazes only."""
    out: list[tuple] = []
    for ref in refs:
        if isinstance(ref, str) and ref.startswith("file:"):
            raise RoughnavError(
                f"cvae_data maze {ref!r}: the CVAE's data is drawn from generated mazes "
                "(SIZE:SEEDS or STYLE:SIZE:SEEDS), not files"
            )
        out.extend(maze_specs(ref))
    return out


def collect(
    spec: dict[str, Any], inputs: dict[str, UnitInput], out: Path, **context: Any
) -> dict[str, Any]:
    """Collect the CVAE's random-policy views (compact indices into cached panoramas)."""
    from roughnav.learned.cvae import collect_views

    dataset = collect_views(tuple(_specs(spec["mazes"])), spec["views"], seed=spec["seed"])
    dataset.save(out / "cvae-data.npz")
    return {"outputs": {"dataset": "cvae-data.npz"}, "metrics": {"views": float(len(dataset))}}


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
        held_out=_specs(spec["held_out"]),
        dataset_path=data.output("dataset"),
        progress=progress and (lambda n, t: progress(n, t, None, "updates")),
    )
    return _trained(summary)


def _trained(summary: dict[str, Any]) -> dict[str, Any]:
    return {
        "outputs": {"checkpoint": Path(summary["checkpoint"]).name},
        "metrics": summary["metrics"],
        "history": summary["history"],
        "runtime": summary.get("runtime", {}),
    }


def train(
    spec: dict[str, Any], inputs: dict[str, UnitInput], out: Path, **context: Any
) -> dict[str, Any]:
    """Train one controller or baseline on the group's training mazes."""
    from roughnav.baselines.entry import run_her_training, run_map_planner_training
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
        )
    elif component in ("her", "map-planner"):
        changes.setdefault("env", spec["env"])
        if spec["env"] == "continuous" and component == "map-planner":
            changes.setdefault("threshold", 0.3)
        config = component_config(component, spec["config"], changes)
        run = run_her_training if component == "her" else run_map_planner_training
        summary = run(config, mazes, out, progress=context.get("progress"))
    else:
        raise RoughnavError(f"unknown component {component!r}")
    return _trained(summary)


def unit_method(spec: dict[str, Any], checkpoints: dict[str, str]) -> Any:
    """An evaluate unit's method: its entry's options over the study's navigator options
    (planning methods only), under the study's named navigator."""
    entry = spec["method"]
    name = entry["method"] or entry["name"]
    options = dict(entry["options"])
    if entry.get("entry") is None and name in ("our-oracle", "our-pred", "scripted"):
        options = {**spec.get("navigator_options", {}), **options}
    return build_method(
        name,
        entry.get("entry"),
        entry["name"],
        options,
        spec["env"],
        checkpoints,
        navigator=spec.get("navigator"),
    )


def evaluate(
    spec: dict[str, Any], inputs: dict[str, UnitInput], out: Path, **context: Any
) -> dict[str, Any]:
    """Evaluate one method on a group's evaluation mazes under one noise setting and seed."""
    from roughnav.evaluation import EvaluationConfig, success_by_distance, write_table
    from roughnav.evaluation import evaluate as run_evaluation
    from roughnav.roughmap import NoiseKind

    checkpoints = {c: str(inputs[k].output("checkpoint")) for c, k in spec["trained"].items()}
    method = unit_method(spec, checkpoints)
    ev = spec["evaluation"]
    noise = spec["noise"]
    config = EvaluationConfig(
        distances=tuple(ev["distances"]),
        n_tasks=ev["n_tasks"],
        task_seed=ev["task_seed"],
        budget=ev["budget"],
        noise=noise["proportion"],
        noise_kind=NoiseKind(noise["kind"]),
        noise_seed=noise["seed"],
        env=spec["env"],
    )
    progress = context.get("progress")
    result = run_evaluation(
        method,
        resolve_mazes(spec["mazes"]),
        config,
        (spec["seed"],),
        progress=progress and (lambda n, t, row=None: progress(n, t, row, "episodes")),
    )
    extra = {
        "group": spec["group"],
        "noise": float(noise["proportion"]),
        "noise_kind": noise["kind"],
        "env": spec["env"],
    }
    results = result.results.assign(**extra)
    missing = result.missing.assign(**extra)
    write_table(results, out / "results.parquet")
    write_table(missing, out / "missing.parquet")
    write_table(result.edges.assign(**extra), out / "edges.parquet")
    summary = success_by_distance(results, missing, by=("method",))
    metrics = {
        f"success/d{int(r.distance)}": float(r["mean"])
        for _, r in summary.iterrows()
        if not r.missing
    }
    metrics["episodes"] = float(len(results))
    from roughnav.learned.precision import resolve_precision, runtime_info

    return {
        "outputs": {
            "results": "results.parquet",
            "missing": "missing.parquet",
            "edges": "edges.parquet",
        },
        "metrics": metrics,
        # Checkpoints run at their config's precision (auto) resolved on this CPU.
        "runtime": runtime_info(resolve_precision("auto")) if checkpoints else {},
    }
