"""Reading runs back: a study's invocations, the newest that ran to its end, its units' runs
as pandas, and their artifacts."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import pandas as pd

from roughnav.tracking.store import _client, require_store

#: Outcomes of an invocation that ran to its end: the ones a report reads first.
RAN_TO_THE_END = ("complete", "units-failed")


def invocation_units(uri: str, run_id: str) -> tuple[list[dict] | None, dict[str, str] | None]:
    """(units it set out to run, each unit's final status) of an invocation; None for what
    it did not record (an older roughnav; a run killed before its end has no statuses)."""
    import tempfile

    found = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in ("units.json", "statuses.json"):
            try:
                path = download_artifact(uri, run_id, name, tmp)
                found.append(json.loads(Path(path).read_text()))
            except Exception:  # noqa: BLE001 - absent or unreadable: not recorded
                found.append(None)
    return found[0], found[1]


def study_names(uri: str) -> list[str]:
    """The experiments (studies) of a store that hold at least one study invocation."""
    require_store(uri)
    client = _client(uri)
    names = []
    for experiment in client.search_experiments():
        runs = client.search_runs([experiment.experiment_id], "tags.role = 'study'", max_results=1)
        if runs:
            names.append(experiment.name)
    return sorted(names)


def study_profiles(uri: str, study: str) -> list[str]:
    """The profiles of a study's tracked invocations, sorted."""
    client = _client(uri)
    experiment = client.get_experiment_by_name(study)
    if experiment is None:
        return []
    runs = client.search_runs([experiment.experiment_id], "tags.role = 'study'")
    return sorted({r.data.tags.get("profile") for r in runs if r.data.tags.get("profile")})


def outcome_of(run: Any) -> str | None:
    """How an invocation ended (``OUTCOMES``), None while it runs or after ``kill -9``; an
    invocation of an older roughnav has no tag: FINISHED reads as complete, FAILED as ran to
    the end with failed units."""
    tag = run.data.tags.get("outcome")
    if tag:
        return tag
    legacy = {"FINISHED": "complete", "FAILED": "units-failed", "KILLED": "interrupted"}
    return legacy.get(run.info.status)


def latest_parent_run(uri: str, study: str, profile: str | None = None) -> Any:
    """The newest parent run of a study (optionally of one profile) that ran to its end, or
    None.

    An invocation interrupted, crashed, still running or killed (which leaves it RUNNING) is
    passed over for the newest one that ran to its end, so that an empty or partial
    invocation never shadows a whole one; when none did, the newest that ended at all, else
    the newest."""
    require_store(uri)
    client = _client(uri)
    experiment = client.get_experiment_by_name(study)
    if experiment is None:
        return None
    query = "tags.role = 'study'"
    if profile:
        query += f" and tags.profile = '{profile}'"
    runs = client.search_runs(
        [experiment.experiment_id], query, order_by=["attributes.start_time DESC"]
    )
    whole = [run for run in runs if outcome_of(run) in RAN_TO_THE_END]
    ended = [run for run in runs if run.info.status != "RUNNING"]
    return (whole or ended or runs or [None])[0]


def unit_runs(uri: str, parent_run_id: str, experiment_id: str, stage: str) -> pd.DataFrame:
    """The parent's nested runs of one stage as pandas (params.*, metrics.*, tags.*)."""
    return nested_runs(uri, parent_run_id, experiment_id, f" and tags.stage = '{stage}'")


def nested_runs(uri: str, parent_run_id: str, experiment_id: str, extra: str = "") -> pd.DataFrame:
    """Every nested run of a parent (``extra``: more of the filter) as pandas."""
    import mlflow
    from mlflow.tracking._tracking_service import utils

    query = f"tags.mlflow.parentRunId = '{parent_run_id}'{extra}"
    # mlflow.search_runs reads the global tracking URI, and setting it also exports
    # $MLFLOW_TRACKING_URI: left set, every later workspace of this process would log here.
    previous, env = utils._tracking_uri, os.environ.get("MLFLOW_TRACKING_URI")
    mlflow.set_tracking_uri(uri)
    try:
        return mlflow.search_runs([experiment_id], filter_string=query, output_format="pandas")
    finally:
        mlflow.set_tracking_uri(previous)
        if env is None:
            os.environ.pop("MLFLOW_TRACKING_URI", None)
        else:
            os.environ["MLFLOW_TRACKING_URI"] = env


def download_artifact(uri: str, run_id: str, path: str, dst: str | os.PathLike[str]) -> Path:
    """One artifact of a run, downloaded into dst."""
    return Path(_client(uri).download_artifacts(run_id, path, str(dst)))
