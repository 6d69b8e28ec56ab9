"""The tracking store: its URI, creation from a migrated template, relocation of a moved
workspace, reachability, experiments and the client."""

from __future__ import annotations

import contextlib
import logging
import os
from pathlib import Path
from typing import Any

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
    workspace folder is moved elsewhere, every artifact read would fail and every write would
    recreate the old folder; when it is copied, the copy's new runs would write their
    artifacts into the original's folder (lost to the copy once the original goes). The
    locations under an ``mlartifacts`` that is not the store's own folder's (missing, or
    another folder) are rewritten to it; the same folder reached by another path (a mount,
    a symlink) is left alone."""
    import sqlite3
    from urllib.parse import unquote, urlparse

    store = _sqlite_path(uri)
    if store is None or not store.is_file():
        return 0
    own = store.parent.resolve() / "mlartifacts"
    here = own.as_uri()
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
                if root.as_uri() != here and not _same_folder(root, own):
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


def _same_folder(a: Path, b: Path) -> bool:
    """Whether two paths name one existing folder."""
    try:
        return os.path.samefile(a, b)
    except OSError:  # either is missing
        return False


def _client(uri: str) -> Any:
    from mlflow.tracking import MlflowClient

    return MlflowClient(tracking_uri=uri)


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
