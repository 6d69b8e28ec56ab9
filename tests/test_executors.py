"""A real MLflow server and a real Dask cluster: the same results as the embedded store
and the local executor."""

import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pandas as pd
import pytest
from helpers import (
    PIPELINE,
    tiny_with,
    write_study,
)

from roughnav.pipeline import (
    Workspace,
    resolve_study,
    run_study,
)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_for_port(port: int, proc: subprocess.Popen, seconds: float) -> None:
    deadline = time.time() + seconds
    while time.time() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"process exited with {proc.returncode}")
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.3)
    raise TimeoutError(f"nothing listening on {port}")


def _bin(name: str) -> str:
    return str(Path(sys.executable).with_name(name))


def _stop(proc: subprocess.Popen | None) -> None:
    """SIGTERM a process group started by a test (SIGKILL if it lingers)."""
    if proc is None or proc.poll() is not None:
        return
    os.killpg(proc.pid, signal.SIGTERM)
    try:
        proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)


@contextmanager
def _dask_cluster(workers: dict[str, list[str]]) -> Iterator[str]:
    """A real scheduler and one single-threaded worker per name (with its extra flags); the
    scheduler's address once every worker has joined."""
    from distributed import Client

    port = _free_port()
    scheduler = subprocess.Popen(
        [_bin("dask"), "scheduler", "--host", "127.0.0.1", "--port", str(port),
         "--dashboard-address", ":0", "--no-show"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
    )  # fmt: skip
    procs = []
    try:
        _wait_for_port(port, scheduler, 60)
        address = f"tcp://127.0.0.1:{port}"
        for name, extra in workers.items():
            procs.append(subprocess.Popen(
                [_bin("dask"), "worker", address, "--nworkers", "1", "--nthreads", "1",
                 "--no-dashboard", "--name", name, *extra],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
            ))  # fmt: skip
        with Client(address, timeout=30) as client:
            client.wait_for_workers(len(workers), timeout=120)
        yield address
    finally:
        for proc in (*procs, scheduler):
            _stop(proc)


@pytest.mark.slow
def test_a_real_mlflow_server_receives_the_runs_and_reports_as_the_embedded_store(
    tmp_path, monkeypatch
):
    from mlflow.tracking import MlflowClient

    from roughnav.report.build import build_report
    from roughnav.tracking import tracking_uri

    port = _free_port()
    server = subprocess.Popen(
        [
            _bin("mlflow"), "server", "--host", "127.0.0.1", "--port", str(port),
            "--backend-store-uri", f"sqlite:///{tmp_path / 'server.db'}",
            "--artifacts-destination", str(tmp_path / "server-artifacts"), "--workers", "1",
        ],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
        # MLflow 3's server also starts a job runner with about ten huey consumer processes
        # (GenAI jobs roughnav never submits): on one core they tripled this test's time.
        env={**os.environ, "MLFLOW_SERVER_ENABLE_JOB_EXECUTION": "false"},
    )  # fmt: skip
    try:
        _wait_for_port(port, server, 90)
        uri = f"http://127.0.0.1:{port}"
        monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
        doc = tiny_with(methods=[{"name": "random"}, {"name": "scripted"}], components={})
        path = write_study(tmp_path, doc)
        summary = run_study(resolve_study(path), PIPELINE, Workspace(tmp_path / "ws"))
        assert not summary.failed
        client = MlflowClient(uri)
        experiment = client.get_experiment_by_name("tiny")
        runs = client.search_runs([experiment.experiment_id])
        nested = [r for r in runs if r.data.tags.get("mlflow.parentRunId") == summary.parent_run_id]
        assert len(nested) == 5  # 4 evaluate units and the report
        evaluate = [r for r in nested if r.data.tags["stage"] == "evaluate"]
        assert all("success/d1" in r.data.metrics for r in evaluate)
        assert all(r.data.tags["roughnav_version"] for r in nested)
        assert {a.path for a in client.list_artifacts(evaluate[0].info.run_id)} >= {
            "results.parquet"
        }
        # The same study tracked in the embedded store reports the same tables and verdicts.
        monkeypatch.delenv("MLFLOW_TRACKING_URI")
        embedded = Workspace(tmp_path / "embedded")
        assert not run_study(resolve_study(path), PIPELINE, embedded).failed
        served = build_report(uri, "tiny", tmp_path / "served", claims=["seen-random"])
        local = build_report(
            tracking_uri(embedded.root), "tiny", tmp_path / "local", claims=["seen-random"]
        )
        pd.testing.assert_frame_equal(served["table"], local["table"])
        assert served["verdicts"] == local["verdicts"]
        assert served["markdown"].read_text() == local["markdown"].read_text()
        assert served["provenance"]["table"] == local["provenance"]["table"]
    finally:
        os.killpg(server.pid, signal.SIGTERM)
        server.wait(timeout=30)


@pytest.mark.slow
def test_a_real_dask_cluster_places_units_by_resource_and_gives_the_local_results(tmp_path):
    """Two workers, one offering a GPU (faked on the CPU: the study's training units ask for
    it through execution.resources): training lands there, the rest on the other."""
    with _dask_cluster({"gpu": ["--resources", "GPU=1"], "cpu": []}) as address:
        doc = tiny_with(execution={"threads": 1, "resources": {"train": {"GPU": 1}}})
        study = resolve_study(write_study(tmp_path, doc))
        local = run_study(study, PIPELINE, Workspace(tmp_path / "local"))
        dask = run_study(study, PIPELINE, Workspace(tmp_path / "dask"), "dask", address=address)
        assert local.count("computed") == dask.count("computed") == 9
        tables = {}
        for name in ("local", "dask"):
            files = sorted((tmp_path / name / "units" / "evaluate").glob("*/results.parquet"))
            tables[name] = [pd.read_parquet(f) for f in files]
        assert len(tables["local"]) == 6
        for a, b in zip(tables["local"], tables["dask"], strict=True):
            pd.testing.assert_frame_equal(a, b)
        ran = {}
        for manifest in (tmp_path / "dask" / "units").glob("*/*/unit.json"):
            record = json.loads(manifest.read_text())
            ran.setdefault(record["stage"], set()).add(record["provenance"]["dask_worker"])
        assert ran["train"] == {"gpu"}  # both seeds' Map Planner
        assert ran["evaluate"] == ran["report"] == {"cpu"}


def test_the_slurm_example_config_asks_for_gpu_jobs_whose_workers_offer_the_gpu(tmp_path):
    import dask
    import yaml
    from dask_jobqueue import SLURMCluster

    example = Path(__file__).resolve().parents[1] / "docs" / "guide" / "jobqueue.yaml"
    settings = yaml.safe_load(example.read_text())["jobqueue"]["slurm"]
    settings["log-directory"] = str(tmp_path)
    with dask.config.set({f"jobqueue.slurm.{k}": v for k, v in settings.items()}):
        with SLURMCluster(scheduler_options={"host": "127.0.0.1", "dashboard_address": ":0"}) as c:
            script = c.job_script()
    assert "#SBATCH --gres=gpu:1" in script
    assert "--nthreads 1" in script and "--resources GPU=1" in script
    assert "source /shared/roughnav/.venv/bin/activate" in script


@pytest.mark.slow
def test_an_interrupted_run_on_a_dask_cluster_returns_without_waiting_for_its_units(tmp_path):
    """SIGTERM (a cluster's wall time) on a run whose unit trains for minutes on a Dask
    worker: the run releases its futures and exits 130 at once, the unit still in flight."""
    run = None
    with _dask_cluster({"worker": []}) as address:
        try:
            # Progress every total_steps / 20 steps: the first record comes in seconds.
            long = {"map-planner": {"config": "smoke", "changes": {"total_steps": 60_000}}}
            path = write_study(tmp_path, tiny_with(seeds=[0], components=long))
            workspace = tmp_path / "ws"
            started = time.time()
            run = subprocess.Popen(
                [_bin("roughnav"), "study", "run", str(path), "--workspace", str(workspace),
                 "--executor", "dask", "--address", address, "-q"],
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
            )  # fmt: skip
            deadline = time.time() + 240
            while time.time() < deadline and run.poll() is None:
                records = [p.read_text() for p in (workspace / "progress").glob("*.json")]
                records = [json.loads(r) for r in records if r]
                if any(r.get("done", 0) > 0 and r.get("time", 0) > started for r in records):
                    break  # the training unit is running on the worker
                time.sleep(0.2)
            else:
                run.kill()
                pytest.fail(f"the unit never ran: {run.communicate(timeout=30)}")
            run.send_signal(signal.SIGTERM)
            cut = time.time()
            _, err = run.communicate(timeout=60)
            assert run.returncode == 130, err
            assert "interrupted:" in err and "Traceback" not in err, err
            assert time.time() - cut < 30  # the training goes on for minutes: not waited for
            assert not list((workspace / "units" / "train").glob("*/unit.json"))  # still running
        finally:
            _stop(run)
