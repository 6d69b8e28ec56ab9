"""MLflow tracking: one parent run per study invocation, a nested run per unit.

Default store: ``sqlite:///WORKSPACE/mlflow.db`` with artifacts under ``WORKSPACE/mlartifacts``
(created by the parent process before any fan-out: two processes creating a fresh database at
once crash). ``MLFLOW_TRACKING_URI`` points the same commands at a shared server.
Reports read results back from here, not from process memory.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import subprocess
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import pandas as pd

from roughnav import __version__

PARAM_LIMIT = 6000
# MLflow announces each new store's table creation and migration at INFO ("Creating initial
# MLflow database tables..."): chatter between a user and their study's progress.
for _name in ("mlflow.store.db.utils", "alembic"):
    logging.getLogger(_name).setLevel(logging.WARNING)
# Artifact downloads for reports would print a progress bar per file.
os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")
# MLflow's HTTP client retries a server that does not answer for about four minutes by
# default; a study run should say within seconds that its server is gone (a user may still
# set these).
os.environ.setdefault("MLFLOW_HTTP_REQUEST_MAX_RETRIES", "2")
os.environ.setdefault("MLFLOW_HTTP_REQUEST_BACKOFF_FACTOR", "1")
os.environ.setdefault("MLFLOW_HTTP_REQUEST_TIMEOUT", "30")

#: How an invocation ended (the parent run's ``outcome`` tag) and the MLflow status it gets.
OUTCOMES = {
    "complete": "FINISHED",
    "units-failed": "FAILED",
    "interrupted": "KILLED",
    "crashed": "FAILED",
}
#: Outcomes of an invocation that ran to its end: the ones a report reads first.
RAN_TO_THE_END = ("complete", "units-failed")


def tracking_uri(workspace: str | os.PathLike[str]) -> str:
    """$MLFLOW_TRACKING_URI, else the workspace's embedded sqlite store."""
    uri = os.environ.get("MLFLOW_TRACKING_URI")
    if uri:
        return uri
    return f"sqlite:///{Path(workspace).resolve() / 'mlflow.db'}"


def require_store(uri: str) -> None:
    """A one-line error when an embedded store does not exist (reading it would create an
    empty ``mlflow.db`` in a folder that is not a workspace); a moved one is relocated."""
    from roughnav.errors import RoughnavError

    path = _sqlite_path(uri)
    if path is not None and not path.is_file():
        raise RoughnavError(
            f"no tracked runs at {path.parent}: it has no mlflow.db (run `roughnav study run "
            "NAME --workspace DIR` first, or pass the --workspace that holds the runs)"
        )
    relocate_store(uri)


def relocate_store(uri: str) -> int:
    """Point a moved workspace's embedded store at its own artifacts; how many rows changed.

    MLflow records absolute ``file:`` artifact locations (``OLD/mlartifacts/...``). When the
    workspace folder is moved or copied elsewhere and the old folder is gone, every artifact
    read would fail and every write would recreate the old folder; the locations under a
    missing ``mlartifacts`` are rewritten to the store's own folder's."""
    import sqlite3
    from urllib.parse import unquote, urlparse

    store = _sqlite_path(uri)
    if store is None or not store.is_file():
        return 0
    here = (store.parent.resolve() / "mlartifacts").as_uri()
    changed = 0
    with contextlib.closing(sqlite3.connect(store)) as db, db:
        roots = set()
        for (location,) in db.execute("SELECT artifact_location FROM experiments"):
            if not str(location).startswith("file:"):
                continue
            recorded = Path(unquote(urlparse(location).path))
            if "mlartifacts" in recorded.parts:
                index = len(recorded.parts) - 1 - recorded.parts[::-1].index("mlartifacts")
                root = Path(*recorded.parts[: index + 1])
                if not root.exists() and root.as_uri() != here:
                    roots.add(root.as_uri())
        for old in sorted(roots):
            for table, column in (("experiments", "artifact_location"), ("runs", "artifact_uri")):
                cursor = db.execute(
                    f"UPDATE {table} SET {column} = ? || substr({column}, ?) "
                    f"WHERE substr({column}, 1, ?) = ?",
                    (here, len(old) + 1, len(old), old),
                )
                changed += cursor.rowcount
    return changed


def _client(uri: str) -> Any:
    from mlflow.tracking import MlflowClient

    return MlflowClient(tracking_uri=uri)


def _terminate(client: Any, run_id: str, status: str) -> None:
    """End a run; MLflow's "View run ... at" lines (printed for a server URI) go to standard
    error, so that a command's standard output stays its own (``--json``)."""
    with contextlib.redirect_stdout(sys.stderr):
        client.set_terminated(run_id, status)


def check_reachable(uri: str, timeout_s: float = 5.0) -> None:
    """A one-line error unless an http(s) tracking server answers within ``timeout_s``."""
    if not uri.startswith(("http://", "https://")):
        return
    import urllib.error
    import urllib.request

    try:
        with urllib.request.urlopen(f"{uri.rstrip('/')}/health", timeout=timeout_s):
            pass
    except urllib.error.HTTPError:
        return  # it answers (a proxy may not serve /health): reachable
    except (OSError, ValueError) as error:
        reason = getattr(error, "reason", error)
        raise tracking_error(uri, reason) from None


def tracking_error(uri: str, error: BaseException | str) -> Exception:
    """The one-line error of a tracking store or server that cannot be used."""
    from roughnav.errors import RoughnavError

    text = str(error).strip().splitlines()
    first = text[-1] if text else type(error).__name__
    if uri.startswith(("http://", "https://")):
        fix = (
            "start the server (`mlflow server --port PORT`) or unset MLFLOW_TRACKING_URI to "
            "track in the workspace"
        )
    else:
        fix = "check that the workspace (and its mlflow.db) is writable"
    return RoughnavError(f"cannot use the MLflow tracking store {uri}: {first[:200]}; {fix}")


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


def _sqlite_path(uri: str) -> Path | None:
    prefix = "sqlite:///"
    return Path(uri[len(prefix) :]) if uri.startswith(prefix) else None


def prepare_store(uri: str, workspace: str | os.PathLike[str]) -> bool:
    """Give a workspace a fresh embedded store from an empty template; True if it copied one.

    A new MLflow sqlite store runs every schema migration (2.5-5 s of alembic on a 2-core CPU,
    paid by each new workspace). The migrated empty store is kept once per MLflow version in
    the cache directory and copied; the copy's Default experiment (id 0) is pointed at the
    workspace's ``mlartifacts/0``. Other stores (a server, an existing file) are left alone.
    """
    import shutil
    import sqlite3
    import tempfile

    import mlflow

    from roughnav.storage import cache_dir, file_mode

    path = _sqlite_path(uri)
    if path is None or path.exists():
        return False
    template = cache_dir() / "mlflow" / f"empty-{mlflow.__version__}.db"
    if not template.exists():
        template.parent.mkdir(parents=True, exist_ok=True)
        scratch = Path(tempfile.mkdtemp(prefix=".template-", dir=template.parent))
        try:
            _client(f"sqlite:///{scratch / 'mlflow.db'}").get_experiment("0")  # migrates
            os.replace(scratch / "mlflow.db", template)  # atomic: whole or absent
        finally:
            shutil.rmtree(scratch, ignore_errors=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".mlflow.db.", suffix=".tmp", dir=path.parent)
    os.fchmod(fd, file_mode())  # the user's umask, not mkstemp's 0600
    os.close(fd)
    try:
        shutil.copyfile(template, tmp)
        default = (Path(workspace).resolve() / "mlartifacts" / "0").as_uri()
        with sqlite3.connect(tmp) as db:
            db.execute(
                "UPDATE experiments SET artifact_location = ? WHERE experiment_id = 0", (default,)
            )
        db.close()
        try:
            os.link(tmp, path)  # atomic and never over a store another process made meanwhile
        except FileExistsError:
            return False
    finally:
        Path(tmp).unlink(missing_ok=True)
    return True


def ensure_experiment(uri: str, name: str, workspace: str | os.PathLike[str]) -> str:
    """The experiment's id, created (with the store) if needed."""
    prepare_store(uri, workspace)
    relocate_store(uri)
    client = _client(uri)
    experiment = client.get_experiment_by_name(name)
    if experiment is not None:
        return experiment.experiment_id
    location = None
    if uri.startswith("sqlite:"):
        location = (Path(workspace).resolve() / "mlartifacts" / name).as_uri()
    from mlflow.exceptions import MlflowException

    # The MLflow UI opens an experiment without a kind on its GenAI "first trace" page; a
    # study's experiment is model development, so it opens on its runs.
    tags = {"mlflow.experimentKind": "custom_model_development"}
    try:
        return client.create_experiment(name, artifact_location=location, tags=tags)
    except MlflowException:  # another process (a second `roughnav tune`) made it meanwhile
        experiment = client.get_experiment_by_name(name)
        if experiment is None:
            raise
        return experiment.experiment_id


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


def log_artifacts(uri: str, run_id: str, paths: Iterable[Path], folder: str | None = None) -> None:
    """Attach files to a run."""
    client = _client(uri)
    for path in paths:
        client.log_artifact(run_id, str(path), folder)
