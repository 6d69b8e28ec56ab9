"""A study invocation's evaluate results read back from MLflow: the episodes, the units
without results and why, and the provenance of what computed them."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

import pandas as pd

from roughnav.errors import RoughnavError
from roughnav.evaluation import read_table


def results_from_mlflow(
    uri: str, study: str, parent_run_id: str | None = None, profile: str | None = None
) -> tuple[pd.DataFrame, pd.DataFrame, str, pd.DataFrame]:
    """(results, missing, parent run id, failures) of a study invocation, read from MLflow.

    ``failures`` lists the evaluate units without results (a FAILED run, or results that
    cannot be read) with the reason; they are left out of the tables, not fatal.
    """
    runs, parent_run_id, experiment_id = evaluate_runs(uri, study, parent_run_id, profile)
    tables, failures = unit_tables(uri, runs, ("results", "missing"))
    failures = pd.concat([failures, never_finished(uri, parent_run_id, runs)], ignore_index=True)
    return (
        tables["results"],
        tables["missing"],
        parent_run_id,
        failures,
        _provenance(runs, experiment_id),
    )


def evaluate_runs(
    uri: str, study: str, parent_run_id: str | None = None, profile: str | None = None
) -> tuple[pd.DataFrame, str, str]:
    """(evaluate unit runs, parent run id, experiment id) of a study's newest invocation (or
    of the given parent run); a one-line error when there is none."""
    from roughnav.tracking import latest_parent_run, unit_runs

    if parent_run_id is None:
        parent = latest_parent_run(uri, study, profile)
        if parent is None:
            hint = f"run `roughnav study run {study}`"
            if _has_tuning(uri, study):
                hint += f"; its tuning report is `roughnav tune {study}`'s tuning.html"
            raise RoughnavError(f"no tracked study runs of {study!r} at {uri}: {hint}")
        parent_run_id = parent.info.run_id
        experiment_id = parent.info.experiment_id
    else:
        experiment_id = _given_parent(uri, study, parent_run_id, profile)
    runs = unit_runs(uri, parent_run_id, experiment_id, "evaluate")
    if runs.empty:
        raise RoughnavError(f"study {study!r}: {_no_results(uri, parent_run_id)}")
    return runs, parent_run_id, experiment_id


def _no_results(uri: str, parent_run_id: str) -> str:
    """Why an invocation has no evaluate results, and what to do, in one line."""
    from roughnav.tracking import _client, invocation_units, outcome_of

    expected, _ = invocation_units(uri, parent_run_id)
    outcome = outcome_of(_client(uri).get_run(parent_run_id)) or "never ended"
    wanted = [u for u in expected or [] if u.get("stage") == "evaluate"]
    count = f"none of its {len(wanted)} evaluate units has results" if wanted else "no results"
    return (
        f"the tracked invocation {parent_run_id[:12]} ({outcome}): {count}; "
        "rerun `roughnav study run` to finish it"
    )


#: Why an evaluate unit has no run under its invocation, by its final status there.
NO_RUN_REASONS = {
    "blocked": "blocked: an input unit failed",
    "interrupted": "interrupted: the invocation was stopped while it ran",
    "not started": "never started: the invocation was stopped first",
    "skipped": "never started: the run was stopped",
    "stopped": "stopped before it finished",
}


def never_finished(uri: str, parent_run_id: str, runs: pd.DataFrame) -> pd.DataFrame:
    """The evaluate units an invocation set out to run that have no run under it, with why
    (from the statuses it recorded as it ended; none recorded: it never ended)."""
    from roughnav.tracking import invocation_units

    expected, statuses = invocation_units(uri, parent_run_id)
    logged = set(runs.get("tags.unit", pd.Series(dtype=str)).dropna())
    rows = []
    for unit in expected or []:
        if unit.get("stage") != "evaluate" or unit["name"] in logged:
            continue
        if statuses is None:
            reason = (
                "never finished: the invocation recorded no result for it (it was killed, "
                "a unit it needed failed, or it still runs)"
            )
        else:
            status = statuses.get(unit["name"], "not started")
            reason = NO_RUN_REASONS.get(status, f"no result ({status})")
        rows.append({"unit": unit["name"], "reason": reason})
    return pd.DataFrame(rows, columns=["unit", "reason"])


def unit_tables(
    uri: str, runs: pd.DataFrame, names: tuple[str, ...]
) -> tuple[dict[str, pd.DataFrame], pd.DataFrame]:
    """The named parquet artifacts (``NAME.parquet``) of evaluate unit runs, concatenated,
    and the units left out with the reason (a FAILED run, or a table that cannot be read)."""
    from roughnav.tracking import download_artifact

    frames: dict[str, list[pd.DataFrame]] = {name: [] for name in names}
    failures = []
    with tempfile.TemporaryDirectory() as tmp:
        for _, run in runs.iterrows():
            unit = run.get("tags.unit", run.run_id)
            if run.status != "FINISHED":
                reason = run.get("tags.error") or f"the unit's run is {run.status}"
                failures.append({"unit": unit, "reason": str(reason)})
                continue
            folder = Path(tmp) / run.run_id
            folder.mkdir()
            try:
                got = {
                    name: read_table(download_artifact(uri, run.run_id, f"{name}.parquet", folder))
                    for name in names
                }
            except Exception as error:  # noqa: BLE001 - one unreadable run must not sink the report
                failures.append({"unit": unit, "reason": f"results unreadable: {error}"})
                continue
            for name, frame in got.items():
                frames[name].append(frame)
    tables = {
        name: pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()
        for name, parts in frames.items()
    }
    return tables, pd.DataFrame(failures, columns=["unit", "reason"])


def _given_parent(uri: str, study: str, run_id: str, profile: str | None = None) -> str:
    """The experiment id of a named study invocation (of ``profile``, when given); a one-line
    error when it is not one."""
    from mlflow.exceptions import MlflowException

    from roughnav.tracking import _client, require_store

    require_store(uri)
    client = _client(uri)
    try:
        run = client.get_run(run_id)
    except MlflowException:
        raise RoughnavError(f"--run {run_id}: no such run at {uri}") from None
    experiment = client.get_experiment(run.info.experiment_id).name
    if experiment != study or run.data.tags.get("role") != "study":
        raise RoughnavError(f"--run {run_id}: not an invocation of study {study!r}")
    ran = run.data.tags.get("profile")
    if profile and ran != profile:
        raise RoughnavError(f"--run {run_id}: an invocation of profile {ran!r}, not {profile!r}")
    return run.info.experiment_id


def _has_tuning(uri: str, study: str) -> bool:
    """Whether the study's experiment holds a tuning invocation."""
    from roughnav.tracking import _client

    experiment = _client(uri).get_experiment_by_name(study)
    if experiment is None:
        return False
    runs = _client(uri).search_runs([experiment.experiment_id], "tags.role = 'tune'", max_results=1)
    return bool(runs)


def _provenance(runs: pd.DataFrame, experiment_id: str) -> dict[str, Any]:
    """What computed the evaluate units, as the report shows it (distinct values joined)."""

    def values(column: str) -> str:
        if column not in runs:
            return "-"
        found = sorted({str(v) for v in runs[column].dropna()})
        return ", ".join(found) or "-"

    device = values("tags.runtime.device")
    libraries = ", ".join(
        f"{c.removeprefix('params.lib.')} {values(c)}"
        for c in sorted(runs.columns)
        if c.startswith("params.lib.")
    )
    return {
        "experiment_id": experiment_id,
        "run_ids": list(runs.run_id),
        "table": {
            "git commit": values("tags.provenance.git_commit"),
            "uncommitted changes": values("tags.provenance.git_dirty"),
            "profile": values("tags.profile"),
            "command": values("tags.provenance.command"),
            "CPU": values("tags.provenance.cpu_model"),
            "torch CPU capability": values("tags.provenance.cpu_capability"),
            "precision": values("tags.runtime.precision"),
            # Runs that record no device ran no network, or ran before the setting: the CPU.
            "device": "cpu" if device == "-" else device,
            "threads": values("tags.provenance.threads"),
            "libraries": libraries or "-",
        },
    }


def invocation_tag(uri: str, run_id: str, tag: str) -> str | None:
    """One tag of a study invocation's parent run, or None."""
    from roughnav.tracking import _client

    return _client(uri).get_run(run_id).data.tags.get(tag)
