"""Writing runs: a study invocation's parent run, a nested run per unit (params, metrics,
tags, artifacts), failures and how the invocation ended."""

from __future__ import annotations

import contextlib
import json
import math
import subprocess
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from roughnav import __version__
from roughnav.tracking.store import _client

PARAM_LIMIT = 6000


#: How an invocation ended (the parent run's ``outcome`` tag) and the MLflow status it gets.
OUTCOMES = {
    "complete": "FINISHED",
    "units-failed": "FAILED",
    "interrupted": "KILLED",
    "crashed": "FAILED",
}


def _terminate(client: Any, run_id: str, status: str) -> None:
    """End a run; MLflow's "View run ... at" lines (printed for a server URI) go to standard
    error, so that a command's standard output stays its own (``--json``)."""
    with contextlib.redirect_stdout(sys.stderr):
        client.set_terminated(run_id, status)


def git_commit() -> str:
    """The source tree's git commit, or 'unknown'."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=5,
        )
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def base_tags(study: str, profile: str) -> dict[str, str]:
    """Tags every run of a study invocation carries."""
    return {
        "study": study,
        "profile": profile,
        "git_commit": git_commit(),
        "roughnav_version": __version__,
    }


def start_parent(
    uri: str,
    experiment_id: str,
    study: str,
    profile: str,
    params: dict,
    units: list[dict[str, str]] | None = None,
    extra_tags: dict[str, str] | None = None,
) -> str:
    """Open the invocation's parent run, with the units it will run (``units.json``: name,
    stage, key) so that a report can name those that never finished; its id."""
    client = _client(uri)
    tags = {**base_tags(study, profile), "role": "study", **(extra_tags or {})}
    run = client.create_run(experiment_id, tags=tags, run_name=f"{study}-{profile}")
    _log_params(client, run.info.run_id, params)
    if units is not None:
        client.log_text(run.info.run_id, json.dumps(units, indent=1), "units.json")
    return run.info.run_id


def end_run(uri: str, run_id: str, failed: bool = False) -> None:
    """Close a run as FINISHED or FAILED."""
    _terminate(_client(uri), run_id, "FAILED" if failed else "FINISHED")


def end_invocation(uri: str, run_id: str, outcome: str, statuses: dict[str, str]) -> None:
    """Close a study invocation: its ``outcome`` tag, every unit's status (``statuses.json``)
    and the MLflow status of the outcome (``OUTCOMES``)."""
    client = _client(uri)
    client.log_text(run_id, json.dumps(statuses, indent=1), "statuses.json")
    client.set_tag(run_id, "outcome", outcome)
    _terminate(client, run_id, OUTCOMES[outcome])


def flatten(d: Any, prefix: str = "") -> dict[str, str]:
    """Nested dicts and lists to 'a.b.0' keys with string values."""
    out: dict[str, str] = {}
    if isinstance(d, dict):
        for key, value in d.items():
            out.update(flatten(value, f"{prefix}{key}."))
    elif isinstance(d, (list, tuple)) and any(isinstance(v, (dict, list)) for v in d):
        for i, value in enumerate(d):
            out.update(flatten(value, f"{prefix}{i}."))
    else:
        out[prefix.rstrip(".")] = str(d)[:PARAM_LIMIT]
    return out


def _log_params(client: Any, run_id: str, params: dict) -> None:
    from mlflow.entities import Param

    items = [Param(k, v) for k, v in sorted(flatten(params).items()) if k]
    for i in range(0, len(items), 100):
        client.log_batch(run_id, params=items[i : i + 100])


def _metrics(metrics: dict[str, Any], history: Iterable[dict[str, Any]]) -> list[Any]:
    from mlflow.entities import Metric

    out = []
    final_step = 0
    for row in history:
        step = int(row.get("step", row.get("epoch", 0)))
        final_step = max(final_step, step)
        for key, value in row.items():
            if key in ("step", "epoch") or not isinstance(value, (int, float)):
                continue
            if math.isfinite(float(value)):
                out.append(Metric(key, float(value), 0, step))
    # The unit's final metrics at the curve's last step, so a curve has no stray point at 0.
    seen = {(m.key, m.step) for m in out}
    for key, value in metrics.items():
        if isinstance(value, (int, float)) and math.isfinite(float(value)):
            if (key, final_step) not in seen:
                out.append(Metric(key, float(value), 0, final_step))
    return out


def log_unit(
    uri: str,
    experiment_id: str,
    parent_run_id: str,
    unit: dict[str, Any],
    manifest: dict[str, Any],
    artifacts: Iterable[Path],
    tags: dict[str, str],
) -> str:
    """A nested run for one unit: flattened spec, metrics and curves, artifacts; its id."""
    client = _client(uri)
    run_tags = {
        **tags,
        "mlflow.parentRunId": parent_run_id,
        "unit": unit["name"],
        "stage": unit["stage"],
        "unit_key": unit["key"],
        # The precision chosen and the CPU it was chosen on (roughnav.learned.precision).
        **{f"runtime.{k}": str(v) for k, v in manifest.get("runtime", {}).items()},
        # What computed this unit (a cached unit keeps its own commit, not today's).
        **{f"provenance.{k}": v for k, v in flatten(manifest.get("provenance", {})).items()},
    }
    provenance = manifest.get("provenance", {})
    if "git_commit" in provenance:
        run_tags["git_commit"] = str(provenance["git_commit"])
    run = client.create_run(experiment_id, tags=run_tags, run_name=unit["name"])
    run_id = run.info.run_id
    try:
        params = dict(unit["spec"])
        resolved = unit.get("deps", {}).get("config")
        if resolved is not None and resolved != unit["spec"]:
            params["resolved"] = resolved  # every field after the named config and its changes
        params["lib"] = provenance.get("libraries", {})
        _log_params(client, run_id, params)
        metrics = _metrics(manifest.get("metrics", {}), manifest.get("history", []))
        for i in range(0, len(metrics), 1000):
            client.log_batch(run_id, metrics=metrics[i : i + 1000])
        for path in artifacts:
            client.log_artifact(run_id, str(path))
    except Exception:
        _terminate(client, run_id, "FAILED")
        raise
    _terminate(client, run_id, "FINISHED")
    return run_id


def log_failure(
    uri: str, experiment_id: str, parent_run_id: str, unit: dict, traceback: str, tags: dict
) -> str:
    """A FAILED nested run holding the traceback."""
    client = _client(uri)
    run_tags = {**tags, "mlflow.parentRunId": parent_run_id, "unit": unit["name"]}
    run_tags["stage"] = unit["stage"]
    lines = traceback.strip().splitlines()
    run_tags["error"] = (lines[-1] if lines else "failed")[:500]
    run = client.create_run(experiment_id, tags=run_tags, run_name=unit["name"])
    client.log_text(run.info.run_id, traceback, "traceback.txt")
    _terminate(client, run.info.run_id, "FAILED")
    return run.info.run_id


def log_artifacts(uri: str, run_id: str, paths: Iterable[Path], folder: str | None = None) -> None:
    """Attach files to a run."""
    client = _client(uri)
    for path in paths:
        client.log_artifact(run_id, str(path), folder)
