"""Optuna tuning: seeded trials, the grid, pruning, kill -9 and resume, two processes, errors."""

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import optuna
import pytest
from helpers import PIPELINE, P, study_copy, write_study
from helpers import TUNING as TINY

from roughnav.cli import main
from roughnav.pipeline import Workspace, resolve_study
from roughnav.pipeline.tuning import tune_study


def write(folder: Path, tune: dict | None = None, **study) -> Path:
    doc = study_copy(TINY, **study)
    if tune:
        doc["study"]["tune"].update(tune)
    return write_study(folder, doc)


def _trials(result):
    return [(t["number"], t["state"], t["params"], t["value"]) for t in result.trials]


@pytest.fixture(scope="session")
def warm(tmp_path_factory, worker_id):
    """A workspace whose CVAE is trained (shared by the tests that do not count its units).

    Under xdist the workers share it: the first to need it builds it under a file lock (about
    30 s on one core), the others wait for it instead of building their own.
    """
    from filelock import FileLock

    root = tmp_path_factory.getbasetemp()
    root = root if worker_id == "master" else root.parent
    folder = root / "tuning-warm"
    with FileLock(str(root / "tuning-warm.lock")):
        if not (folder / "ready").exists():
            shutil.rmtree(folder, ignore_errors=True)
            folder.mkdir()
            path = write(folder, {"n_trials": 1, "seeds_per_trial": 1})
            # The workspace's default journal stays unused here (the kill -9 test takes it).
            journal = f"journal:{folder / 'warm.journal'}"
            workspace = Workspace(folder / "ws")
            tune_study(resolve_study(path), PIPELINE, workspace, journal, track=False)
            (folder / "ready").touch()
    return folder, Workspace(folder / "ws")


@pytest.mark.slow
def test_a_seeded_tuning_run_gives_the_same_trials_and_values_twice(tmp_path, warm):
    _, workspace = warm
    study = resolve_study(write(tmp_path))
    first = tune_study(study, PIPELINE, workspace, f"journal:{tmp_path / 'a.journal'}")
    statuses = []
    again = tune_study(
        study,
        PIPELINE,
        workspace,
        f"journal:{tmp_path / 'b.journal'}",
        on_event=lambda kind, unit, *_: statuses.append((kind, unit.stage)),
    )
    assert _trials(first) == _trials(again)
    assert [t["state"] for t in first.trials] == ["COMPLETE"] * 3
    assert len({t["params"][P] for t in first.trials}) == 3  # TPE explored
    # A trial's value is its seeds' mean, and the per-seed values are kept on the trial.
    for t in first.trials:
        seeds = [float(v) for v in t["seed_values"].values()]
        assert len(seeds) == 2 and t["value"] == pytest.approx(sum(seeds) / 2)
    # Trials are cached units: the second search trained nothing.
    assert ("cached", "train") in statuses and ("computed", "train") not in statuses
    # And in a fresh workspace (everything recomputed, in other processes): the same values,
    # for its first two trials (the seeded sampler's draws do not depend on n_trials).
    shorter = resolve_study(write(tmp_path, {"n_trials": 2}))
    fresh = tune_study(shorter, PIPELINE, Workspace(tmp_path / "fresh"), track=False)
    assert _trials(fresh) == _trials(first)[:2]


@pytest.mark.slow
def test_the_grid_sampler_visits_exactly_the_listed_proportions(tmp_path, warm):
    _, workspace = warm
    grid = {
        "space": {P: {"type": "categorical", "choices": [0.0, 0.5, 1.0]}},
        "sampler": {"kind": "grid"},
        "seeds_per_trial": 1,
        "n_trials": 10,
    }
    study = resolve_study(write(tmp_path, grid))
    result = tune_study(study, PIPELINE, workspace, f"journal:{tmp_path / 'g.journal'}")
    assert sorted(t["params"][P] for t in result.trials) == [0.0, 0.5, 1.0]
    assert {t["state"] for t in result.trials} == {"COMPLETE"}
    # The study itself (its controller's default p = 0.5, seed 0) reuses trial 0.5's unit.
    from roughnav.pipeline import run_study

    summary = run_study(study, PIPELINE, workspace, targets=("train",), track=False)
    assert summary.statuses["train/controller/our-oracle/g5/seed0"] == "cached"


def test_a_navigation_objective_scores_trials_by_success_on_the_validation_mazes(tmp_path, warm):
    from roughnav.pipeline.tuning import trial_study
    from roughnav.pipeline.units import expand

    _, workspace = warm
    tune = {
        "objective": {"kind": "navigation", "distances": [1, 2], "mazes": ["5:1"]},
        "space": {P: {"type": "categorical", "choices": [0.5]}},
        "sampler": {"kind": "grid"},
        "seeds_per_trial": 1,
        "n_trials": 1,
    }
    study = resolve_study(write(tmp_path, tune))
    result = tune_study(study, PIPELINE, workspace, f"journal:{tmp_path / 'n.journal'}")
    (trial,) = result.trials
    derived = trial_study(study, trial["params"])
    (unit,) = [u for u in expand(derived, PIPELINE) if u.stage == "evaluate"]
    assert unit.spec["mazes"] == ["5:1"] and unit.spec["evaluation"]["distances"] == [1, 2]
    metrics = workspace.manifest(unit)["metrics"]
    assert trial["value"] == pytest.approx((metrics["success/d1"] + metrics["success/d2"]) / 2)


def test_a_trial_below_the_pruners_floor_is_pruned_mid_training(tmp_path, warm):
    from mlflow.tracking import MlflowClient

    from roughnav.pipeline.tuning import trial_study
    from roughnav.pipeline.units import expand
    from roughnav.tracking import tracking_uri

    _, workspace = warm
    # No one-step success reaches 101%: the first intermediate value is below the floor.
    changes = {"total_steps": 2000, "eval_every": 40}
    controller = {**TINY["study"]["components"]["controller"]}
    controller["changes"] = {**controller["changes"], **changes}
    components = {**TINY["study"]["components"], "controller": controller}
    tune = {"pruner": {"kind": "threshold", "lower": 1.01}, "n_trials": 1, "seeds_per_trial": 1}
    study = resolve_study(write(tmp_path, tune, components=components))
    start = time.perf_counter()
    result = tune_study(study, PIPELINE, workspace, f"journal:{tmp_path / 'p.journal'}")
    (trial,) = result.trials
    assert trial["state"] == "PRUNED"
    assert list(trial["intermediate"]) == [40]  # pruned at the first curve point
    assert trial["value"] == trial["intermediate"][40]  # Optuna keeps the last report
    # The training stopped: its unit never finished (2,000 steps would take far longer).
    derived = trial_study(study, trial["params"])
    (unit,) = [u for u in expand(derived, PIPELINE) if u.stage == "train"]
    assert workspace.manifest(unit) is None and workspace.failure(unit) is None
    assert time.perf_counter() - start < 120
    client = MlflowClient(tracking_uri(workspace.root))
    runs = client.search_runs(
        [client.get_experiment_by_name("tiny_tune").experiment_id], "tags.role = 'trial'"
    )
    pruned = [r for r in runs if r.data.tags.get("mlflow.parentRunId") == result.parent_run_id]
    assert len(pruned) == 1 and pruned[0].data.tags["state"] == "PRUNED"
    # Only tuning runs are tracked here: the study report says where the tuning report is.
    from roughnav.errors import RoughnavError
    from roughnav.report.build import build_report

    with pytest.raises(RoughnavError, match="tuning report"):
        build_report(tracking_uri(workspace.root), "tiny_tune", tmp_path / "r")


def _cli(path: Path, workspace: Path, *extra: str) -> list[str]:
    roughnav = str(Path(sys.executable).with_name("roughnav"))
    return [roughnav, "tune", str(path), "--workspace", str(workspace), "--quiet", *extra]


def _load(journal: Path) -> optuna.Study:
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    storage = JournalStorage(JournalFileBackend(str(journal)))
    return optuna.load_study(study_name="tiny_tune-smoke", storage=storage)


@pytest.mark.slow
def test_kill_9_mid_trial_then_rerun_keeps_finished_trials_and_retries_the_interrupted(
    tmp_path, warm
):
    folder, workspace = warm
    controller = {**TINY["study"]["components"]["controller"]}
    controller["changes"] = {**controller["changes"], "total_steps": 160, "eval_every": 40}
    components = {**TINY["study"]["components"], "controller": controller}
    grid = {
        "space": {P: {"type": "categorical", "choices": [0.1, 0.2, 0.3]}},
        "sampler": {"kind": "grid"},
        "seeds_per_trial": 1,
        "n_trials": 3,
    }
    path = write(tmp_path, grid, components=components)
    journal = workspace.root / "tuning" / "tiny_tune-smoke.journal"
    out = str(tmp_path / "report")
    log = (tmp_path / "first.log").open("w")
    proc = subprocess.Popen(
        _cli(path, workspace.root, "--out", out),
        stdout=log,
        stderr=log,
        start_new_session=True,
    )
    try:
        deadline = time.time() + 300
        while time.time() < deadline:  # one trial done, the next one training
            if journal.exists():
                try:
                    trials = _load(journal).trials
                except KeyError:  # the file is there, the study's record not yet (CI, s25)
                    time.sleep(0.2)
                    continue
                states = [t.state.name for t in trials]
                # Training: its params are suggested (a trial is RUNNING a moment before).
                training = any(t.state.name == "RUNNING" and t.params for t in trials)
                if states.count("COMPLETE") >= 1 and training:
                    break
            time.sleep(0.2)
        else:
            pytest.fail("never got to a second trial: " + (tmp_path / "first.log").read_text())
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    before = {t.number: (t.state.name, t.params, t.value) for t in _load(journal).trials}
    interrupted = [n for n, (state, _, _) in before.items() if state == "RUNNING"]
    assert len(interrupted) == 1
    done = subprocess.run(_cli(path, workspace.root, "--out", out, "--json"), capture_output=True)
    assert done.returncode == 0, done.stderr.decode()[-2000:]
    payload = json.loads(done.stdout)
    assert payload["retried"] == interrupted
    after = {t["number"]: t for t in payload["trials"]}
    for number, (state, _params, value) in before.items():
        if state == "COMPLETE":  # finished trials are kept as they were
            assert after[number]["state"] == "COMPLETE" and after[number]["value"] == value
    assert after[interrupted[0]]["state"] == "FAIL"
    retries = [t for t in payload["trials"] if t["retry_of"] == interrupted[0]]
    assert len(retries) == 1 and retries[0]["state"] == "COMPLETE"
    assert retries[0]["params"] == before[interrupted[0]][1]
    complete = [t for t in payload["trials"] if t["state"] == "COMPLETE"]
    assert sorted(t["params"][P] for t in complete) == [0.1, 0.2, 0.3]


@pytest.mark.slow
@pytest.mark.parametrize("how", ["ctrl-c", "sigterm"])
def test_an_interrupted_search_ends_its_units_in_flight_at_once(tmp_path, warm, how):
    # A trial's local workers do not take Ctrl-C themselves: the search ends them (it used to
    # wait for them, here a training that would run for many minutes).
    from functools import partial

    folder, workspace = warm
    controller = {**TINY["study"]["components"]["controller"]}
    controller["changes"] = {**controller["changes"], "total_steps": 100_000, "eval_every": 40}
    components = {**TINY["study"]["components"], "controller": controller}
    grid = {"space": {P: {"type": "categorical", "choices": [0.7]}}, "sampler": {"kind": "grid"}}
    path = write(tmp_path, {**grid, "seeds_per_trial": 1, "n_trials": 1}, components=components)
    journal = f"journal:{tmp_path / 'cut.journal'}"
    started = time.time()
    proc = subprocess.Popen(
        _cli(path, workspace.root, "--storage", journal, "--out", str(tmp_path / "r")),
        start_new_session=True,
        preexec_fn=partial(signal.signal, signal.SIGINT, signal.SIG_DFL),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.time() + 300
        progress = workspace.root / "progress"
        while time.time() < deadline and proc.poll() is None:
            records = [json.loads(f.read_text() or "{}") for f in progress.glob("*.json")]
            if any(
                r.get("what") == "steps" and r.get("done", 0) > 0 and r.get("time", 0) > started
                for r in records
            ):
                break  # this search's controller is training
            time.sleep(0.2)
        else:
            pytest.fail(f"the trial never trained: {proc.communicate(timeout=5)}")
        if how == "ctrl-c":
            os.killpg(proc.pid, signal.SIGINT)  # a terminal's Ctrl-C: the whole group
        else:
            os.kill(proc.pid, signal.SIGTERM)  # a cluster's wall time: the search alone
        _, err = proc.communicate(timeout=60)
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1].startswith("roughnav: interrupted"), err
    assert "Traceback" not in err and "SpawnProcess" not in err, err
    states = [t.state.name for t in _load(tmp_path / "cut.journal").trials]
    assert states == ["FAIL"]  # failed, so the next run retries it (recover_trials)


def _exited_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


@pytest.mark.parametrize("owner_alive", [False, True])
def test_a_trial_killed_before_its_first_heartbeat_is_retried_once_its_process_is_gone(
    tmp_path, owner_alive
):
    from roughnav.pipeline.tune_schema import Tune
    from roughnav.pipeline.tuning import WORKER, recover_trials

    storage = optuna.storages.JournalStorage(
        optuna.storages.journal.JournalFileBackend(str(tmp_path / "j.journal"))
    )
    study = optuna.create_study(study_name="s", storage=storage)
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        pid = sleeper.pid if owner_alive else _exited_pid()
        host = socket.gethostname()
        study.set_user_attr(f"{WORKER}{host}:{pid}", {"host": host, "pid": pid, "time": 0})
        study.ask()  # RUNNING, no heartbeat yet: its process died (or not) right after
        tune = Tune(space={P: {"type": "float", "low": 0.0, "high": 1.0}}, grace_s=600)
        retried = recover_trials(study, tune)
    finally:
        sleeper.kill()
        sleeper.wait()
    states = [t.state.name for t in study.get_trials()]
    if owner_alive:
        assert (retried, states) == ([], ["RUNNING"])
    else:
        assert (retried, states) == ([0], ["FAIL", "WAITING"])


@pytest.mark.slow
def test_two_tuning_processes_on_one_journal_never_share_a_trial_number(tmp_path, warm):
    _, workspace = warm
    path = write(tmp_path, {"n_trials": 4, "seeds_per_trial": 1})
    journal = tmp_path / "shared.journal"
    # Both may find no MLflow store and no experiment yet: each is created once (os.link, and
    # ensure_experiment reuses the one the other process made meanwhile).
    procs = [
        subprocess.Popen(
            _cli(path, workspace.root, "--storage", f"journal:{journal}", "--out", str(tmp_path)),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
        )
        for _ in range(2)
    ]
    for proc in procs:
        _, err = proc.communicate(timeout=600)
        assert proc.returncode == 0, err.decode()[-2000:]
    trials = _load(journal).trials
    numbers = [t.number for t in trials]
    assert len(numbers) == len(set(numbers)) == max(numbers) + 1
    assert sum(t.state.name == "COMPLETE" for t in trials) >= 4


@pytest.mark.slow
def test_tune_threads_sets_each_trial_units_threads_and_says_its_plan(
    tmp_path, warm, capsys, monkeypatch
):
    from roughnav.pipeline.plan import Line, save_calibration

    _, workspace = warm
    # A calibration of a second a unit at one thread, in a cache of its own.
    monkeypatch.setenv("ROUGHNAV_CACHE_DIR", str(tmp_path / "cache"))
    kinds = ("collect", "train-cvae", "train/controller/discrete")
    save_calibration(1, {k: Line(fixed=1.0, per=0.0) for k in kinds})
    grid = {
        "space": {P: {"type": "categorical", "choices": [0.3]}},
        "sampler": {"kind": "grid"},
        "seeds_per_trial": 1,
        "n_trials": 1,
    }
    path = write(tmp_path, grid)
    args = ["tune", str(path), "--workspace", str(workspace.root), "--out", str(tmp_path), "-q"]
    journal = ["--storage", f"journal:{tmp_path / 't.journal'}"]
    assert main([*args, *journal, "--threads", "1"]) == 0
    study = resolve_study(path)
    trial = tune_trial_units(study)
    assert [workspace.manifest(u)["provenance"]["threads"] for u in trial] == [1]
    said = [line for line in capsys.readouterr().err.splitlines() if line.startswith("plan: ")]
    # The search's one controller to train (data and CVAE cached), a trial at a time.
    plan = "plan: 1 units to compute, about 1 s of unit time, 1 s at 1 worker(s), "
    assert said == [plan + "1 trials one at a time"]
    assert main([*args, "--threads", "0"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "--threads" in err


def tune_trial_units(study):
    """The training units of a one-value search's trial."""
    from roughnav.pipeline.tuning import trial_study
    from roughnav.pipeline.units import expand

    (value,) = study.tune.space[P].values
    return [u for u in expand(trial_study(study, {P: value}), PIPELINE) if u.stage == "train"]


@pytest.mark.parametrize(
    ("tune", "expected"),
    [
        ({"space": {"controller.nope": {"type": "float", "low": 0, "high": 1}}}, "nope"),
        ({"space": {P: {"type": "float", "low": 1, "high": 0}}}, "'low' < 'high'"),
        ({"sampler": {"kind": "grid"}}, "sampler: grid needs 'choices'"),
        ({"pruner": {"kind": "threshold"}}, "needs 'lower'"),
        ({"seeds_per_trial": 0}, "seeds_per_trial"),
        ({"space": {"cvae.epochs": {"type": "int", "low": 1, "high": 3}}}, "not cvae"),
    ],
)
def test_a_bad_tune_section_exits_2_naming_the_key(tmp_path, capsys, tune, expected):
    path = write(tmp_path, tune)
    assert main(["tune", str(path), "--workspace", str(tmp_path / "ws")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "tune" in err and expected in err, err


def test_the_report_reads_the_search_that_ended_last(tmp_path):
    """Two processes searched side by side: the one that started later ended first, before
    the other's last trial; the report reads the one that ended last, which saw every trial."""
    from roughnav.report.tuning import tracked_tuning
    from roughnav.tracking import _client, ensure_experiment, tracking_uri

    uri = tracking_uri(tmp_path / "ws")
    experiment = ensure_experiment(uri, "tiny", tmp_path / "ws")
    client = _client(uri)
    for name, start, end, trials in (("first", 1_000, 9_000, 4), ("second", 2_000, 5_000, 3)):
        run = client.create_run(experiment, start_time=start, tags={"role": "tune"})
        csv = tmp_path / name / "tiny-tuning.csv"
        csv.parent.mkdir()
        csv.write_text("trial\n" + "".join(f"{n}\n" for n in range(trials)))
        client.log_artifact(run.info.run_id, str(csv), "tuning")
        client.set_terminated(run.info.run_id, end_time=end)
    found = tracked_tuning(uri, experiment, tmp_path / "read")
    assert found is not None and list(found["table"]["trial"]) == [0, 1, 2, 3]


def test_the_slice_plot_legends_the_trials_and_seeds_and_not_optunas_empty_series(
    tmp_path, monkeypatch
):
    """Optuna's slice plot carries an empty "Infeasible Trial" series (for constrained
    searches); the report's legend names the trials' means and the seeds' values only."""
    from types import SimpleNamespace

    from roughnav.pipeline.tune_schema import SearchParam
    from roughnav.report import tuning

    key = "controller.relabel_proportion"
    search = optuna.create_study(direction="maximize")
    trials = []
    for number, (p, seeds) in enumerate(((0.0, [0.8, 0.9]), (0.5, [0.95, 1.0]))):
        value = sum(seeds) / len(seeds)
        search.add_trial(
            optuna.trial.create_trial(
                params={key: p},
                distributions={key: optuna.distributions.CategoricalDistribution([0.0, 0.5])},
                value=value,
            )
        )
        trials.append(
            {
                "number": number,
                "state": "COMPLETE",
                "params": {key: p},
                "value": value,
                "seed_values": dict(enumerate(seeds)),
                "intermediate": {},
            }
        )
    space = {key: SearchParam(type="categorical", choices=[0.0, 0.5])}
    study = SimpleNamespace(name="tiny", tune=SimpleNamespace(space=space))
    legends = {}

    def keep(figure, path):
        legends[path.name] = [
            t.get_text() for ax in figure.axes if ax.get_legend() for t in ax.get_legend().texts
        ]
        return path

    monkeypatch.setattr(tuning, "save_figure", keep)
    result = SimpleNamespace(optuna_study=search, trials=trials)
    files = tuning.tuning_figures(result, study, tmp_path)
    assert files[f"slice {key}"].name == "tiny-tuning-controller-relabel_proportion.png"
    assert legends["tiny-tuning-controller-relabel_proportion.png"] == [
        "a trial's value (mean over its seeds)",
        "a seed's value",
    ]
