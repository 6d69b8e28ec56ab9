"""Running a study: expand, reuse finished units, fan the rest out, track, record.

Units run through one ``concurrent.futures`` interface: a local process pool
(``--executor local --workers N``) or a dask.distributed cluster
(``--executor dask --address tcp://HOST:PORT``, via ``Client.get_executor()``). A unit runs
once all its inputs are finished; a failed unit blocks only its consumers.
"""

from __future__ import annotations

import concurrent.futures as cf
import os
import platform
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from roughnav.errors import Interrupted, RoughnavError
from roughnav.learned.device import device_setting, resolve_device
from roughnav.pipeline.fingerprint import invocation_provenance
from roughnav.pipeline.graph import Pipeline
from roughnav.pipeline.schema import Study
from roughnav.pipeline.units import Unit, expand
from roughnav.pipeline.worker import (
    WorkerContext,
    available_cores,
    execute,
    unit_payload,
    watch_parent,
)
from roughnav.pipeline.workspace import Workspace
from roughnav.progress import read_progress, stop_path

EXECUTORS = ("local", "dask")
#: Files up to this size are re-attached to the MLflow run of a cached unit.
SMALL_ARTIFACT = 5 * 2**20


@dataclass
class RunSummary:
    """What one invocation did, unit by unit."""

    statuses: dict[str, str] = field(default_factory=dict)
    """unit name -> computed | cached | failed | blocked | stopped | skipped | interrupted |
    not started."""
    errors: dict[str, str] = field(default_factory=dict)
    """unit name -> the error of a failed unit."""
    untracked: dict[str, str] = field(default_factory=dict)
    """unit name -> why a stored unit could not be logged to MLflow (a rerun logs it)."""
    parent_run_id: str | None = None
    seconds: float = 0.0
    reused_invocation: bool = False
    """True when every unit was stored and already tracked by ``parent_run_id``, the study's
    newest complete invocation, so this one opened no runs."""

    def count(self, status: str) -> int:
        """Units with a status."""
        return sum(1 for s in self.statuses.values() if s == status)

    @property
    def failed(self) -> list[str]:
        """Failed units' names."""
        return [n for n, s in self.statuses.items() if s == "failed"]


def _start_order(units: list[Unit], workspace: Workspace, depth: dict[str, int]) -> list[Unit]:
    """Units in the order free slots go to them: nearer a result first, mid-run state last.

    A unit that holds no mid-run state loses all its work if the run is cut short (a session
    ends, a job's wall time runs out); one that holds it loses at most
    ``execution.resume_every_s``. Starting the first kind first gives it the longest
    uninterrupted stretch. Among those, a unit deeper in the graph (an evaluation whose
    controller is stored) goes before a shallower one (a new training), as Dask's ordering
    finishes a branch before it opens another: a result lands as soon as its inputs allow.
    Otherwise the expansion order stands (stable sort). ``depth`` is ``_depths(units)``.
    """
    return sorted(units, key=lambda unit: (workspace.resume_path(unit).is_file(), -depth[unit.key]))


def _depths(units: list[Unit]) -> dict[str, int]:
    """Each unit's depth: 0 without inputs among ``units``, else one more than its deepest."""
    by_key = {unit.key: unit for unit in units}
    depth: dict[str, int] = {}

    def of(key: str) -> int:
        if key not in depth:
            inputs = [k for k in by_key[key].inputs if k in by_key]
            depth[key] = 1 + max(map(of, inputs)) if inputs else 0
        return depth[key]

    for unit in units:
        of(unit.key)
    return depth


def make_executor(kind: str, workers: int, address: str | None) -> tuple[cf.Executor, Any, int]:
    """The executor, whatever must be closed after it, and how many units run at once.

    Units are submitted only as slots free up, so a unit reported as started is running.
    """
    check_executor(kind, workers)
    if kind == "local":
        pool = cf.ProcessPoolExecutor(
            max_workers=workers,
            mp_context=WorkerContext(),  # spawned, deaf to Ctrl-C: the run ends them itself
            initializer=watch_parent,  # a killed run takes its workers with it
            initargs=(os.getpid(),),
        )
        return pool, None, workers
    if kind == "dask":
        if not address:
            raise RoughnavError("--executor dask needs --address tcp://HOST:PORT")
        try:
            from distributed import Client
        except ImportError:
            raise RoughnavError(
                "--executor dask needs dask.distributed: pip install 'roughnav[dask]'"
            ) from None

        try:
            client = Client(address, timeout=20)
        except OSError as error:
            raise RoughnavError(f"cannot reach the Dask scheduler at {address}: {error}") from None
        slots = max(1, sum(client.nthreads().values()))
        return client.get_executor(pure=False), client, slots
    raise AssertionError(kind)  # pragma: no cover - check_executor allows no other kind


#: The Dask resource a unit whose networks run on a GPU asks for (``dask worker --resources
#: GPU=1`` declares one per worker).
GPU_RESOURCE = "GPU"
#: Stages that run torch networks (a GPU helps them; the others render, plan or write).
TORCH_STAGES = ("train-cvae", "train", "evaluate")


def needs_gpu(unit: Unit) -> bool:
    """Whether a unit's networks run on a GPU (its key says so: ``deps["device"]``)."""
    return unit.stage in TORCH_STAGES and unit.deps.get("device") == "cuda"


def dask_placement(
    unit: Unit, client: Any, declared: dict[str, dict[str, float]] | None = None
) -> dict[str, Any]:
    """Where Dask may run a unit: the resources its stage declares (``execution.resources``)
    and one ``GPU`` for a unit on a GPU; a unit that asks for none goes to the workers that
    offer no GPU when there are some (GPUs stay free for the training units), else anywhere."""
    resources = dict((declared or {}).get(unit.stage, {}))
    if needs_gpu(unit):
        resources[GPU_RESOURCE] = max(1.0, resources.get(GPU_RESOURCE, 1.0))
    if resources:
        return {"resources": resources}
    workers = client.scheduler_info(n_workers=-1).get("workers", {})
    plain = sorted(a for a, w in workers.items() if not w.get("resources", {}).get(GPU_RESOURCE))
    return {"workers": plain, "allow_other_workers": False} if plain else {}


def check_executor(kind: str, workers: int) -> None:
    """A one-line error for an unknown executor or a worker count below 1."""
    if kind not in EXECUTORS:
        raise RoughnavError(f"unknown executor {kind!r}: use one of {', '.join(EXECUTORS)}")
    if kind == "local" and workers < 1:
        raise RoughnavError(f"--workers {workers}: use 1 or more")


def shutdown(pool: cf.Executor, closer: Any, now: bool = False) -> None:
    """Close an executor from ``make_executor``: waiting for its running units, or with
    ``now`` (an interrupted run) ending a local pool's workers at once (their units' mid-run
    states stay for the next run)."""
    if closer is None:
        if now:
            for process in list(getattr(pool, "_processes", {}).values()):
                process.terminate()
        pool.shutdown(wait=True, cancel_futures=True)
    else:  # Dask's ClientExecutor has no cancel_futures
        pool.shutdown(wait=True)
        closer.close()


def _threads(study: Study, workers: int) -> int:
    if study.execution.threads:
        return study.execution.threads
    return max(1, available_cores() // max(workers, 1))


#: Stages whose units run no torch, so their threads never matter (the threads hint skips them).
THREADLESS_STAGES = ("report",)


def oversubscription_warning(
    study: Study, workers: int, workspace: Workspace | None = None
) -> str | None:
    """A hint when other processes already keep this machine's cores busy and the default
    torch threads per unit would oversubscribe them (None when they would not, or when the
    threads were chosen). Busy: the 1-minute load average, or, where more, the units other
    processes on this host compute in ``workspace`` now (a run started seconds after another
    sees them before the load average does)."""
    threads = _threads(study, workers)
    if study.execution.threads or threads == 1:
        return None
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):  # no load average on this platform
        load = 0.0
    host = platform.node()
    held = workspace.held_claims() if workspace is not None else []
    running = sum(1 for h in held if h.get("host") == host and h.get("pid") != os.getpid())
    cores = available_cores()
    busy = max(load, float(running))
    if busy < 1.0 or busy + workers * threads <= cores + 0.5:
        return None
    if running > load:
        what = f"{running} unit(s) of another run compute in this workspace now"
    else:
        what = f"load average {load:.1f}"
    return (
        f"{what} on {cores} cores: {workers} worker(s) x {threads} torch "
        "threads would oversubscribe them, and oversubscribed torch threads wait on each "
        "other; pass --threads 1"
    )


def _discard(workspace: Workspace, unit: Unit) -> None:
    workspace.clear_resume(unit)  # forced: start over, not resume
    workspace.remove_unit(unit, "forced")


def run_study(
    study: Study,
    pipeline: Pipeline,
    workspace: Workspace,
    executor: str = "local",
    workers: int = 1,
    address: str | None = None,
    force: tuple[str, ...] = (),
    track: bool = True,
    on_event: Callable[[str, Unit, int, int, dict[str, Any]], None] | None = None,
    poll_s: float = 0.5,
    targets: tuple[str, ...] = (),
    stop: Callable[[], bool] | None = None,
    tracking: dict[str, Any] | None = None,
    record: bool = True,
    pool: tuple[cf.Executor, Any, int] | None = None,
    narrowed: str | None = None,
) -> RunSummary:
    """Run every unit of a study that is not finished yet; return what happened.

    ``on_event(kind, unit, finished, total, detail)`` hears of every unit: kind is started,
    progress (detail: the unit's progress record, read from its worker's progress file every
    ``poll_s`` seconds), computed or cached (detail: seconds and metrics), failed, blocked,
    stopped or skipped (detail: the error). ``targets``: run only the units of these stages and
    what they need. ``stop()``: once true, nothing new starts (the rest is skipped). A unit's
    stop file (``roughnav.progress.stop_path``) stops it as "stopped". ``tracking``: log the
    units under this parent run (a tuning trial's) instead of opening one; ``record``: write
    the study's run record (``roughnav study status``); ``pool``: an executor from
    ``make_executor`` kept open by the caller (a tuner reuses one across trials);
    ``narrowed``: what a run restricted to some methods or seeds ran (``--method a; --seed
    0``), tagged on the invocation so that its report says so.
    """
    for stage in force:
        if stage not in pipeline.order:
            allowed = ", ".join(pipeline.order)
            raise RoughnavError(f"--force {stage!r}: unknown stage; use one of {allowed}")
    for stage in study.execution.resources:
        if stage not in pipeline.order:
            allowed = ", ".join(pipeline.order)
            raise RoughnavError(
                f"execution.resources: unknown stage {stage!r}; use one of {allowed}"
            )
    if executor == "local":  # a GPU asked for must be here (a cluster's workers check theirs)
        resolve_device(device_setting())
        resolve_device(device_setting(evaluation=True))
    units = expand(study, pipeline)
    if targets:
        units = needed_units(units, targets)
    by_key = {u.key: u for u in units}
    if pool is None:
        check_executor(executor, workers)  # before anything is created
    check_writable(workspace)
    workspace.sweep()
    forced = {s for stage in force for s in pipeline.downstream(stage)}
    for unit in units:
        if unit.stage in forced:
            _discard(workspace, unit)
    provenance = invocation_provenance()
    own_tracking = tracking is None and track
    current = _current_invocation(study, workspace, units, narrowed) if own_tracking else None
    if current is not None:  # every unit stored and already tracked: nothing new to record
        summary = RunSummary(parent_run_id=current, reused_invocation=True)
        for i, unit in enumerate(units):
            summary.statuses[unit.name] = "cached"
            if on_event is not None:
                on_event("cached", unit, i + 1, len(units), {})
        if record:
            _write_record(workspace, study, summary, units, "complete")
        workspace.sweep()  # what a killed run's dying workers left meanwhile
        return summary
    own_pool = pool is None
    pool, closer, slots = make_executor(executor, workers, address) if pool is None else pool
    if own_tracking:
        try:
            tracking = _start_tracking(study, workspace, units, narrowed)
        except BaseException:
            if own_pool:
                shutdown(pool, closer)
            raise
    elif not track:
        tracking = None
    summary = RunSummary(parent_run_id=tracking and tracking["parent_run_id"])
    start = time.perf_counter()
    done: set[str] = set()
    dead: set[str] = set()
    running: dict[cf.Future, Unit] = {}
    total = len(units)

    seen_progress: dict[str, float] = {}

    def event(kind: str, unit: Unit, detail: dict[str, Any] | None = None) -> None:
        if on_event is not None:
            on_event(kind, unit, len(done) + len(dead), total, detail or {})

    def finish(
        unit: Unit, status: str, error: str | None = None, manifest: dict | None = None
    ) -> None:
        summary.statuses[unit.name] = status
        (done if status in ("computed", "cached") else dead).add(unit.key)
        if error:
            summary.errors[unit.name] = error
        workspace.progress_path(unit).unlink(missing_ok=True)
        detail: dict[str, Any] = {"error": error} if error else {}
        if manifest:
            detail.update(seconds=manifest.get("seconds"), metrics=manifest.get("metrics", {}))
        event(status, unit, detail)
        if record:
            _write_record(workspace, study, summary, units)

    def poll_progress() -> None:
        for unit in running.values():
            record = read_progress(workspace.progress_path(unit))
            if record and record.get("time", 0) > seen_progress.get(unit.key, 0):
                seen_progress[unit.key] = record["time"]
                event("progress", unit, record)

    def pending(unit: Unit) -> bool:
        return unit.key not in done and unit.key not in dead and unit not in running.values()

    def ready(unit: Unit) -> bool:
        tolerant = pipeline.stage(unit.stage).tolerates_failed_inputs
        return all(k in done or (tolerant and k in dead) for k in unit.inputs)

    def reusable(unit: Unit) -> dict[str, Any] | None:
        """The stored unit's manifest if it was computed from the inputs finished now (a
        report built while an input had failed is built again once that input is stored)."""
        manifest, stale = workspace.reusable(unit, present(unit))
        if stale:
            _discard(workspace, unit)
        return manifest

    def present(unit: Unit) -> list[str]:
        return [k for k in unit.inputs if k in done]

    def track_cached(unit: Unit, manifest: dict[str, Any]) -> None:
        try:
            _track_cached(tracking, unit, manifest, workspace)
        except Exception as error:  # noqa: BLE001 - the unit is stored; a rerun logs it
            summary.untracked[unit.name] = _short(error)

    def settle(stopping: bool) -> None:
        """Skip, block and take from the cache every unit it applies to, until none is left:
        a cached unit readies its consumers before any slot is handed out."""
        changed = True
        while changed:
            changed = False
            for unit in units:
                if not pending(unit):
                    continue
                if stopping:
                    finish(unit, "skipped", "the run was stopped")
                elif not pipeline.stage(unit.stage).tolerates_failed_inputs and any(
                    k in dead for k in unit.inputs
                ):
                    finish(unit, "blocked", "an input unit failed")
                elif ready(unit) and (manifest := reusable(unit)) is not None:
                    if tracking:
                        track_cached(unit, manifest)
                    finish(unit, "cached", manifest=manifest)
                else:
                    continue
                changed = True

    outcome = "crashed"
    try:
        depth = _depths(units)  # the graph is fixed for the run: computed once, not every pass
        while len(done) + len(dead) < total:
            settle(stop is not None and stop())
            for unit in _start_order(units, workspace, depth):
                if len(running) >= slots:
                    break
                if not pending(unit) or not ready(unit):
                    continue
                job = {
                    "unit": unit_payload(unit),
                    "run": pipeline.stage(unit.stage).run,
                    "workspace": str(workspace.root),
                    "inputs": {
                        k: (str(workspace.unit_dir(by_key[k])), workspace.manifest(by_key[k]))
                        for k in present(unit)
                    },
                    "provenance": provenance,
                    # A Dask job takes its worker's share of that host's cores (job_threads).
                    "threads": study.execution.threads
                    if closer is not None
                    else _threads(study, workers),
                    "device": device_setting(evaluation=unit.stage == "evaluate"),
                    "resume_every_s": study.execution.resume_every_s,
                    "tracking": tracking,
                }
                stop_path(workspace.progress_path(unit)).unlink(missing_ok=True)
                placement = {}
                if closer is not None:
                    placement = dask_placement(unit, closer, study.execution.resources)
                running[pool.submit(execute, job, **placement)] = unit
                event("started", unit)
            if not running:
                continue
            finished, _ = cf.wait(list(running), timeout=poll_s, return_when=cf.FIRST_COMPLETED)
            poll_progress()
            for future in finished:
                unit = running.pop(future)
                try:
                    result = future.result()
                except Exception as error:  # a crashed worker process, a lost Dask worker
                    finish(unit, "failed", f"worker crashed: {error!r}")
                    workspace.record_failure(unit, repr(error))
                    continue
                status = result["status"]
                if status == "cached" and tracking:  # another process stored it meanwhile
                    track_cached(unit, result["manifest"])
                if result.get("tracking_error"):
                    summary.untracked[unit.name] = result["tracking_error"]
                finish(unit, status, result.get("error"), result.get("manifest"))
        outcome = "units-failed" if summary.failed else "complete"
    except KeyboardInterrupt:  # Ctrl-C, or SIGTERM turned into it by the CLI
        outcome = "interrupted"
        for unit in running.values():
            summary.statuses[unit.name] = "interrupted"
        for unit in units:
            summary.statuses.setdefault(unit.name, "not started")
        stored = [u for u in units if summary.statuses[u.name] in ("computed", "cached")]
        raise Interrupted(len(stored), total, [u.name for u in running.values()]) from None
    finally:
        interrupted = outcome in ("interrupted", "crashed")
        for future in running:
            future.cancel()
        if own_pool:
            shutdown(pool, closer, now=interrupted)
        # again at the end: a killed run's dying workers may still have held their claims at
        # the start, and the staging they left would otherwise stay until the next run
        workspace.sweep()
        summary.seconds = time.perf_counter() - start
        if tracking and own_tracking:
            _end_tracking(tracking, summary, outcome)
        if record:
            _write_record(workspace, study, summary, units, outcome)
    return summary


def _short(error: BaseException) -> str:
    """An error's first line, without a traceback's length."""
    text = str(error).strip().splitlines()
    return f"{type(error).__name__}: {text[0][:300] if text else ''}"


def _end_tracking(tracking: dict[str, Any], summary: RunSummary, outcome: str) -> None:
    """End the invocation's parent run as its outcome says (FINISHED only when complete;
    KILLED when interrupted; FAILED otherwise) with every unit's status beside it; best effort,
    since a tracking server may be what failed."""
    from roughnav.tracking import end_invocation

    try:
        end_invocation(tracking["uri"], tracking["parent_run_id"], outcome, summary.statuses)
    except Exception as error:  # noqa: BLE001 - the units are stored; only the record is lost
        summary.untracked["(the invocation)"] = _short(error)


def needed_units(units: list[Unit], targets: tuple[str, ...]) -> list[Unit]:
    """The units of the target stages and every unit they need, in order."""
    by_key = {u.key: u for u in units}
    keep: set[str] = set()
    stack = [u.key for u in units if u.stage in targets]
    while stack:
        key = stack.pop()
        if key not in keep:
            keep.add(key)
            stack.extend(by_key[key].inputs)
    return [u for u in units if u.key in keep]


def check_writable(workspace: Workspace) -> None:
    """A one-line error unless the workspace can be created and written (a read-only mount,
    a folder of another user's)."""
    import tempfile

    try:
        workspace.root.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=workspace.root):
            pass
    except OSError as error:
        reason = error.strerror or type(error).__name__
        raise RoughnavError(
            f"workspace {workspace.root} is not writable ({reason}): pass --workspace with a "
            "folder you can write, or set ROUGHNAV_WORKSPACE"
        ) from None


def _current_invocation(
    study: Study, workspace: Workspace, units: list[Unit], narrowed: str | None
) -> str | None:
    """The tracked invocation a rerun would only repeat, or None.

    That is the study's newest invocation of this profile when it ended complete, ran these
    very units (names and keys, narrowed the same way), and every unit is stored and passes
    its check now: a fully cached rerun then adds no runs to MLflow, and its report is that
    invocation's."""
    from roughnav.tracking import (
        _sqlite_path,
        invocation_units,
        latest_parent_run,
        outcome_of,
        tracking_uri,
    )

    uri = tracking_uri(workspace.root)
    path = _sqlite_path(uri)
    if path is not None and not path.is_file():
        return None
    try:
        parent = latest_parent_run(uri, study.name, study.profile)
        if parent is None or outcome_of(parent) != "complete":
            return None
        if parent.data.tags.get("narrowed") != narrowed:
            return None
        expected, _ = invocation_units(uri, parent.info.run_id)
    except Exception:  # noqa: BLE001 - an unreadable store: run as usual, which names it
        return None
    mine = [{"name": u.name, "stage": u.stage, "key": u.key} for u in units]
    by_name = lambda rows: sorted(rows, key=lambda r: r["name"])  # noqa: E731
    if expected is None or by_name(expected) != by_name(mine):
        return None
    # Only now the outputs (digests): a rerun that runs anything never checks them twice.
    for unit in units:
        if workspace.reusable(unit, list(unit.inputs))[0] is None:
            return None
    return parent.info.run_id


def _start_tracking(
    study: Study, workspace: Workspace, units: list[Unit], narrowed: str | None = None
) -> dict[str, Any]:
    from roughnav.tracking import (
        base_tags,
        check_reachable,
        ensure_experiment,
        start_parent,
        tracking_error,
        tracking_uri,
    )

    uri = tracking_uri(workspace.root)
    check_reachable(uri)
    expected = [{"name": u.name, "stage": u.stage, "key": u.key} for u in units]
    try:
        experiment_id = ensure_experiment(uri, study.name, workspace.root)
        parent = start_parent(
            uri,
            experiment_id,
            study.name,
            study.profile,
            study.model_dump(mode="json"),
            expected,
            {"narrowed": narrowed} if narrowed else {},
        )
    except Exception as error:  # noqa: BLE001 - a store or server that fails: one line
        raise tracking_error(uri, error) from None
    tags = base_tags(study.name, study.profile)
    return {"uri": uri, "experiment_id": experiment_id, "parent_run_id": parent, "tags": tags}


def _track_cached(tracking: dict[str, Any], unit: Unit, manifest: dict, ws: Workspace) -> None:
    from roughnav.tracking import log_unit

    folder = ws.unit_dir(unit)
    small = [
        p for p in sorted(folder.iterdir()) if p.is_file() and p.stat().st_size <= SMALL_ARTIFACT
    ]
    log_unit(
        tracking["uri"],
        tracking["experiment_id"],
        tracking["parent_run_id"],
        unit_payload(unit),
        manifest,
        small,
        {**tracking["tags"], "cached": "true"},
    )


def _write_record(
    ws: Workspace, study: Study, summary: RunSummary, units: list[Unit], outcome: str = "running"
) -> None:
    record = {
        "study": study.name,
        "profile": study.profile,
        "outcome": outcome,
        "parent_run_id": summary.parent_run_id,
        "units": {u.name: {"stage": u.stage, "key": u.key} for u in units},
        "statuses": summary.statuses,
        "errors": summary.errors,
        "time": time.time(),
    }
    ws.write_run_record(study.name, study.profile, record)


def unit_status(study: Study, pipeline: Pipeline, workspace: Workspace) -> dict[str, Any]:
    """Units grouped as done (computed by the latest run), cached, failed, running (a process
    holds its claim) and pending; and per unit its status, key, provenance (finished units),
    who runs it and its progress (running units), for a unit computed before under another
    key what changed (``why``), and for one whose killed run's mid-run state waits under an
    older key that state (``stranded``: ``study adopt`` may hand it on)."""
    from roughnav.pipeline.changes import what_changed

    record = workspace.run_record(study.name, study.profile) or {"statuses": {}}
    groups: dict[str, Any] = {"done": [], "cached": [], "failed": [], "running": [], "pending": []}
    details: dict[str, dict[str, Any]] = {}
    units = expand(study, pipeline)
    names = {u.key: u.name for u in units}
    older: dict[str, dict[str, dict[str, Any]]] = {}
    for unit in units:
        latest = record["statuses"].get(unit.name)
        manifest, broken = workspace.check(unit)  # a look only: the next run sets it aside
        failure = workspace.failure(unit) if manifest is None else None
        info: dict[str, Any] = {"stage": unit.stage, "key": unit.key}
        if broken is not None:
            info["broken"] = f"{broken}: the next run computes it again"
        if manifest is not None:
            status = "done" if latest == "computed" else "cached"
            info["provenance"] = manifest.get("provenance", {})
            if manifest.get("adopted"):
                info["adopted"] = manifest["adopted"]
        elif failure is not None:
            status = "failed"
            info["error"] = failure["traceback"].strip().splitlines()[-1]
        else:
            status = "pending"
            holder = workspace.claim_holder(unit.short)
            if holder is not None:  # a process computes it now (this or another study run)
                status = "running"
                info["running"] = holder
                progress = read_progress(workspace.progress_path(unit))
                if progress is not None:
                    info["progress"] = progress
            state = workspace.resume_path(unit)
            if state.is_file():  # a killed run's mid-run state: the next run takes it up
                saved = state.stat()
                info["resume"] = {
                    "path": str(state),
                    "saved": saved.st_mtime,
                    "bytes": saved.st_size,
                }
            if unit.stage not in older:
                older[unit.stage] = {m["name"]: m for m in workspace.manifests(unit.stage)}
            old = older[unit.stage].get(unit.name)
            if old is not None:
                info["why"] = what_changed(unit, old, names)
        info["status"] = status
        groups[status].append(unit.name)
        details[unit.name] = info
    from roughnav.pipeline.adopt import stranded_states

    for item in stranded_states(workspace, units):  # a state an edit left behind
        details[item.unit]["stranded"] = {
            "old_key": item.old_key,
            "saved": item.saved,
            "reasons": item.reasons,
            "code": item.code(),
        }
    groups["units"] = details
    return groups


def resolve_paths(name_or_path: str, studies_dir: Path) -> Path:
    """A study name in the studies folder, or a path to a user's own study file."""
    candidate = Path(name_or_path)
    if candidate.suffix in (".yaml", ".yml"):
        if not candidate.is_file():
            raise RoughnavError(f"study file {candidate} does not exist")
        return candidate
    path = studies_dir / f"{name_or_path}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in studies_dir.glob("*.yaml"))
        raise RoughnavError(f"unknown study {name_or_path!r}: use one of {', '.join(known)}")
    return path
