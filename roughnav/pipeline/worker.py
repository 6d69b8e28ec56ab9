"""Running one unit inside an executor's worker: threads, staging, atomic commit, MLflow.

``execute`` is a plain top-level function of picklable arguments, so a local process pool and
a Dask cluster run it alike. It never raises for a unit's own failure: it returns a status and
the traceback, records the failure in the workspace and in MLflow, and leaves no half-written
unit behind.
"""

from __future__ import annotations

import multiprocessing.context
import os
import shutil
import signal
import sys
import threading
import time
import traceback
from pathlib import Path
from typing import Any

from roughnav import __version__
from roughnav.pipeline.stages import UnitInput
from roughnav.pipeline.units import Unit
from roughnav.pipeline.workspace import Workspace
from roughnav.plugins import import_object
from roughnav.progress import ProgressFile, StopRequested
from roughnav.sim import render_defaults, render_settings_from


class _WorkerProcess(multiprocessing.context.SpawnProcess):
    """A spawned worker that never sees a terminal's Ctrl-C: SIGINT is blocked while it
    starts, and the child inherits the mask across ``exec``. Ctrl-C reaches the whole process
    group; the run that owns the pool handles it and ends its workers itself, while a worker
    that took it between units would die printing a traceback (and one starting up, in the
    middle of its imports)."""

    def start(self) -> None:
        """Start the process with SIGINT blocked in the thread that starts it."""
        if not hasattr(signal, "pthread_sigmask"):  # pragma: no cover - Windows
            super().start()
            return
        previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            super().start()
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, previous)

    def run(self) -> None:
        """Serve units until the pool says stop, then leave without the interpreter's
        teardown: tearing down torch, MLflow and SQLAlchemy takes a second or more, which the
        run would wait for after its last unit. Nothing is lost: every unit's files and
        MLflow rows are committed before its result is sent, and the result queue writes
        without a feeder thread."""
        super().run()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(0)


class WorkerContext(multiprocessing.context.SpawnContext):
    """The multiprocessing context of a local pool: spawned workers deaf to Ctrl-C."""

    Process = _WorkerProcess


def watch_parent(parent_pid: int, every_s: float = 1.0) -> None:
    """Pool initializer: end this worker process soon after the study run that started it.

    A local pool's worker otherwise computes its unit to the end when the run alone is killed
    (``kill PID``, or ``kill -9``; a terminal's Ctrl-C reaches the whole process group): an
    orphan holding the unit's claim for hours, which a new run then waits on. The unit in
    flight is lost as under ``kill -9``; its mid-run state (saved every ``resume_every_s``)
    stays for the next run."""

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(every_s)
        os._exit(1)

    threading.Thread(target=watch, name="roughnav-watch-parent", daemon=True).start()


def _unit(d: dict[str, Any]) -> Unit:
    return Unit(d["stage"], d["name"], d["spec"], tuple(d["inputs"]), d["key"], d.get("deps", {}))


def unit_payload(unit: Unit) -> dict[str, Any]:
    """A unit as plain data."""
    return {
        "stage": unit.stage,
        "name": unit.name,
        "spec": unit.spec,
        "inputs": list(unit.inputs),
        "key": unit.key,
        "deps": unit.deps,
    }


def worker_provenance(threads: int, seconds: float) -> dict[str, Any]:
    """What the worker adds to the invocation's provenance: its CPU, threads, wall time."""
    import platform

    from roughnav.learned.precision import probe_cpu

    cpu = probe_cpu()
    record = {
        "host": platform.node(),
        "cpu_model": cpu.model,
        "cpu_capability": cpu.capability,
        "threads": threads,
        "wall_s": round(seconds, 3),
    }
    worker = _dask_worker()
    if worker is not None:  # which of a cluster's workers ran it
        record["dask_worker"] = str(worker.name)
        record["dask_worker_address"] = worker.address
    return record


def _dask_worker() -> Any:
    """The Dask worker running this task, or None outside one."""
    try:
        from distributed import get_worker

        return get_worker()
    except (ImportError, ValueError):
        return None


def available_cores() -> int:
    """The cores this process may run on (its affinity mask: taskset, a cluster's cgroup)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # macOS has no affinity masks
        return os.cpu_count() or 1


def job_threads(job: dict[str, Any]) -> int:
    """The torch threads a job runs with: the study's ``execution.threads`` or the
    submitter's share where it set them, else (a Dask job) this worker's cores over its task
    slots (``dask worker --nthreads``), so a unit uses the cores of the host running it."""
    if job.get("threads"):
        return int(job["threads"])
    worker = _dask_worker()
    slots = max(1, int(worker.state.nthreads)) if worker is not None else 1
    return max(1, available_cores() // slots)


def execute(job: dict[str, Any]) -> dict[str, Any]:
    """Run one unit (job: unit, run, workspace, inputs, threads, device, tracking); its
    outcome. ``device``: the unit's device setting (``roughnav.learned.device``)."""
    import torch

    from roughnav.learned.device import using_device

    job = {**job, "threads": job_threads(job)}
    torch.set_num_threads(job["threads"])
    with using_device(job.get("device")):
        return _execute(job)


def _execute(job: dict[str, Any]) -> dict[str, Any]:
    workspace = Workspace(job["workspace"])
    unit = _unit(job["unit"])
    done = _reusable(workspace, unit, job)
    if done is not None:
        return {"key": unit.key, "status": "cached", "manifest": done}
    # Another process (a second study run or tuning search in this workspace) may be
    # computing this unit: wait for it, then read what it stored.
    with workspace.claim(unit.short):
        done = _reusable(workspace, unit, job)
        if done is not None:
            return {"key": unit.key, "status": "cached", "manifest": done}
        # stored from other inputs (a report built before an input was stored): built again
        workspace.remove_unit(unit, "stale")
        return _compute(job, workspace, unit)


def _reusable(workspace: Workspace, unit: Unit, job: dict[str, Any]) -> dict[str, Any] | None:
    """The unit's stored manifest if its outputs check out and it was computed from the
    inputs this job hands it."""
    return workspace.reusable(unit, list(job["inputs"]))[0]


def _compute(job: dict[str, Any], workspace: Workspace, unit: Unit) -> dict[str, Any]:
    staging = workspace.staging_dir(unit)
    workspace.write_resume_owner(unit, job["unit"])
    start = time.perf_counter()
    try:
        inputs = {
            key: UnitInput(Path(folder), manifest)
            for key, (folder, manifest) in job["inputs"].items()
        }
        progress = ProgressFile(workspace.progress_path(unit), "steps")
        run = import_object(job["run"])
        # The unit's world: renderers, caches and envs built inside use the spec's settings.
        with render_defaults(render_settings_from(unit.spec.get("render"))):
            result = run(
                unit.spec,
                inputs,
                staging,
                tracking=job.get("tracking"),
                progress=progress,
                resume=workspace.resume_path(unit),
                resume_every_s=float(job.get("resume_every_s", 600.0)),
            )
        manifest = {
            "key": unit.key,
            "stage": unit.stage,
            "name": unit.name,
            "spec": unit.spec,
            "inputs": list(unit.inputs),
            "inputs_present": sorted(job["inputs"]),
            "outputs": result.get("outputs", {}),
            "metrics": result.get("metrics", {}),
            "history": result.get("history", []),
            "runtime": result.get("runtime", {}),
            "deps": unit.deps,
            "provenance": {
                **job.get("provenance", {}),
                **worker_provenance(int(job["threads"]), time.perf_counter() - start),
            },
            "version": __version__,
            "seconds": time.perf_counter() - start,
            "finished": time.time(),
        }
        folder = workspace.commit(unit, staging, manifest)
        workspace.clear_resume(unit)
    except StopRequested as error:  # asked to stop (a pruned trial): not a failure
        shutil.rmtree(staging, ignore_errors=True)
        workspace.clear_resume(unit)  # stopped for good
        return {"key": unit.key, "status": "stopped", "error": str(error)}
    except KeyboardInterrupt:  # interrupted, not failed: a rerun takes up any state written
        shutil.rmtree(staging, ignore_errors=True)
        workspace.clear_resume(unit, keep_state=True)
        raise
    except BaseException as error:  # noqa: BLE001 - a unit's failure must not stop the study
        shutil.rmtree(staging, ignore_errors=True)
        workspace.clear_resume(unit, keep_state=True)  # a rerun takes up any state written
        text = traceback.format_exc()
        workspace.record_failure(unit, text)
        _track_failure(job, text)
        return {"key": unit.key, "status": "failed", "traceback": text, "error": repr(error)}
    outcome = {"key": unit.key, "status": "computed", "manifest": manifest}
    try:
        outcome["run_id"] = _track(job, manifest, folder)
    except Exception as error:  # noqa: BLE001 - the unit is stored; a rerun logs it
        lines = str(error).strip().splitlines()
        outcome["tracking_error"] = f"{type(error).__name__}: {lines[-1][:300] if lines else ''}"
    return outcome


def _track(job: dict[str, Any], manifest: dict[str, Any], folder: Path) -> str | None:
    tracking = job.get("tracking")
    if not tracking:
        return None
    from roughnav.tracking import log_unit

    files = sorted(p for p in folder.iterdir() if p.is_file())
    return log_unit(
        tracking["uri"],
        tracking["experiment_id"],
        tracking["parent_run_id"],
        job["unit"],
        manifest,
        files,
        {**tracking["tags"], "cached": "false"},
    )


def _track_failure(job: dict[str, Any], text: str) -> None:
    tracking = job.get("tracking")
    if not tracking:
        return
    from roughnav.tracking import log_failure

    try:
        log_failure(
            tracking["uri"],
            tracking["experiment_id"],
            tracking["parent_run_id"],
            job["unit"],
            text,
            {**tracking["tags"], "cached": "false"},
        )
    except Exception as error:  # noqa: BLE001 - tracking trouble must not hide the unit's error
        print(
            f"roughnav: could not record the failure of {job['unit']['name']} in MLflow: {error!r}",
            file=sys.stderr,
        )
