"""Optuna tuning of a study's component fields, each trial a set of ordinary cached units.

A study file's ``tune:`` section (``roughnav.pipeline.tune_schema.Tune``) names the search space
('component.field' of one method), the objective, the sampler, the pruner and how many seeds a
trial trains. A trial is the study with that method's training changed to the trial's values
and ``seeds_per_trial`` seeds; its units run through ``run_study`` (same keys, same cache,
same executors), so a rerun, or the study run later with the best value, reuses them.

Storage: an Optuna journal file in the workspace by default (safe for several processes), or
an RDB URL. Interrupted trials are failed and retried with Optuna's
``RetryHeartbeatStaleTrialCallback`` (formerly ``RetryFailedTrialCallback``): an RDB storage's
own heartbeat does it; for a journal, each running trial keeps a heartbeat in its user
attributes (host, pid, time), and a trial whose process on this host is gone, or that has been
silent for ``grace_s``, is failed and retried when tuning (re)starts. A trial killed between
its creation and its first heartbeat has no owner of its own; every tuning process therefore
registers itself in the study's user attributes (``worker:HOST:PID``) before its first trial,
and such a trial is failed at once when every registered process ran on this host and is
gone (else after ``grace_s``).

Pruning: the training loop's periodic one-step success reaches the tuner through the unit's
progress record (``roughnav.progress``); at each evaluation step that every seed of the trial
has reached, the objective reports the seeds' mean with ``trial.report`` and asks the pruner.
A pruned trial's running units are stopped through their stop files.

MLflow: a parent run per tuning invocation (``role=tune``), a nested run per trial
(``role=trial``: params, per-seed values, value, intermediate values, state), and the
trial's units nested under it.
"""

from __future__ import annotations

import logging
import os
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from roughnav.errors import RoughnavError
from roughnav.pipeline.graph import Pipeline
from roughnav.pipeline.runner import make_executor, run_study, shutdown
from roughnav.pipeline.schema import Study
from roughnav.pipeline.tune_schema import SearchParam, Tune
from roughnav.pipeline.units import Unit
from roughnav.pipeline.workspace import Workspace
from roughnav.progress import stop_path

ONE_STEP = "eval/one_step_success"
HEARTBEAT = "heartbeat"
WORKER = "worker:"
SEED_VALUES = "seed_values"


def journal_path(workspace: Workspace, study: Study) -> Path:
    """The default journal: WORKSPACE/tuning/NAME-PROFILE.journal."""
    return workspace.root / "tuning" / f"{study.name}-{study.profile}.journal"


def open_storage(url: str | None, workspace: Workspace, study: Study, tune: Tune) -> Any:
    """The Optuna storage: a journal file (default or ``journal:PATH``) or an RDB URL."""
    import optuna
    from optuna.storages import JournalStorage, RDBStorage
    from optuna.storages.journal import JournalFileBackend

    if url is None or url.startswith("journal:"):
        path = journal_path(workspace, study) if url is None else Path(url.removeprefix("journal:"))
        path.parent.mkdir(parents=True, exist_ok=True)
        return JournalStorage(JournalFileBackend(str(path)))
    import warnings

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            return RDBStorage(
                url,
                heartbeat_interval=max(1, int(tune.heartbeat_s)),
                grace_period=max(1, int(tune.grace_s)),
                heartbeat_stale_trial_callback=retry_callback(tune),
            )
    except (optuna.exceptions.StorageInternalError, ValueError, ImportError) as error:
        raise RoughnavError(f"--storage {url!r}: cannot open it: {error}") from None
    except Exception as error:  # sqlalchemy's ArgumentError etc.: a malformed URL
        raise RoughnavError(f"--storage {url!r}: not a storage URL ({error})") from None


def make_sampler(tune: Tune) -> Any:
    """Seeded TPE, a grid over the listed choices, or seeded random search."""
    import optuna

    if tune.sampler.kind == "grid":
        return optuna.samplers.GridSampler(
            {k: p.values for k, p in tune.space.items()}, seed=tune.sampler.seed
        )
    if tune.sampler.kind == "random":
        return optuna.samplers.RandomSampler(seed=tune.sampler.seed)
    return optuna.samplers.TPESampler(seed=tune.sampler.seed)


def make_pruner(tune: Tune) -> Any:
    """The median pruner (default), a threshold pruner, or none."""
    import optuna

    p = tune.pruner
    if p.kind == "none":
        return optuna.pruners.NopPruner()
    if p.kind == "threshold":
        lower = p.lower if tune.direction == "maximize" else None
        upper = p.lower if tune.direction == "minimize" else None
        return optuna.pruners.ThresholdPruner(
            lower=lower, upper=upper, n_warmup_steps=p.n_warmup_steps
        )
    return optuna.pruners.MedianPruner(
        n_startup_trials=p.n_startup_trials, n_warmup_steps=p.n_warmup_steps
    )


def suggest(trial: Any, key: str, param: SearchParam) -> Any:
    """The trial's value for one parameter."""
    if param.type == "categorical":
        return trial.suggest_categorical(key, param.values)
    if param.type == "int":
        step = int(param.step or 1)
        return trial.suggest_int(key, int(param.low), int(param.high), step=step, log=param.log)
    return trial.suggest_float(key, param.low, param.high, step=param.step, log=param.log)


def trial_targets(tune: Tune) -> tuple[str, ...]:
    """The stages a trial runs: training for the one-step objective, else evaluation."""
    return ("train",) if tune.objective.kind == "one_step_success" else ("evaluate",)


def planned_params(tune: Tune) -> list[dict[str, Any]]:
    """The values of the trials a search would run, for its cost before it starts: a grid's
    points (up to ``n_trials``); for TPE or random search, where the sampler goes is unknown
    before it runs, so ``n_trials`` points spread evenly over the space stand in for its
    draws (a range at its n quantile midpoints, categorical choices in turn)."""
    import itertools

    if tune.sampler.kind == "grid":
        keys = list(tune.space)
        grid = itertools.product(*(tune.space[k].values for k in keys))
        return [dict(zip(keys, point, strict=True)) for point in grid][: tune.n_trials]
    n = tune.n_trials
    return [{k: _spread(p, i, n) for k, p in tune.space.items()} for i in range(n)]


def _spread(param: SearchParam, i: int, n: int) -> Any:
    """The i-th of n values spread over a parameter's range (or its choices in turn)."""
    if param.type == "categorical":
        return param.values[i % len(param.values)]
    low, high = float(param.low or 0.0), float(param.high or 0.0)
    q = (i + 0.5) / n
    value = low * (high / low) ** q if param.log else low + q * (high - low)
    return int(round(value)) if param.type == "int" else value


def trial_study(study: Study, params: dict[str, Any]) -> Study:
    """The study a trial runs: the tuned method alone, its training changed by ``params``,
    seeds 0..seeds_per_trial-1 and, for a navigation objective, its mazes and distances."""
    tune = study.tune
    assert tune is not None
    method = study.tuned_method()
    train = {c: dict(v) for c, v in method.train.items()}
    for key, value in params.items():
        component, _, name = key.partition(".")
        train.setdefault(component, {})[name] = value
    changes: dict[str, Any] = {
        "methods": [method.model_copy(update={"train": train})],
        "seeds": list(range(tune.seeds_per_trial)),
        "tune": None,
    }
    if tune.objective.kind == "navigation":
        changes["evaluation"] = study.evaluation.model_copy(
            update={"distances": tune.objective.distances}
        )
        if tune.objective.mazes:
            changes["groups"] = [
                g.model_copy(update={"evaluate": tune.objective.mazes}) for g in study.groups
            ]
        changes["noise"] = study.noise[:1]
    return study.model_copy(update=changes)


def retry_callback(tune: Tune) -> Any:
    """Optuna's retry of a failed trial (``RetryHeartbeatStaleTrialCallback``, the successor
    of ``RetryFailedTrialCallback``): the same params again, as a waiting trial."""
    import warnings

    from optuna.storages import RetryHeartbeatStaleTrialCallback

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "experimental" since 2.8
        return RetryHeartbeatStaleTrialCallback(max_retry=tune.max_retry)


# -- heartbeats for journal storage ---------------------------------------------------------------
def _exited(beat: dict[str, Any]) -> bool:
    """Whether the beat's process ran on this host and is gone."""
    if beat.get("host") != socket.gethostname():
        return False
    try:
        os.kill(int(beat["pid"]), 0)
    except ProcessLookupError:
        return True
    except (PermissionError, ValueError, KeyError):
        pass
    return False


def _alive(beat: dict[str, Any], grace_s: float) -> bool:
    return not _exited(beat) and time.time() - float(beat.get("time", 0)) <= grace_s


def register_worker(optuna_study: Any) -> None:
    """Record this process as one that runs the study's trials (journal storage)."""
    beat = {"host": socket.gethostname(), "pid": os.getpid(), "time": time.time()}
    optuna_study.set_user_attr(f"{WORKER}{beat['host']}:{beat['pid']}", beat)


def _workers_gone(optuna_study: Any) -> bool:
    """Whether every other registered tuning process ran on this host and has exited."""
    host = socket.gethostname()
    me = f"{WORKER}{host}:{os.getpid()}"
    workers = [v for k, v in optuna_study.user_attrs.items() if k.startswith(WORKER) and k != me]
    return bool(workers) and all(_exited(w) for w in workers)


def recover_trials(optuna_study: Any, tune: Tune) -> list[int]:
    """Fail the running trials whose heartbeat is stale, and queue a retry of every failed
    trial not retried yet (up to ``max_retry`` times); the numbers of the trials retried.

    An RDB storage fails stale trials itself (Optuna's heartbeat); a journal's are found by
    their heartbeat user attribute. A trial that failed with an error (a unit's failure stops
    the tuning) is retried too, so that a grid revisits its point once the cause is fixed.
    """
    from optuna.storages import RDBStorage
    from optuna.trial import TrialState

    storage = optuna_study._storage
    if not isinstance(storage, RDBStorage):
        for trial in optuna_study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
            beat = trial.user_attrs.get(HEARTBEAT)
            if beat is not None and _alive(beat, tune.grace_s):
                continue
            started = trial.datetime_start.timestamp() if trial.datetime_start else 0.0
            young = time.time() - started <= tune.grace_s
            if beat is None and young and not _workers_gone(optuna_study):
                continue  # just started, not beating yet, its process maybe alive
            storage.set_trial_state_values(trial._trial_id, TrialState.FAIL)
    trials = optuna_study.get_trials(deepcopy=False)
    retried = {n for t in trials for n in t.system_attrs.get("retry_history", [])}
    retry = retry_callback(tune)
    numbers = []
    for trial in trials:
        if trial.state == TrialState.FAIL and trial.number not in retried:
            before = len(optuna_study.get_trials(deepcopy=False))
            retry(optuna_study, storage.get_trial(trial._trial_id))
            if len(optuna_study.get_trials(deepcopy=False)) > before:
                numbers.append(trial.number)
    return numbers


# -- one trial --------------------------------------------------------------------------------
@dataclass
class TrialWatch:
    """Hears a trial's units: their curves, intermediate reports, pruning, heartbeats."""

    trial: Any
    workspace: Workspace
    tune: Tune
    seeds: int
    on_event: Callable[..., None] | None = None
    curves: dict[str, dict[int, float]] = field(default_factory=dict)
    reported: dict[int, float] = field(default_factory=dict)
    running: dict[str, Unit] = field(default_factory=dict)
    pruned: bool = False
    last_beat: float = 0.0

    def beat(self, force: bool = False) -> None:
        """Refresh this trial's heartbeat (journal storage)."""
        now = time.time()
        if force or now - self.last_beat >= self.tune.heartbeat_s:
            self.last_beat = now
            beat = {"host": socket.gethostname(), "pid": os.getpid(), "time": now}
            self.trial.set_user_attr(HEARTBEAT, beat)

    def __call__(
        self, kind: str, unit: Unit, finished: int, total: int, detail: dict[str, Any]
    ) -> None:
        """The runner's event callback."""
        if self.on_event is not None:
            self.on_event(kind, unit, finished, total, detail)
        self.beat()
        if unit.stage != "train":
            return
        if kind == "started":
            self.running[unit.key] = unit
        elif kind in ("computed", "cached", "failed", "stopped", "skipped", "blocked"):
            self.running.pop(unit.key, None)
        rows: list[dict[str, Any]] = []
        if kind == "progress":
            rows = detail.get("curve") or []
        elif kind in ("computed", "cached"):
            manifest = self.workspace.manifest(unit) or {}
            rows = manifest.get("history", [])
        curve = self.curves.setdefault(unit.key, {})
        for row in rows:
            if ONE_STEP in row and "step" in row:
                curve[int(row["step"])] = float(row[ONE_STEP])
        self._report()

    def _report(self) -> None:
        if self.pruned or len(self.curves) < self.seeds:
            return
        shared = set.intersection(*(set(c) for c in self.curves.values()))
        for step in sorted(shared - set(self.reported)):
            value = float(np.mean([c[step] for c in self.curves.values()]))
            self.trial.report(value, step)
            self.reported[step] = value
            if self.trial.should_prune():
                self.prune()
                return

    def prune(self) -> None:
        """Stop the trial's running units and start no more."""
        self.pruned = True
        for unit in self.running.values():
            path = stop_path(self.workspace.progress_path(unit))
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text("pruned\n")


def seed_values(tune: Tune, workspace: Workspace, units: list[Unit]) -> dict[int, float]:
    """Each seed's objective value, from its finished units' manifests."""
    values: dict[int, list[float]] = {}
    for unit in units:
        manifest = workspace.manifest(unit)
        if manifest is None:
            continue
        seed = int(unit.spec["changes"]["seed"] if unit.stage == "train" else unit.spec["seed"])
        metrics = manifest.get("metrics", {})
        if tune.objective.kind == "one_step_success" and unit.stage == "train":
            if ONE_STEP not in metrics:
                raise RoughnavError(
                    f"{unit.name}: no {ONE_STEP} (the one-step objective needs the CVAE)"
                )
            values.setdefault(seed, []).append(float(metrics[ONE_STEP]))
        elif tune.objective.kind == "navigation" and unit.stage == "evaluate":
            wanted = [f"success/d{d}" for d in tune.objective.distances]
            rates = [metrics[k] for k in wanted if k in metrics]
            if rates:
                values.setdefault(seed, []).append(float(np.mean(rates)))
    return {s: float(np.mean(v)) for s, v in sorted(values.items())}


@dataclass
class TuneResult:
    """What a tuning invocation left in its storage."""

    study_name: str
    storage: str
    trials: list[dict[str, Any]]
    best: dict[str, Any] | None
    parent_run_id: str | None
    retried: list[int]
    optuna_study: Any = None
    tracking_uri: str | None = None


def trial_rows(optuna_study: Any) -> list[dict[str, Any]]:
    """Every trial as plain data: number, state, params, value, per-seed values, retry of."""
    rows = []
    for t in optuna_study.get_trials(deepcopy=False):
        rows.append(
            {
                "number": t.number,
                "state": t.state.name,
                "params": dict(t.params),
                "value": t.value,
                "seed_values": t.user_attrs.get(SEED_VALUES),
                "intermediate": {int(k): v for k, v in t.intermediate_values.items()},
                "retry_of": t.system_attrs.get("failed_trial"),
            }
        )
    return rows


class _OneLineFormatter(logging.Formatter):
    """Optuna's log records as one line each: the message without its traceback."""

    def format(self, record: logging.LogRecord) -> str:
        """'[W 2026-01-01 12:00:00,000] message'."""
        return f"[{record.levelname[:1]} {self.formatTime(record)}] {record.getMessage()}"


def one_line_optuna_logs() -> None:
    """Optuna's warnings on stderr without tracebacks: a failed trial's warning names its
    error, roughnav prints the trial's outcome, and a failed unit's traceback is kept in the
    workspace's failure record; an interrupted search otherwise printed Optuna's traceback of
    the interrupt."""
    import optuna

    logger = logging.getLogger("optuna")
    if any(isinstance(h.formatter, _OneLineFormatter) for h in logger.handlers):
        return
    optuna.logging.disable_default_handler()
    handler = logging.StreamHandler()
    handler.setFormatter(_OneLineFormatter())
    logger.addHandler(handler)


def tune_study(
    study: Study,
    pipeline: Pipeline,
    workspace: Workspace,
    storage: str | None = None,
    executor: str = "local",
    workers: int = 1,
    address: str | None = None,
    n_trials: int | None = None,
    on_event: Callable[..., None] | None = None,
    on_trial: Callable[[dict[str, Any]], None] | None = None,
    track: bool = True,
) -> TuneResult:
    """Run the study's ``tune:`` search until ``n_trials`` trials have completed or been
    pruned (counting earlier invocations' trials in the same storage)."""
    import optuna
    from optuna.storages import RDBStorage
    from optuna.trial import TrialState

    tune = study.tune
    if tune is None:
        raise RoughnavError(f"study {study.name!r} has no 'tune:' section")
    target = n_trials or tune.n_trials
    workspace.root.mkdir(parents=True, exist_ok=True)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    one_line_optuna_logs()
    backend = open_storage(storage, workspace, study, tune)
    name = f"{study.name}-{study.profile}"
    optuna_study = optuna.create_study(
        study_name=name,
        storage=backend,
        sampler=make_sampler(tune),
        pruner=make_pruner(tune),
        direction=tune.direction,
        load_if_exists=True,
    )
    stale = recover_trials(optuna_study, tune)
    if not isinstance(backend, RDBStorage):
        register_worker(optuna_study)
    tracking = _start_tune_run(study, workspace, storage) if track else None
    ended = (TrialState.COMPLETE, TrialState.PRUNED)

    def objective(trial: Any) -> float:
        params = {k: suggest(trial, k, p) for k, p in tune.space.items()}
        derived = trial_study(study, params)
        watch = TrialWatch(trial, workspace, tune, tune.seeds_per_trial, on_event)
        watch.beat(force=True)
        child = _start_trial_run(tracking, trial, params) if tracking else None
        targets = trial_targets(tune)
        state, value, values = "FAIL", None, {}
        try:
            summary = run_study(
                derived,
                pipeline,
                workspace,
                executor,
                workers,
                address,
                on_event=watch,
                targets=targets,
                stop=lambda: watch.pruned,
                tracking=child,
                track=track,
                record=False,
                pool=pool,
            )
            if watch.pruned:
                state = "PRUNED"
                raise optuna.TrialPruned(f"pruned at step {max(watch.reported)}")
            if summary.failed:
                first = summary.failed[0]
                error = summary.errors[first]
                raise RoughnavError(f"trial {trial.number}: {first} failed: {error}")
            from roughnav.pipeline.units import expand

            units = [u for u in expand(derived, pipeline) if u.stage in targets]
            values = seed_values(tune, workspace, units)
            if len(values) < tune.seeds_per_trial:
                raise RoughnavError(f"trial {trial.number}: only {len(values)} seeds finished")
            trial.set_user_attr(SEED_VALUES, {str(s): v for s, v in values.items()})
            value = float(np.mean(list(values.values())))
            state = "COMPLETE"
            return value
        finally:
            if child is not None:
                _end_trial_run(child, state, value, values, watch)
            if on_trial is not None:
                on_trial({"number": trial.number, "state": state, "params": params, "value": value})

    pool = make_executor(executor, workers, address)  # one for every trial: workers stay warm
    ended_early = True  # interrupted (or failed): a local pool's units in flight end at once
    try:
        while len(optuna_study.get_trials(deepcopy=False, states=ended)) < target:
            if tune.sampler.kind == "grid" and _grid_done(optuna_study, tune):
                break
            optuna_study.optimize(objective, n_trials=1, catch=())
        ended_early = False
    finally:
        shutdown(*pool[:2], now=ended_early)
        if tracking:
            from roughnav.tracking import end_run

            _log_tune_summary(tracking, optuna_study)
            end_run(tracking["uri"], tracking["parent_run_id"])
    rows = trial_rows(optuna_study)
    complete = [r for r in rows if r["state"] == "COMPLETE"]
    best = None
    if complete:
        b = optuna_study.best_trial
        best = {"number": b.number, "params": dict(b.params), "value": b.value}
    return TuneResult(
        name,
        storage or str(journal_path(workspace, study)),
        rows,
        best,
        tracking and tracking["parent_run_id"],
        stale,
        optuna_study,
        tracking and tracking["uri"],
    )


def _grid_done(optuna_study: Any, tune: Tune) -> bool:
    """Every grid point has a completed or pruned trial."""
    from optuna.trial import TrialState

    seen = {
        tuple(sorted(t.params.items()))
        for t in optuna_study.get_trials(
            deepcopy=False, states=(TrialState.COMPLETE, TrialState.PRUNED)
        )
    }
    grid = 1
    for p in tune.space.values():
        grid *= len(p.values)
    return len(seen) >= grid


# -- MLflow -------------------------------------------------------------------------------------
def _start_tune_run(study: Study, workspace: Workspace, storage: str | None) -> dict[str, Any]:
    from roughnav.tracking import _client, base_tags, ensure_experiment, flatten, tracking_uri

    uri = tracking_uri(workspace.root)
    experiment_id = ensure_experiment(uri, study.name, workspace.root)
    client = _client(uri)
    tags = {**base_tags(study.name, study.profile), "role": "tune"}
    run = client.create_run(experiment_id, tags=tags, run_name=f"{study.name}-tune")
    from mlflow.entities import Param

    params = flatten({"tune": study.tune.model_dump(mode="json") if study.tune else {}})
    params["storage"] = storage or "journal (workspace)"
    items = [Param(k, v) for k, v in sorted(params.items())]
    for i in range(0, len(items), 100):
        client.log_batch(run.info.run_id, params=items[i : i + 100])
    return {
        "uri": uri,
        "experiment_id": experiment_id,
        "parent_run_id": run.info.run_id,
        "tags": base_tags(study.name, study.profile),
    }


def _start_trial_run(tracking: dict[str, Any], trial: Any, params: dict[str, Any]) -> dict:
    from mlflow.entities import Param

    from roughnav.tracking import _client

    client = _client(tracking["uri"])
    tags = {
        **tracking["tags"],
        "role": "trial",
        "trial": str(trial.number),
        "mlflow.parentRunId": tracking["parent_run_id"],
    }
    run = client.create_run(tracking["experiment_id"], tags=tags, run_name=f"trial-{trial.number}")
    items = [Param(k, str(v)) for k, v in sorted(params.items())]
    client.log_batch(run.info.run_id, params=[*items, Param("trial", str(trial.number))])
    return {**tracking, "parent_run_id": run.info.run_id}


def _end_trial_run(
    child: dict[str, Any],
    state: str,
    value: float | None,
    values: dict[int, float],
    watch: TrialWatch,
) -> None:
    from mlflow.entities import Metric

    from roughnav.tracking import _client

    client = _client(child["uri"])
    run_id = child["parent_run_id"]
    now = int(time.time() * 1000)
    metrics = [Metric(f"seed/{s}/value", v, now, 0) for s, v in values.items()]
    if value is not None:
        metrics.append(Metric("value", value, now, 0))
    metrics += [Metric("intermediate", v, now, int(step)) for step, v in watch.reported.items()]
    if metrics:
        client.log_batch(run_id, metrics=metrics)
    client.set_tag(run_id, "state", state)
    client.set_terminated(run_id, "FINISHED" if state in ("COMPLETE", "PRUNED") else "FAILED")


def _log_tune_summary(tracking: dict[str, Any], optuna_study: Any) -> None:
    from roughnav.tracking import _client

    client = _client(tracking["uri"])
    try:
        best = optuna_study.best_trial
    except ValueError:  # no completed trial yet
        return
    client.log_metric(tracking["parent_run_id"], "best_value", best.value)
    for key, value in best.params.items():
        client.set_tag(tracking["parent_run_id"], f"best.{key}", str(value))
