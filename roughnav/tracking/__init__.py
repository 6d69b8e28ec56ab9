"""MLflow tracking: one parent run per study invocation, a nested run per unit.

Default store: ``sqlite:///WORKSPACE/mlflow.db`` with artifacts under ``WORKSPACE/mlartifacts``
(created by the parent process before any fan-out: two processes creating a fresh database at
once crash). ``MLFLOW_TRACKING_URI`` points the same commands at a shared server.
Reports read results back from here, not from process memory.
"""

from roughnav.tracking.read import (
    RAN_TO_THE_END,
    download_artifact,
    invocation_units,
    latest_parent_run,
    nested_runs,
    outcome_of,
    study_names,
    study_profiles,
    unit_runs,
)
from roughnav.tracking.runs import (
    OUTCOMES,
    PARAM_LIMIT,
    _log_params,
    _metrics,
    _terminate,
    base_tags,
    end_invocation,
    end_run,
    flatten,
    git_commit,
    log_artifacts,
    log_failure,
    log_unit,
    start_parent,
)
from roughnav.tracking.store import (
    _client,
    _sqlite_path,
    check_reachable,
    ensure_experiment,
    prepare_store,
    relocate_store,
    require_store,
    tracking_error,
    tracking_uri,
)

__all__ = [
    "OUTCOMES",
    "PARAM_LIMIT",
    "RAN_TO_THE_END",
    "_client",
    "_log_params",
    "_metrics",
    "_sqlite_path",
    "_terminate",
    "base_tags",
    "check_reachable",
    "download_artifact",
    "end_invocation",
    "end_run",
    "ensure_experiment",
    "flatten",
    "git_commit",
    "invocation_units",
    "latest_parent_run",
    "log_artifacts",
    "log_failure",
    "log_unit",
    "nested_runs",
    "outcome_of",
    "prepare_store",
    "relocate_store",
    "require_store",
    "start_parent",
    "study_names",
    "study_profiles",
    "tracking_error",
    "tracking_uri",
    "unit_runs",
]
