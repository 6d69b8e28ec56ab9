"""The evaluate stage: one method on a group's evaluation mazes, one noise setting and seed."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from roughnav.pipeline.registry import build_method, resolve_mazes
from roughnav.pipeline.stages import UnitInput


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
    from roughnav.roughmap import parse_noise_kind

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
        noise_kind=parse_noise_kind(noise["kind"]),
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
    _learn_lengths(spec, results)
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


def _learn_lengths(spec: dict[str, Any], results: Any) -> None:
    """Tell later plans how long this kind of evaluation's episodes were (a cache that
    cannot be written costs a plan its estimate, never the unit its result)."""
    from filelock import Timeout

    from roughnav.pipeline.plan import evaluation_kind, record_episode_steps

    try:
        record_episode_steps(evaluation_kind(spec), spec["evaluation"]["budget"], results)
    except (OSError, Timeout):
        pass
