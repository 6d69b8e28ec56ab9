"""Faults injected into a study's workspace, tracking and process, and the behaviour each gets:
nothing wrong is served, nothing interrupted reads as finished, every fault is one line."""

import json
import os
import re
import shutil
import signal
import stat
import subprocess
import sys
import textwrap
import time
from functools import partial
from pathlib import Path

import pandas as pd
import pytest
import yaml
from helpers import PIPELINE, ROOT, UNTRAINED, study_copy, write_study

from roughnav.cli import main
from roughnav.pipeline import Workspace, expand, resolve_study, run_study
from roughnav.storage import atomic_write_text

#: A plug-in method that fails while its flag file exists: a transient fault.
FLAKY = textwrap.dedent(
    """
    from dataclasses import dataclass
    from pathlib import Path

    from roughnav.evaluation.methods import RandomMethod
    from roughnav.plugins import method_plugin


    @method_plugin
    @dataclass(frozen=True)
    class Flaky(RandomMethod):
        name: str = "flaky"
        flag: str = ""

        def setup(self, maze, roughmap, panoramas, train_seed):
            if Path(self.flag).exists():
                raise RuntimeError("transient fault")
            return super().setup(maze, roughmap, panoramas, train_seed)
    """
)


def study_doc(**changes) -> dict:
    return study_copy(UNTRAINED, **changes)


def write(folder: Path, doc: dict) -> Path:
    return write_study(folder, doc, "faults.yaml")


def cli(*args: str, env: dict | None = None, timeout: float = 240) -> subprocess.CompletedProcess:
    """The roughnav command in a fresh process."""
    return subprocess.run(
        [sys.executable, "-m", "roughnav.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env={**os.environ, **(env or {})},
    )


def unit_folders(workspace: Path, stage: str) -> list[Path]:
    return sorted(p for p in (workspace / "units" / stage).glob("*") if p.name[0] != ".")


def report_text(folder: Path) -> str:
    return (folder / "faults-success.md").read_text()


@pytest.fixture(scope="module")
def pristine(tmp_path_factory) -> Path:
    """A finished run of the untrained study and its report, made once a module and worker,
    in fresh processes (so this process's MLflow holds nothing of its runs)."""
    folder = tmp_path_factory.mktemp("pristine")
    path = write(folder, UNTRAINED)
    workspace = folder / "ws"
    run = cli("study", "run", str(path), "--workspace", str(workspace), "-q")
    assert run.returncode == 0, run.stderr
    report = cli("report", str(path), "--workspace", str(workspace), "--out", str(folder / "r"))
    assert report.returncode == 0, report.stderr
    return folder


@pytest.fixture()
def ran(pristine, tmp_path):
    """A copy of a finished run of the untrained study: (study file, workspace, its report's
    Markdown). A copied workspace points its store at its own artifacts (tested below)."""
    from mlflow.tracking._tracking_service import utils

    for name in ("faults.yaml", "ws", "r"):
        source = pristine / name
        (shutil.copytree if source.is_dir() else shutil.copy2)(source, tmp_path / name)
    # Every copy has the same run ids: MLflow's per-process cache of a run's artifact place
    # would send one copy's reads and writes to another's.
    utils._artifact_repos_cache.clear()
    return tmp_path / "faults.yaml", tmp_path / "ws", report_text(tmp_path / "r")


# -- 1. a report built while an input had failed ------------------------------------------------
def test_a_report_is_rebuilt_once_its_failed_input_is_rerun_and_stored(tmp_path, monkeypatch):
    (tmp_path / "flaky_method.py").write_text(FLAKY)
    monkeypatch.syspath_prepend(str(tmp_path))
    flag = tmp_path / "fail-now"
    flag.touch()
    doc = study_doc(
        methods=[
            {"name": "random"},
            {"name": "flaky", "entry": "flaky_method:Flaky", "options": {"flag": str(flag)}},
        ],
        seeds=[0],
    )
    path = write(tmp_path, doc)
    workspace = tmp_path / "ws"
    assert main(["study", "run", str(path), "--workspace", str(workspace), "-q"]) == 1
    stored = unit_folders(workspace, "report")[0] / "faults-success.md"
    assert "Missing units" in stored.read_text() and "| flaky |" not in stored.read_text()
    flag.unlink()  # the fault passes; the rerun computes the flaky unit
    assert main(["study", "run", str(path), "--workspace", str(workspace), "-q"]) == 0
    rebuilt = (unit_folders(workspace, "report")[0] / "faults-success.md").read_text()
    assert "Missing units" not in rebuilt and "| flaky |" in rebuilt
    out = tmp_path / "r"
    assert main(["report", str(path), "--workspace", str(workspace), "--out", str(out)]) == 0
    assert report_text(out) == rebuilt


# -- 2. outputs changed after they were stored ---------------------------------------------------
@pytest.mark.parametrize("damage", ["truncate", "delete", "same-size"])
def test_a_damaged_output_is_recomputed_with_one_line_never_reused(ran, tmp_path, capsys, damage):
    path, workspace, before = ran
    target = unit_folders(workspace, "evaluate")[0] / "results.parquet"
    if damage == "truncate":
        os.truncate(target, 100)
    elif damage == "delete":
        target.unlink()
    else:  # one byte flipped: the size holds, the digest does not
        data = bytearray(target.read_bytes())
        data[len(data) // 2] ^= 0xFF
        target.write_bytes(bytes(data))
    capsys.readouterr()
    assert main(["study", "run", str(path), "--workspace", str(workspace), "-q"]) == 0
    err = capsys.readouterr().err
    assert "results.parquet" in err and "moved aside" in err and "recomputing" in err
    pd.read_parquet(target)  # whole again
    out = tmp_path / "again"
    assert main(["report", str(path), "--workspace", str(workspace), "--out", str(out)]) == 0
    assert report_text(out) == before


def test_study_verify_digests_every_output_and_repair_sets_the_broken_aside(ran, capsys):
    path, workspace, _ = ran
    assert main(["study", "verify", "--workspace", str(workspace)]) == 0
    assert "5 units verified" in capsys.readouterr().out
    target = unit_folders(workspace, "evaluate")[1] / "results.parquet"
    data = bytearray(target.read_bytes())
    data[10] ^= 0xFF
    target.write_bytes(bytes(data))
    assert main(["study", "verify", "--workspace", str(workspace)]) == 1
    out = capsys.readouterr().out
    assert f"{target.parent.name}" in out and "does not match its recorded sha256" in out
    assert main(["study", "verify", "--workspace", str(workspace), "--repair"]) == 1
    assert not target.parent.exists() and Workspace(workspace).broken()
    assert main(["study", "verify", "--workspace", str(workspace)]) == 0


# -- 3 and 6. interrupted, killed and crashed invocations ----------------------------------------
def _wait_for(workspace: Path, n: int, proc: subprocess.Popen, deadline_s: float = 180) -> None:
    deadline = time.time() + deadline_s
    while time.time() < deadline and proc.poll() is None:
        if len(unit_folders(workspace, "evaluate")) >= n:
            return
        time.sleep(0.1)
    raise AssertionError("the study did not store units in time")


@pytest.mark.slow
@pytest.mark.parametrize("how", ["ctrl-c", "sigterm", "kill-9"])
def test_an_interrupted_run_never_reads_as_finished_and_a_rerun_matches_an_uninterrupted_one(
    ran, tmp_path, capsys, how
):
    _, _, uninterrupted = ran
    doc = study_doc(seeds=[0, 1, 2, 3, 4, 5])
    path = write(tmp_path, doc)
    workspace = tmp_path / "cut"
    cmd = [sys.executable, "-m", "roughnav.cli", "study", "run", str(path)]
    proc = subprocess.Popen(
        [*cmd, "--workspace", str(workspace), "-q"],
        start_new_session=True,
        # As in a terminal: a suite started in the background (`cmd &`, nohup) ignores SIGINT,
        # and its children would inherit that.
        preexec_fn=partial(signal.signal, signal.SIGINT, signal.SIG_DFL),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    _wait_for(workspace, 2, proc)
    sig = {"ctrl-c": signal.SIGINT, "sigterm": signal.SIGTERM, "kill-9": signal.SIGKILL}[how]
    # Ctrl-C reaches a terminal's whole process group; kill and a cluster's SIGTERM the run.
    if how == "ctrl-c":
        os.killpg(proc.pid, sig)
    else:
        os.kill(proc.pid, sig)
    _, err = proc.communicate(timeout=60)
    if how == "kill-9":
        os.killpg(proc.pid, signal.SIGKILL) if _alive(proc.pid) else None
    else:
        assert proc.returncode == 130, err
        assert "interrupted:" in err and "units stored, rerun to resume" in err
        # No traceback: a line per unit that finished before the signal, then the one-line
        # interruption (how many units finish first depends on the machine's load).
        lines = err.strip().splitlines()
        assert lines[-1].startswith("roughnav: interrupted:"), err
        assert all(re.match(r"\[\d+/\d+\] computed ", line) for line in lines[:-1]), err
        assert not list((workspace / "failures").glob("*.json"))  # interrupted is not failed
    capsys.readouterr()
    report = main(
        ["report", str(path), "--workspace", str(workspace), "--out", str(tmp_path / "r")]
    )
    assert report == 1  # nothing ended whole: named, non-zero
    assert "report incomplete" in capsys.readouterr().err
    text = report_text(tmp_path / "r")
    expected = "never finished" if how == "kill-9" else "never started"
    assert "Missing units" in text and expected in text
    from roughnav.tracking import _client, tracking_uri

    client = _client(tracking_uri(workspace))
    experiment = client.get_experiment_by_name("faults").experiment_id
    (cut,) = client.search_runs([experiment], "tags.role = 'study'")
    assert cut.info.status == ("RUNNING" if how == "kill-9" else "KILLED")
    # The rerun resumes; its report equals that of a run never interrupted (seeds 0-1 there).
    assert main(["study", "run", str(path), "--workspace", str(workspace), "-q"]) == 0
    out = tmp_path / "whole"
    assert main(["report", str(path), "--workspace", str(workspace), "--out", str(out)]) == 0
    narrowed = write(tmp_path, UNTRAINED)
    assert main(["study", "run", str(narrowed), "--workspace", str(workspace), "-q"]) == 0
    assert main(["report", str(narrowed), "--workspace", str(workspace), "--out", str(out)]) == 0
    assert report_text(out) == uninterrupted


def _alive(pid: int) -> bool:
    try:
        os.killpg(pid, 0)
    except OSError:
        return False
    return True


def test_a_crashed_empty_invocation_never_shadows_a_whole_one(ran, tmp_path):
    from roughnav.tracking import _client, end_invocation, start_parent, tracking_uri

    path, workspace, before = ran
    uri = tracking_uri(workspace)
    experiment = _client(uri).get_experiment_by_name("faults").experiment_id
    crashed = start_parent(uri, experiment, "faults", "smoke", {}, [])
    end_invocation(uri, crashed, "crashed", {})
    assert _client(uri).get_run(crashed).info.status == "FAILED"
    out = tmp_path / "after"
    assert main(["report", str(path), "--workspace", str(workspace), "--out", str(out)]) == 0
    assert report_text(out) == before


def test_a_crash_inside_the_run_ends_the_invocation_failed(ran, monkeypatch):
    import roughnav.pipeline.runner as runner
    from roughnav.tracking import _client, latest_parent_run, tracking_uri

    path, workspace, _ = ran

    def broken(*args, **kwargs):
        raise RuntimeError("the harness broke")

    monkeypatch.setattr(runner, "_depths", broken)
    with pytest.raises(RuntimeError):  # the report forced: not a rerun of a tracked invocation
        run_study(resolve_study(path), PIPELINE, Workspace(workspace), force=("report",))
    uri = tracking_uri(workspace)
    experiment = _client(uri).get_experiment_by_name("faults").experiment_id
    newest = _client(uri).search_runs(
        [experiment], "tags.role = 'study'", order_by=["attributes.start_time DESC"]
    )[0]
    assert newest.info.status == "FAILED" and newest.data.tags["outcome"] == "crashed"
    assert latest_parent_run(uri, "faults").info.run_id != newest.info.run_id


# -- 4. corrupt and missing records ---------------------------------------------------------------
@pytest.mark.parametrize("damage", ["garbage", "deleted", "other-key"])
def test_a_corrupt_or_missing_manifest_is_an_absent_unit_set_aside(ran, capsys, damage):
    path, workspace, _ = ran
    folder = unit_folders(workspace, "evaluate")[0]
    manifest = folder / "unit.json"
    if damage == "garbage":
        manifest.write_text("{not json")
    elif damage == "deleted":
        manifest.unlink()
    else:
        record = json.loads(manifest.read_text())
        manifest.write_text(json.dumps({**record, "key": "0" * 64}))
    (workspace / "runs" / "faults" / "smoke.json").write_text("garbage")
    capsys.readouterr()
    assert main(["study", "status", str(path), "--workspace", str(workspace)]) == 0
    assert main(["study", "run", str(path), "--workspace", str(workspace), "-q"]) == 0
    err = capsys.readouterr().err
    assert folder.name in err and "unit.json" in err and "Traceback" not in err
    json.loads(manifest.read_text())  # stored again, whole
    broken = Workspace(workspace).broken()
    assert len(broken) == 1
    assert main(["workspace", "gc", "--workspace", str(workspace), "--yes"]) == 0
    assert not Workspace(workspace).broken()


def test_gc_removes_a_unit_folder_whose_manifest_is_unreadable(ran, capsys):
    path, workspace, _ = ran
    folder = unit_folders(workspace, "evaluate")[0]
    (folder / "unit.json").write_text("garbage")
    assert main(["workspace", "gc", "--workspace", str(workspace), "--dry-run"]) == 0
    assert f"would remove broken folder {folder.name}" in capsys.readouterr().out
    assert main(["workspace", "gc", "--workspace", str(workspace), "--yes"]) == 0
    assert not folder.exists()
    assert main(["study", "run", str(path), "--workspace", str(workspace), "-q"]) == 0


# -- 5. a workspace or tracking store that cannot be used -----------------------------------------
def test_an_unwritable_workspace_is_one_line(tmp_path, capsys):
    path = write(tmp_path, UNTRAINED)
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    assert main(["study", "run", str(path), "--workspace", str(blocker / "ws")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("roughnav: error: workspace") and "not writable" in err
    assert len(err.splitlines()) == 1


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes through a read-only mode")
def test_a_read_only_workspace_is_one_line(ran, capsys):
    path, workspace, _ = ran
    modes = {p: p.stat().st_mode for p in [workspace, *workspace.rglob("*")]}
    for p in modes:
        p.chmod(stat.S_IMODE(modes[p]) & ~0o222)
    try:
        assert main(["study", "run", str(path), "--workspace", str(workspace)]) == 2
    finally:
        for p, mode in modes.items():
            p.chmod(stat.S_IMODE(mode))
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "not writable" in err


def test_an_unreachable_tracking_server_is_one_line_within_seconds(tmp_path):
    path = write(tmp_path, UNTRAINED)
    start = time.perf_counter()
    done = cli(
        "study",
        "run",
        str(path),
        "--workspace",
        str(tmp_path / "ws"),
        env={"MLFLOW_TRACKING_URI": "http://127.0.0.1:9"},
        timeout=120,
    )
    assert done.returncode == 2 and time.perf_counter() - start < 60
    err = done.stderr.strip()
    assert len(err.splitlines()) == 1, err
    assert "cannot use the MLflow tracking store http://127.0.0.1:9" in err
    assert "MLFLOW_TRACKING_URI" in err


def test_a_unit_whose_tracking_fails_stays_stored_and_is_not_failed(tmp_path, monkeypatch):
    from roughnav.pipeline.worker import execute, unit_payload

    monkeypatch.setenv("MLFLOW_HTTP_REQUEST_MAX_RETRIES", "0")
    study = resolve_study(write(tmp_path, UNTRAINED))
    unit = next(u for u in expand(study, PIPELINE) if u.stage == "evaluate")
    workspace = Workspace(tmp_path / "ws")
    job = {
        "unit": unit_payload(unit),
        "run": PIPELINE.stage("evaluate").run,
        "workspace": str(workspace.root),
        "inputs": {},
        "threads": 1,
        # a server that went away after the run started
        "tracking": {
            "uri": "http://127.0.0.1:9",
            "experiment_id": "1",
            "parent_run_id": "0" * 32,
            "tags": {},
        },
    }
    outcome = execute(job)
    assert outcome["status"] == "computed" and outcome["tracking_error"]
    assert workspace.manifest(unit) is not None and workspace.failure(unit) is None


def test_mlflows_view_run_lines_never_reach_standard_output(capsys):
    from roughnav.tracking import _terminate

    class Client:
        def set_terminated(self, run_id, status):
            print(f"View run {run_id} at: http://server/#/runs/{run_id}")

    _terminate(Client(), "abc", "FINISHED")
    captured = capsys.readouterr()
    assert captured.out == "" and "View run abc" in captured.err


# -- 7. file modes ---------------------------------------------------------------------------------
@pytest.mark.parametrize("umask", [0o022, 0o027])
def test_written_files_take_the_users_umask(tmp_path, umask):
    previous = os.umask(umask)
    try:
        written = atomic_write_text(tmp_path / "report.md", "x")
        path = write(tmp_path, study_doc(methods=[{"name": "random"}], seeds=[0]))
        assert main(["study", "run", str(path), "--workspace", str(tmp_path / "ws"), "-q"]) == 0
    finally:
        os.umask(previous)
    want = 0o666 & ~umask
    assert stat.S_IMODE(written.stat().st_mode) == want
    files = [tmp_path / "ws" / "mlflow.db", *(tmp_path / "ws" / "units").rglob("*.json")]
    assert files and all(stat.S_IMODE(p.stat().st_mode) == want for p in files)


# -- 8 and 9. study files checked before anything runs --------------------------------------------
def _maze_file(folder: Path, name: str, text: str) -> str:
    (folder / name).write_text(text)
    return f"file:{name}"


RAGGED = "*****\n*   *\n** *\n*****\n"
SPLIT = "*****\n* * *\n*****\n"
HUGE = ("*" * 1000 + "\n") * 10_000


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            {"methods": [{"name": "scripted", "options": {"fail_edges": "lots"}}]},
            "option fail_edges 'lots': input should be a valid number",
        ),
        ({"methods": [{"name": "scripted", "options": {"no_such": 1}}]}, "bad options"),
        ({"methods": [{"name": "scripted", "options": {"planner": "sideways"}}]}, "sideways"),
        ({"methods": [{"name": "random", "options": {"epsilon": 0.1}}]}, "bad options"),
        (
            {
                "methods": [{"name": "her", "options": {"epsilon": "some"}}],
                "components": {"her": {"config": "smoke"}},
                "groups": [{"name": "g5", "train": ["5:0"], "evaluate": ["5:0"]}],
            },
            "option epsilon 'some'",
        ),
        ({"groups": [{"name": "g", "evaluate": ["file:absent.txt"]}]}, "cannot read"),
        ({"groups": [{"name": "g", "evaluate": ["RAGGED"]}]}, "ragged row"),
        ({"groups": [{"name": "g", "evaluate": ["EMPTY"]}]}, "no maze rows"),
        ({"groups": [{"name": "g", "evaluate": ["SPLIT"]}]}, "disconnected"),
        ({"groups": [{"name": "g", "evaluate": ["HUGE"]}]}, "more than a maze"),
        ({"groups": [{"name": "g", "evaluate": ["13:0-1000000"]}]}, "at most 1000 a reference"),
        ({"groups": [{"name": "g", "evaluate": []}]}, "at least 1 item"),
        ({"groups": []}, "groups: list should have at least 1 item"),
        ({"methods": []}, "methods: list should have at least 1 item"),
        ({"seeds": []}, "seeds: list should have at least 1 item"),
        ({"seeds": [0, -1]}, "seeds.1: input should be greater than or equal to 0"),
        ({"evaluation": {"distances": []}}, "distances: list should have at least 1 item"),
        ({"name": "../../../escape"}, "'../../../escape' is not a plain name"),
        ({"name": "/tmp/abs"}, "'/tmp/abs' is not a plain name"),
    ],
)
def test_a_bad_study_file_is_one_line_before_anything_runs(tmp_path, capsys, change, message):
    files = {"RAGGED": RAGGED, "EMPTY": "\n\n", "SPLIT": SPLIT, "HUGE": HUGE}
    for group in change.get("groups", []):
        group["evaluate"] = [
            _maze_file(tmp_path, f"{r.lower()}.txt", files[r]) if r in files else r
            for r in group["evaluate"]
        ]
    path = write(tmp_path, study_doc(**change))
    workspace = tmp_path / "ws"
    start = time.perf_counter()
    assert main(["study", "run", str(path), "--workspace", str(workspace)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(path) in err, err
    assert message.lower() in err.lower(), err
    assert not workspace.exists() and time.perf_counter() - start < 30


def test_file_mazes_resolve_beside_the_study_file(tmp_path, monkeypatch):
    folder = tmp_path / "mine"
    folder.mkdir()
    _maze_file(folder, "room.txt", "*******\n*     *\n* *** *\n*     *\n*******\n")
    path = folder / "faults.yaml"
    path.write_text(
        yaml.safe_dump(study_doc(groups=[{"name": "g", "evaluate": ["file:room.txt"]}]))
    )
    monkeypatch.chdir(tmp_path)  # elsewhere: the path is the study file's, not the shell's
    study = resolve_study(path)
    assert study.groups[0].evaluate == [f"file:{folder / 'room.txt'}"]


def test_a_checkpoint_lacking_keys_is_one_line(tmp_path):
    import torch

    from roughnav.errors import RoughnavError
    from roughnav.learned.controller import load_controller

    path = tmp_path / "controller.pt"
    torch.save({"kind": "controller", "config": {}}, path)
    with pytest.raises(RoughnavError, match="lacks 'state_dict', 'mazes', 'history'"):
        load_controller(path)


# -- 10. code a study file merely names ------------------------------------------------------------
@pytest.mark.parametrize(
    ("entry", "options"),
    [
        ("subprocess:getoutput", {"cmd": "touch pwned.txt"}),
        ("os:system", {"command": "touch pwned.txt"}),
        ("subprocess:run", {"args": ["touch", "pwned.txt"]}),
    ],
)
def test_a_study_file_cannot_call_what_no_module_declared(
    tmp_path, capsys, monkeypatch, entry, options
):
    monkeypatch.chdir(tmp_path)
    doc = study_doc(methods=[{"name": "mine", "entry": entry, "options": options}])
    path = write(tmp_path, doc)
    assert main(["study", "run", str(path), "--workspace", str(tmp_path / "ws")]) == 2
    err = capsys.readouterr().err
    assert f"entry {entry!r} is not a declared roughnav method plug-in" in err
    assert "method_plugin" in err and "roughnav.methods" in err
    assert not (tmp_path / "pwned.txt").exists()


def test_a_declared_method_must_fit_the_protocol_before_it_is_called(tmp_path, capsys, monkeypatch):
    (tmp_path / "odd_method.py").write_text(
        "from roughnav.plugins import method_plugin\n\n\n"
        "@method_plugin\n"
        "class Odd:\n"
        "    name = 'odd'\n\n"
        "    def __init__(self, **options):\n"
        "        open('constructed.txt', 'w').close()\n\n"
        "    def setup(self, maze):\n"
        "        return None\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.chdir(tmp_path)
    path = write(tmp_path, study_doc(methods=[{"name": "odd", "entry": "odd_method:Odd"}]))
    assert main(["study", "run", str(path), "--workspace", str(tmp_path / "ws")]) == 2
    assert "setup does not take (maze, roughmap, panoramas, train_seed)" in capsys.readouterr().err
    assert not (tmp_path / "constructed.txt").exists()


# -- 0. a table that says "ours" says which method -----------------------------------------------
@pytest.mark.slow
def test_the_appendix_a_table_gives_each_method_its_own_rows(tmp_path):
    doc = study_doc(
        paper={"section": "Appendix A", "table": "table_larger_mazes"},
        claims=["larger-mazes"],
        groups=[{"name": f"g{s}", "evaluate": [f"{s}:0"]} for s in (17, 19, 21)],
        methods=[
            {"name": "scripted"},
            {
                "name": "crippled",
                "method": "scripted",
                "options": {"fail_edges": 0.5, "planner": "open-loop"},
            },
        ],
        seeds=[0],
        evaluation={"distances": [1, 5], "n_tasks": 4, "budget": 30},
    )
    path = write(tmp_path, doc)
    workspace = tmp_path / "ws"
    assert main(["study", "run", str(path), "--workspace", str(workspace), "-q"]) == 0
    out = tmp_path / "r"
    assert main(["report", str(path), "--workspace", str(workspace), "--out", str(out)]) == 0
    larger = pd.read_csv(out / "faults-larger-mazes.csv")
    scripted = larger[(larger.method == "scripted") & (larger.distance == 1)]
    assert (scripted.ours == 100.0).all() and len(scripted) == 3
    crippled = larger[(larger.method == "crippled") & (larger.distance == 1)]
    assert len(crippled) == 3 and (crippled.ours < 100.0).any()
    text = report_text(out)
    assert "| scripted | 17 | 100.0" in text and "| crippled | 17 |" in text


# -- what a user meets around a run --------------------------------------------------------------
def test_errors_that_stop_a_command_create_nothing(tmp_path, capsys):
    path = write(tmp_path, UNTRAINED)
    ws = tmp_path / "ws"
    assert main(["study", "run", str(path), "--executor", "ray", "--workspace", str(ws)]) == 2
    assert "unknown executor 'ray': use one of local, dask" in capsys.readouterr().err
    assert main(["report", str(path), "--workspace", str(ws)]) == 2
    assert f"no tracked runs at {ws}" in capsys.readouterr().err
    assert main(["report", "--all", "--workspace", str(ws)]) == 2
    assert not ws.exists()


def test_the_report_lists_every_file_it_writes_and_says_smoke_numbers_mean_nothing(
    ran, tmp_path, capsys
):
    path, workspace, text = ran
    out = tmp_path / "listed"
    capsys.readouterr()
    assert main(["report", str(path), "--workspace", str(workspace), "--out", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    listed = {line.removeprefix("wrote ") for line in lines if line.startswith("wrote ")}
    on_disk = {str(p) for p in out.rglob("*") if p.is_file()}
    assert on_disk == listed and str(out / "faults-seeds.csv") in listed
    assert (
        str(out / "data" / "export.json") in listed and str(out / "faults-verdicts.json") in listed
    )
    assert text.splitlines()[2].startswith("**Smoke profile: tiny budgets")


def test_a_distance_no_task_reaches_is_explained_not_shown_missing(tmp_path):
    doc = study_doc(
        methods=[{"name": "random"}],
        seeds=[0],
        evaluation={"distances": [1, 40], "n_tasks": 4, "budget": 10},
    )
    path = write(tmp_path, doc)
    workspace = tmp_path / "ws"
    assert main(["study", "run", str(path), "--workspace", str(workspace), "-q"]) == 0
    out = tmp_path / "r"
    assert main(["report", str(path), "--workspace", str(workspace), "--out", str(out)]) == 0
    text = report_text(out)
    assert "No task at d=40: no two free cells are that far apart" in text
    assert "d=40 |" not in text and "| d=1 |" in text


def test_a_studys_experiment_opens_on_its_runs_in_the_mlflow_ui(ran):
    from roughnav.tracking import _client, tracking_uri

    _, workspace, _ = ran
    experiment = _client(tracking_uri(workspace)).get_experiment_by_name("faults")
    assert experiment.tags["mlflow.experimentKind"] == "custom_model_development"


@pytest.mark.slow
def test_a_wheel_carries_every_study_file_and_stage_graph(tmp_path):
    import shutil
    import zipfile

    source = tmp_path / "src"  # a copy: setuptools builds inside the source tree
    source.mkdir()
    for name in ("pyproject.toml", "setup.py", "README.md"):
        shutil.copy(ROOT / name, source / name)
    for name in ("roughnav", "studies", "pipelines"):
        shutil.copytree(ROOT / name, source / name, ignore=shutil.ignore_patterns("__pycache__"))
    built = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q"]
        + ["-w", str(tmp_path), str(source)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert built.returncode == 0, built.stderr[-2000:]
    (wheel,) = tmp_path.glob("roughnav-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for folder in ("studies", "pipelines"):
        for path in (ROOT / folder).glob("*.yaml"):
            assert f"roughnav/{folder}/{path.name}" in names


def _files(folder: Path) -> set[Path]:
    return {p.relative_to(folder) for p in folder.rglob("*") if p.is_file()}


@pytest.mark.parametrize("how", ["moved", "copied"])
def test_a_moved_or_copied_workspace_reports_and_runs_in_its_new_place(ran, tmp_path, how):
    path, workspace, before = ran
    elsewhere = tmp_path / "elsewhere" / "ws"
    elsewhere.parent.mkdir()
    if how == "moved":
        workspace.rename(elsewhere)
    else:
        shutil.copytree(workspace, elsewhere)
        original = _files(workspace)
    out = tmp_path / "after"
    # fresh processes, as a user's next commands are (MLflow caches a run's artifact place)
    report = cli("report", str(path), "--workspace", str(elsewhere), "--out", str(out))
    assert report.returncode == 0, report.stderr
    assert report_text(out) == before
    artifacts = _files(elsewhere / "mlartifacts")
    args = ["--workspace", str(elsewhere), "--force", "report", "-q"]
    assert cli("study", "run", str(path), *args).returncode == 0  # new runs, new artifacts
    if how == "moved":
        assert not workspace.exists()  # nothing written back to where it was
    else:
        assert _files(workspace) == original  # nor into the folder it was copied from
    assert len(_files(elsewhere / "mlartifacts")) > len(artifacts)


def test_a_narrowed_run_says_so_in_its_report(ran, tmp_path):
    path, workspace, _ = ran
    args = ["--workspace", str(workspace)]
    assert main(["study", "run", str(path), *args, "--method", "random", "--seed", "1", "-q"]) == 0
    out = tmp_path / "narrow"
    assert main(["report", str(path), *args, "--out", str(out)]) == 0
    text = report_text(out)
    assert "Narrowed run: this invocation ran only methods random; seeds 1 of the study" in text
    assert "| scripted |" not in text
