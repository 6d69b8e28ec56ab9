"""Running a study: units, caching, reports from tracked runs, failures, kills, claims."""

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from functools import partial
from pathlib import Path

import pandas as pd
import pytest
from helpers import (
    PIPELINE,
    TINY,
    edited_packages,
    tiny_with,
    write_study,
)

from roughnav.cli import main
from roughnav.pipeline import (
    Workspace,
    expand,
    resolve_study,
    run_study,
    unit_status,
)


@pytest.mark.slow
def test_tiny_study_runs_and_a_rerun_computes_nothing(finished):
    path, workspace, summary = finished
    assert summary.count("computed") == 9 and not summary.failed
    from roughnav.tracking import _client, latest_parent_run, tracking_uri

    client = _client(tracking_uri(workspace.root))
    experiment = client.get_experiment_by_name("tiny").experiment_id
    before = len(client.search_runs([experiment]))
    again = run_study(resolve_study(path), PIPELINE, workspace)
    assert again.count("computed") == 0 and again.count("cached") == 9
    # Every unit stored and tracked already: the rerun adds no runs, and names the invocation
    # that holds them (the newest complete one).
    assert again.reused_invocation and len(client.search_runs([experiment])) == before
    assert (
        again.parent_run_id == latest_parent_run(tracking_uri(workspace.root), "tiny").info.run_id
    )
    # Once a unit must be computed again, the rerun is a new invocation with every unit's run.
    forced = run_study(resolve_study(path), PIPELINE, workspace, force=("report",))
    assert not forced.reused_invocation and forced.parent_run_id != again.parent_run_id
    assert len(client.search_runs([experiment])) == before + 1 + 9


def test_force_recomputes_a_stage_and_its_consumers(finished):
    path, workspace, _ = finished
    summary = run_study(resolve_study(path), PIPELINE, workspace, force=("evaluate",))
    statuses = summary.statuses
    assert {s for n, s in statuses.items() if n.startswith("train/")} == {"cached"}
    assert {s for n, s in statuses.items() if not n.startswith("train/")} == {"computed"}


def test_the_report_comes_from_mlflow_records_alone(finished, tmp_path):

    from roughnav.report.build import build_report
    from roughnav.tracking import tracking_uri

    path, workspace, _ = finished
    copy = tmp_path / "ws-copy"
    shutil.copytree(workspace.root, copy)
    shutil.rmtree(copy / "units")  # no cached results left: only MLflow's records
    report = build_report(tracking_uri(copy), "tiny", tmp_path / "report")
    table = report["table"]
    assert set(table.method) == {"random", "scripted", "map-planner"}
    assert set(table.distance) == {1, 2} and (table.seeds == 2).all()
    assert report["figure"].stat().st_size > 10_000
    assert "| scripted |" in report["markdown"].read_text()


def test_the_report_shows_each_training_seed_alone_and_its_verdicts(finished, tmp_path):
    from roughnav.report.build import build_report
    from roughnav.tracking import tracking_uri

    _, workspace, _ = finished
    uri, out = tracking_uri(workspace.root), tmp_path / "report"
    report = build_report(uri, "tiny", out, claims=["seen-random"])
    seeds = pd.read_csv(tmp_path / "report" / "tiny-seeds.csv")
    assert sorted(seeds.train_seed.unique()) == [0, 1] and (seeds.seeds == 1).all()
    # A seed's cell is that seed's episodes alone; the main table's mean is the seeds' mean.
    results = pd.concat(
        pd.read_parquet(p)
        for p in (workspace.root / "units" / "evaluate").glob("*/results.parquet")
    )
    cell = results[(results.method == "map-planner") & (results.distance == 2)]
    by_seed = cell.groupby("train_seed").success.mean()
    found = seeds[(seeds.method == "map-planner") & (seeds.distance == 2)].set_index("train_seed")
    assert found["mean"].to_dict() == pytest.approx(by_seed.to_dict())
    pooled = report["table"]
    mean = pooled[(pooled.method == "map-planner") & (pooled.distance == 2)]["mean"].item()
    assert mean == pytest.approx(by_seed.mean())
    text = report["markdown"].read_text()
    assert "## Training seeds (success %, each seed alone" in text
    assert re.search(r"- seen-random: seed 0 [a-z ]+; seed 1 [a-z ]+", text)
    html = report["html"].read_text()
    assert "<h2>Training seeds</h2>" in html and "seed 1: seen-random" in html


def test_a_report_rebuilt_from_its_export_is_the_same_report(finished, tmp_path):
    import roughnav
    from roughnav.report.build import build_report, report_from_export
    from roughnav.report.data import read_export
    from roughnav.tracking import tracking_uri

    _, workspace, _ = finished
    uri, out = tracking_uri(workspace.root), tmp_path / "tiny" / "smoke"
    report = build_report(uri, "tiny", out, claims=["seen-random"], title="tiny", export=True)
    assert (out / "data" / "export.json") in report["written"]
    data = read_export(out)
    stages = {u["stage"] for u in data.units}
    assert {"train", "evaluate", "report"} <= stages
    trained = next(u for u in data.units if u["stage"] == "train")
    assert trained["resolved"]["total_steps"] == "300" and trained["date"].startswith("20")
    program = trained["provenance"]["command"].split()[0]
    assert program and "/" not in program  # the program by its name, not a machine's path
    assert "host" not in trained["provenance"]
    # The export alone rebuilds the same Markdown and verdicts, without the workspace.
    again = report_from_export(out, tmp_path / "again")
    assert again["markdown"].read_text() == report["markdown"].read_text()
    name = "tiny-verdicts.json"
    assert (tmp_path / "again" / name).read_text() == (out / name).read_text()
    assert json.loads((out / name).read_text())["verdicts"][0]["claim"] == "seen-random"
    # The Python entry point reads the same episodes from the store and from the export.
    tracked = roughnav.results("tiny", workspace=workspace.root)
    exported = roughnav.results(export=out)
    assert len(tracked) == len(exported) == len(data.results) > 0
    assert sorted(exported.method.unique()) == ["map-planner", "random", "scripted"]


def test_report_all_from_exports_rebuilds_each_and_writes_the_index(finished, tmp_path, capsys):
    from roughnav.report.build import build_report
    from roughnav.report.index import BLOCK_END, BLOCK_START
    from roughnav.tracking import tracking_uri

    _, workspace, _ = finished
    root = tmp_path / "reports"
    build_report(
        tracking_uri(workspace.root),
        "tiny",
        root / "tiny" / "smoke",
        claims=["seen-random"],
        export=True,
    )
    (root / "tiny" / "smoke" / "tiny-success.md").write_text("stale")
    readme = tmp_path / "README.md"
    readme.write_text(f"# front\n\n{BLOCK_START}\nold\n{BLOCK_END}\n\nafter\n")
    assert main(["report", "--all", "--from", str(root), "--readme", str(readme)]) == 0
    assert (root / "tiny" / "smoke" / "tiny-success.md").read_text().startswith("# tiny")
    index = (root / "README.md").read_text()
    assert "| [tiny](tiny/smoke/tiny-success.md) | smoke | seen-random: " in index
    front = readme.read_text()
    assert "old" not in front and front.endswith("after\n")
    assert "| `seen-random` | The random policy has success <= 10% at distance 10. |" in front
    assert "[tiny](reports/tiny/smoke/tiny-success.md) (smoke; " in front  # and its machine
    # Bad input: one line, exit 2, nothing written.
    capsys.readouterr()
    assert main(["report", "--all", "--from", str(tmp_path / "none")]) == 2
    assert "--from" in capsys.readouterr().err
    assert main(["report", "--from", str(tmp_path)]) == 2
    assert "not a report export" in capsys.readouterr().err
    bad = root / "tiny" / "smoke" / "data" / "export.json"
    bad.write_text(json.dumps({"format": 99}))
    assert main(["report", "--from", str(root / "tiny" / "smoke")]) == 2
    assert "export format 99; this roughnav reads format 1" in capsys.readouterr().err
    readme.write_text("no markers\n")
    bad.unlink()
    assert main(["report", "--all", "--from", str(root), "--readme", str(readme)]) == 2
    assert main(["report", "--readme", str(readme), "tiny"]) == 2


def test_the_report_passes_over_an_invocation_still_running_and_takes_a_named_one(
    finished, tmp_path, capsys
):

    from roughnav.tracking import _client, latest_parent_run, start_parent, tracking_uri

    path, workspace, summary = finished
    copy = tmp_path / "ws"
    shutil.copytree(workspace.root, copy)
    uri = tracking_uri(copy)
    ended = latest_parent_run(uri, "tiny").info.run_id  # other tests may have run it again
    experiment = _client(uri).get_experiment_by_name("tiny").experiment_id
    running = start_parent(uri, experiment, "tiny", "smoke", {})  # begun, never ended
    assert latest_parent_run(uri, "tiny").info.run_id == ended != running
    args = ["report", str(path), "--workspace", str(copy), "--out", str(tmp_path / "r"), "--json"]
    assert main(args) == 0
    assert json.loads(capsys.readouterr().out)["parent_run_id"] == ended
    # Named with --run, the running one is read, and it has no evaluations yet.
    assert main([*args, "--run", running]) == 2
    assert f"the tracked invocation {running[:12]} (never ended): no results" in (
        capsys.readouterr().err
    )
    assert main([*args, "--run", "0123abcd"]) == 2
    assert "--run 0123abcd: no such run" in capsys.readouterr().err
    assert main([*args, "--run", ended, "--profile", "paper"]) == 2
    assert (
        f"--run {ended}: an invocation of profile 'smoke', not 'paper'" in capsys.readouterr().err
    )
    assert main([*args, "--run", ended, "--profile", "smoke"]) == 0
    capsys.readouterr()
    diagnose = ["diagnose", str(path), "--workspace", str(copy), "--out", str(tmp_path / "d")]
    assert main([*diagnose, "--run", summary.parent_run_id, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["parent_run_id"] == summary.parent_run_id


@pytest.mark.parametrize("quiet", [True, False])
def test_a_study_run_without_a_tty_prints_plain_lines_per_unit(tmp_path, capsys, quiet):
    doc = tiny_with(methods=[{"name": "random"}, {"name": "scripted"}], seeds=[0])
    path = write_study(tmp_path, doc)
    args = ["study", "run", str(path), "--workspace", str(tmp_path / "ws")]
    assert main(args + (["--quiet"] if quiet else [])) == 0
    err = capsys.readouterr().err
    units = [u.name for u in expand(resolve_study(path), PIPELINE)]
    ends = [line for line in err.splitlines() if " computed " in line]
    # One end line per unit, naming it, with its headline (success per distance).
    assert sorted(line.split(" computed ")[1].split(" in ")[0] for line in ends) == sorted(units)
    assert all(
        "success d1" in line for line in ends if "/evaluate" not in line and "evaluate/" in line
    )
    starts = [line for line in err.splitlines() if " started " in line]
    assert len(starts) == (0 if quiet else len(units))
    if quiet:  # a busy machine's threads hint is a line of its own, said at most once
        lines = err.strip().splitlines()
        hints = [line for line in lines if line.startswith("roughnav: warning: load average")]
        assert len(hints) <= 1 and len(lines) - len(hints) == len(units)
    # Library chatter stays out of the way.
    assert "pybullet build time" not in err and "Creating initial MLflow" not in err


def test_status_and_list_commands(finished, capsys, monkeypatch):
    path, workspace, _ = finished
    assert main(["study", "status", str(path), "--workspace", str(workspace.root), "--json"]) == 0
    groups = json.loads(capsys.readouterr().out)
    assert len(groups["done"]) + len(groups["cached"]) == 9 and not groups["pending"]
    # --method / --seed narrow status as they narrow run.
    ws = str(workspace.root)
    args = ["study", "status", str(path), "--workspace", ws, "--json", "--method", "random"]
    assert main([*args, "--seed", "1"]) == 0
    narrow = json.loads(capsys.readouterr().out)
    evaluations = [u for u in narrow["done"] + narrow["cached"] if u.startswith("evaluate/")]
    assert evaluations == ["evaluate/random/g5/q0-flip/seed1"]
    assert narrow["pending"] == ["report/tiny"]  # a narrowed run reports its own subset
    assert main(["study", "status", str(path), "--workspace", ws, "--method", "nope"]) == 2
    assert "--method 'nope' is not a method of tiny" in capsys.readouterr().err
    assert main(["study", "list"]) == 0
    out = capsys.readouterr().out
    assert "seen" in out and "imprecise_map" in out


@pytest.mark.slow
def test_a_failing_unit_is_reported_and_does_not_stop_the_others(tmp_path, monkeypatch):
    module = tmp_path / "user_methods.py"
    module.write_text(
        textwrap.dedent(
            """
            from dataclasses import dataclass, replace

            from roughnav.evaluation.methods import RandomMethod
            from roughnav.plugins import method_plugin


            @dataclass(frozen=True)
            class Broken:
                name: str = "broken"

                def setup(self, maze, roughmap, panoramas, train_seed):
                    raise RuntimeError("this method is broken")


            @method_plugin
            def lazy(**options):
                return replace(RandomMethod(), name="lazy")


            broken = method_plugin(Broken())
            """
        )
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    doc = tiny_with(
        methods=[
            {"name": "mine", "entry": "user_methods:lazy"},
            {"name": "broken", "entry": "user_methods:broken"},
            {"name": "random"},
        ],
        components={},
        seeds=[0],
    )
    path = write_study(tmp_path, doc)
    workspace = tmp_path / "ws"
    code = main(["study", "run", str(path), "--workspace", str(workspace)])
    assert code == 1
    # The report is still written, and lists the failed unit as missing with its reason.
    report = next((workspace / "units" / "report").glob("*/tiny-success.md")).read_text()
    assert "`evaluate/broken/g5/q0-flip/seed0`: RuntimeError" in report
    assert "this method is broken" in report and "| mine |" in report
    summary = run_study(resolve_study(path), PIPELINE, Workspace(workspace), track=False)
    assert summary.statuses["evaluate/broken/g5/q0-flip/seed0"] == "failed"
    assert "this method is broken" in summary.errors["evaluate/broken/g5/q0-flip/seed0"]
    assert summary.statuses["evaluate/mine/g5/q0-flip/seed0"] == "cached"  # ran the first time
    assert summary.statuses["report/tiny"] == "cached"
    results = pd.read_parquet(next((workspace / "units" / "evaluate").glob("*/results.parquet")))
    assert set(results.method) <= {"mine", "random"}


def test_editing_a_plugged_in_methods_module_rekeys_its_evaluations_only(tmp_path, monkeypatch):
    from roughnav.pipeline.fingerprint import module_digest

    module = tmp_path / "my_method.py"
    module.write_text(
        "from roughnav.evaluation.methods import RandomMethod\n"
        "from roughnav.plugins import method_plugin\n"
        "mine = method_plugin(RandomMethod())\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    doc = tiny_with(methods=[{"name": "mine", "entry": "my_method:mine"}, {"name": "random"}])
    study = resolve_study(write_study(tmp_path, doc))
    units = {u.name: u for u in expand(study, PIPELINE)}
    mine = [n for n in units if n.startswith("evaluate/mine/")]
    assert mine and all("my_method" in units[n].deps["code"] for n in mine)
    assert not any("my_method" in u.deps["code"] for n, u in units.items() if n not in mine)
    module.write_text(module.read_text() + "mine = method_plugin(RandomMethod(name='mine'))\n")
    module_digest.cache_clear()  # a new process reads the file again
    after = {u.name: u.key for u in expand(study, PIPELINE)}
    changed = {n for n in units if units[n].key != after[n]}
    assert changed == {*mine, "report/tiny"}


def _unit_dirs(workspace: Path) -> list[Path]:
    return [p for p in (workspace / "units").glob("*/*") if not p.name.startswith(".tmp")]


@pytest.mark.slow
def test_a_killed_study_resumes_without_lost_or_corrupt_units(tmp_path):
    doc = tiny_with(seeds=[0, 1, 2, 3])
    path = write_study(tmp_path, doc)
    workspace = tmp_path / "ws"
    cmd = [sys.executable, "-m", "roughnav.cli", "study", "run", str(path)]
    cmd += ["--workspace", str(workspace)]
    proc = subprocess.Popen(
        cmd, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    deadline = time.time() + 240
    while time.time() < deadline:
        if workspace.exists() and len(_unit_dirs(workspace)) >= 3:
            break
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    before = {p.name for p in _unit_dirs(workspace)}
    assert 3 <= len(before) < 17
    for folder in _unit_dirs(workspace):
        json.loads((folder / "unit.json").read_text())  # every finished unit is whole
    summary = run_study(resolve_study(path), PIPELINE, Workspace(workspace))
    assert not summary.failed and summary.count("cached") >= len(before)
    assert summary.count("cached") + summary.count("computed") == 17
    assert not list((workspace / "units").glob("*/.tmp-*"))


def test_sweeping_spares_the_staging_of_a_unit_another_process_is_computing(tmp_path):
    study = resolve_study(write_study(tmp_path, TINY))
    workspace = Workspace(tmp_path / "ws")
    busy, orphan = expand(study, PIPELINE)[:2]
    live, dead = workspace.staging_dir(busy), workspace.staging_dir(orphan)
    with workspace.claim(busy.short) as held:  # flock: another open file conflicts, even here
        assert held
        with workspace.claim(busy.short, wait=False) as second:
            assert not second
        assert workspace.sweep() == 1
        assert live.is_dir() and not dead.exists()
    assert workspace.sweep() == 1 and not live.exists()


def test_sweeping_drops_the_progress_records_of_units_no_process_computes(tmp_path):
    study = resolve_study(write_study(tmp_path, TINY))
    workspace = Workspace(tmp_path / "ws")
    busy, orphan = expand(study, PIPELINE)[:2]
    for unit in (busy, orphan):
        workspace.progress_path(unit).parent.mkdir(parents=True, exist_ok=True)
        workspace.progress_path(unit).write_text('{"done": 1, "total": 2}')
    with workspace.claim(busy.short) as held:
        assert held
        workspace.sweep()
        assert workspace.progress_path(busy).is_file()  # its worker is still writing it
        assert not workspace.progress_path(orphan).exists()  # left by a killed run
    workspace.sweep()
    assert not workspace.progress_path(busy).exists()


def test_staging_still_claimed_when_a_run_starts_is_swept_when_it_ends(finished):
    """A killed run's worker may still be dying (its claim held) when the next run sweeps."""
    import contextlib

    path, workspace, _ = finished
    stale = workspace.root / "units" / "evaluate" / ".tmp-00dead00beef0000-1-0badcafe"
    stale.mkdir(parents=True)
    dying = contextlib.ExitStack()
    assert dying.enter_context(workspace.claim("00dead00beef0000"))
    seen = []

    def on_event(kind, unit, *rest):
        seen.append(stale.is_dir())  # the start's sweep spared it: its claim was held
        dying.close()  # the dying worker is gone now

    summary = run_study(resolve_study(path), PIPELINE, workspace, on_event=on_event)
    assert seen and seen[0] and summary.count("cached") == 9
    assert not stale.exists()


def test_status_names_the_process_computing_a_unit_and_its_progress(tmp_path, capsys):
    from roughnav.progress import ProgressFile

    path = write_study(tmp_path, TINY)
    study = resolve_study(path)
    workspace = Workspace(tmp_path / "ws")
    unit = next(u for u in expand(study, PIPELINE) if u.stage == "train")
    with workspace.claim(unit.short):
        ProgressFile(workspace.progress_path(unit), "steps")(30, 300)
        groups = unit_status(study, PIPELINE, workspace)
        assert main(["study", "status", str(path), "--workspace", str(workspace.root)]) == 0
    assert groups["running"] == [unit.name] and unit.name not in groups["pending"]
    info = groups["units"][unit.name]
    assert info["running"]["pid"] == os.getpid() and info["progress"]["done"] == 30
    out = capsys.readouterr().out
    assert f"running: {unit.name}\n    pid {os.getpid()} on " in out and "30/300 steps" in out
    after = unit_status(study, PIPELINE, workspace)  # the claim is free again
    assert not after["running"] and unit.name in after["pending"]


@pytest.mark.slow
def test_two_runs_in_one_workspace_compute_each_unit_once(tmp_path):
    path = write_study(tmp_path, tiny_with(seeds=[0]))
    workspace = tmp_path / "ws"
    cmd = [sys.executable, "-m", "roughnav.cli", "study", "run", str(path), "--json", "-q"]
    cmd += ["--workspace", str(workspace)]
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE) for _ in "ab"]
    counts = []
    for proc in procs:
        out, err = proc.communicate(timeout=600)
        assert proc.returncode == 0, err.decode()[-2000:]
        counts.append(json.loads(out.decode().strip().splitlines()[-1])["units"])
    total = len(expand(resolve_study(path), PIPELINE))
    assert [c["failed"] for c in counts] == [0, 0]
    assert counts[0]["computed"] + counts[1]["computed"] == total
    assert counts[0]["computed"] + counts[0]["cached"] == total


def test_reading_a_report_leaves_the_next_workspace_its_own_store(finished, tmp_path, monkeypatch):
    from roughnav.tracking import latest_parent_run, tracking_uri, unit_runs

    _, workspace, _ = finished
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    uri = tracking_uri(workspace.root)
    parent = latest_parent_run(uri, "tiny")
    assert len(unit_runs(uri, parent.info.run_id, parent.info.experiment_id, "evaluate")) == 6
    assert "MLFLOW_TRACKING_URI" not in os.environ  # else every later workspace logs here
    assert tracking_uri(tmp_path / "next") != uri
    monkeypatch.setenv("MLFLOW_TRACKING_URI", "http://127.0.0.1:1")  # a user's server setting
    unit_runs(uri, parent.info.run_id, parent.info.experiment_id, "evaluate")
    assert os.environ["MLFLOW_TRACKING_URI"] == "http://127.0.0.1:1"


def test_a_new_workspace_store_is_copied_from_the_migrated_template(tmp_path, monkeypatch):
    from mlflow.tracking import MlflowClient

    from roughnav.tracking import ensure_experiment, prepare_store, tracking_uri

    monkeypatch.setenv("ROUGHNAV_CACHE_DIR", str(tmp_path / "cache"))
    ids = []
    for name in ("a", "b"):
        root = tmp_path / name
        uri = tracking_uri(root)
        ids.append(ensure_experiment(uri, "tiny", root))
        client = MlflowClient(uri)
        # The Default experiment points into this workspace, not where the template was made.
        assert client.get_experiment("0").artifact_location == (root / "mlartifacts/0").as_uri()
        run = client.create_run(ids[-1])
        client.log_metric(run.info.run_id, "m", 2.0)
        assert client.get_run(run.info.run_id).data.metrics == {"m": 2.0}
        assert not prepare_store(uri, root)  # an existing store is never replaced
        assert [r.info.run_id for r in client.search_runs([ids[-1]])] == [run.info.run_id]
    assert len(list((tmp_path / "cache" / "mlflow").glob("empty-*.db"))) == 1
    assert not list(tmp_path.glob("*/.mlflow.db.*"))  # no temporary copy left behind
    assert not prepare_store("http://127.0.0.1:5000", tmp_path / "c")  # a server: untouched


def test_an_experiment_another_process_creates_meanwhile_is_reused(tmp_path, monkeypatch):
    import roughnav.tracking as tracking

    monkeypatch.setenv("ROUGHNAV_CACHE_DIR", str(tmp_path / "cache"))
    uri = tracking.tracking_uri(tmp_path)
    real = tracking._client

    class Late:  # the other `roughnav tune` creates it between our lookup and our create
        def __init__(self, uri):
            self.client = real(uri)
            self.first = True

        def get_experiment_by_name(self, name):
            if self.first:
                self.first = False
                real(uri).create_experiment(name)
                return None
            return self.client.get_experiment_by_name(name)

        def __getattr__(self, attr):
            return getattr(self.client, attr)

    from roughnav.tracking import store

    monkeypatch.setattr(store, "_client", Late)  # where ensure_experiment looks it up
    made = tracking.ensure_experiment(uri, "tiny", tmp_path)
    assert made == real(uri).get_experiment_by_name("tiny").experiment_id


@pytest.mark.slow
def test_study_run_warns_of_a_mid_run_state_left_under_an_older_key(tmp_path, capsys):
    from roughnav.pipeline.adopt import stranded_states
    from roughnav.pipeline.worker import unit_payload

    study_path = write_study(tmp_path, TINY)
    study, workspace = resolve_study(study_path), Workspace(tmp_path / "ws")
    edited = expand(study, PIPELINE, edited_packages("baselines"))
    old = next(u for u in edited if u.stage == "train" and u.name.endswith("seed0"))
    workspace.resume_path(old).parent.mkdir(parents=True)
    workspace.resume_path(old).write_bytes(b"mid-run state")  # killed before an edit
    workspace.write_resume_owner(old, unit_payload(old))
    found = stranded_states(workspace, expand(study, PIPELINE))
    assert [(s.unit, s.old_key, s.code()) for s in found] == [(old.name, old.key, ["baselines"])]
    with workspace.claim(old.short):  # the older code's run still writes it: not stranded
        assert stranded_states(workspace, expand(study, PIPELINE)) == []
    assert main(["study", "status", str(study_path), "--workspace", str(workspace.root)]) == 0
    shown = capsys.readouterr().out
    assert "a killed run's mid-run state (saved " in shown
    assert f"`roughnav study adopt {study_path} --code baselines` hands it on" in shown
    status = unit_status(study, PIPELINE, workspace)["units"][old.name]
    assert status["stranded"]["old_key"] == old.key and status["stranded"]["code"] == ["baselines"]
    ws = ["--workspace", str(workspace.root), "-q"]
    assert main(["study", "run", str(study_path), "--method", "random", *ws]) == 0
    assert "mid-run state" not in capsys.readouterr().err  # not a unit of this run
    assert (
        main(["study", "run", str(study_path), "--method", "map-planner", "--seed", "0", *ws]) == 0
    )
    err = capsys.readouterr().err
    assert err.count("mid-run state") == 1
    assert f"roughnav: warning: {old.name}: a killed run's mid-run state (saved " in err
    assert "code of roughnav/baselines changed" in err and "--code baselines` hands it on" in err
    assert stranded_states(workspace, expand(study, PIPELINE)) == []  # computed afresh


def test_units_holding_mid_run_state_start_after_those_that_would_lose_everything(tmp_path):
    study = resolve_study(write_study(tmp_path, TINY))
    workspace = Workspace(tmp_path / "ws")
    trains = [u for u in expand(study, PIPELINE) if u.stage == "train"]
    assert len(trains) == 2  # map-planner, seeds 0 and 1, in that order
    _cut_map_planner_training(trains[0], workspace.resume_path(trains[0]))  # state at step 40
    started = []

    def hear(kind, unit, finished, total, detail):
        if kind == "started":
            started.append(unit.name)

    summary = run_study(study, PIPELINE, workspace, track=False, on_event=hear, targets=("train",))
    assert not summary.failed
    assert started == [trains[1].name, trains[0].name]
    assert workspace.manifest(trains[0])["runtime"]["resumed_from_step"] == 40  # taken up


@pytest.mark.parametrize("stored", [False, True])
def test_a_ready_evaluation_starts_before_a_new_training(tmp_path, stored):
    study = resolve_study(write_study(tmp_path, TINY))
    units = expand(study, PIPELINE)
    first_train, second_train = [u for u in units if u.stage == "train"]
    after_first = [u.name for u in units if first_train.key in u.inputs]
    assert after_first and units.index(second_train) < min(
        i for i, u in enumerate(units) if u.name in after_first
    )  # expansion order would train both first
    workspace = Workspace(tmp_path / "ws")
    if stored:  # the first controller found in the cache readies its evaluations at once
        run_study(study, PIPELINE, workspace, track=False, targets=("train",))
        shutil.rmtree(workspace.unit_dir(second_train))
    started = []

    def hear(kind, unit, finished, total, detail):
        if kind == "started":
            started.append(unit.name)

    summary = run_study(
        study, PIPELINE, workspace, track=False, on_event=hear, targets=("evaluate",)
    )
    assert not summary.failed
    assert second_train.name in started and (first_train.name in started) is not stored
    ahead = [n for n in after_first if n in started]
    assert ahead and max(started.index(n) for n in ahead) < started.index(second_train.name)


def test_finished_units_record_their_provenance(finished):
    path, workspace, _ = finished
    unit = expand(resolve_study(path), PIPELINE)[0]
    manifest = workspace.manifest(unit)
    provenance = manifest["provenance"]
    assert {"git_commit", "git_dirty", "command", "libraries", "cpu_model", "threads"} <= set(
        provenance
    )
    assert provenance["libraries"]["torch"] and provenance["wall_s"] >= 0
    assert manifest["deps"]["code"] and manifest["deps"]["libraries"]["numpy"]


def test_a_two_seed_study_trains_two_different_models(finished):
    import torch

    path, workspace, _ = finished
    trained = [u for u in expand(resolve_study(path), PIPELINE) if u.stage == "train"]
    assert sorted(u.spec["changes"]["seed"] for u in trained) == [0, 1]
    weights = []
    for unit in trained:
        manifest = workspace.manifest(unit)
        file = workspace.unit_dir(unit) / manifest["outputs"]["checkpoint"]
        state = torch.load(file, weights_only=True)["state_dict"]
        weights.append(torch.cat([v.flatten().float() for v in state.values()]))
    assert not torch.equal(weights[0], weights[1])


def test_the_html_report_and_the_index_of_every_study(finished, tmp_path, capsys):
    from roughnav.report.build import build_report
    from roughnav.tracking import tracking_uri

    path, workspace, _ = finished
    report = build_report(
        tracking_uri(workspace.root), "tiny", tmp_path / "r", claims=["seen-random"]
    )
    html = report["html"].read_text()
    assert "data:image/png;base64," in html  # self-contained
    assert "seen-random" in html and "not testable here" in html  # tiny runs d = 1, 2 only
    commit = report["provenance"]["table"]["git commit"]
    assert commit != "-" and commit in html and "numpy" in html
    assert "[" in html and "±" not in html
    args = ["report", "--all", "--workspace", str(workspace.root), "--out", str(tmp_path / "all")]
    assert main(args) == 0
    index = (tmp_path / "all" / "index.html").read_text()
    assert 'href="tiny/smoke/index.html"' in index  # a report per study and profile
    assert (tmp_path / "all" / "tiny" / "smoke" / "index.html").is_file()
    assert (tmp_path / "all" / "tiny" / "smoke" / "data" / "export.json").is_file()
    assert "| [tiny](tiny/smoke/tiny-success.md) | smoke |" in (
        (tmp_path / "all" / "README.md").read_text()
    )
    assert main(["report", "--workspace", str(workspace.root)]) == 2
    assert "give a study NAME, --from DIR or --all" in capsys.readouterr().err


@pytest.mark.slow
def test_study_run_can_be_restricted_to_some_methods(tmp_path, capsys):
    path = write_study(tmp_path, TINY)
    args = ["study", "run", str(path), "--workspace", str(tmp_path / "ws"), "--json"]
    assert main([*args, "--method", "random"]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert payload["units"]["computed"] == 3  # two seeds' random evaluations and the report
    assert main([*args, "--method", "her"]) == 2
    err = capsys.readouterr().err
    assert "--method 'her' is not a method of tiny (use random, scripted, map-planner)" in err
    assert main([*args, "--method", "random", "--seed", "1"]) == 0
    assert json.loads(capsys.readouterr().out)["units"]["cached"] == 1  # seed 1's evaluation
    assert main([*args, "--seed", "7"]) == 2
    assert "--seed 7 is not a seed of tiny (use 0, 1)" in capsys.readouterr().err


def test_study_run_threads_sets_each_units_threads_and_keeps_its_key(tmp_path, capsys):
    path = write_study(tmp_path, TINY)
    workspace = tmp_path / "ws"
    args = ["study", "run", str(path), "--workspace", str(workspace), "--json"]
    assert main([*args, "--method", "random", "--seed", "0", "--threads", "1"]) == 0
    assert json.loads(capsys.readouterr().out)["units"]["computed"] == 2
    study = resolve_study(path)
    unit = next(u for u in expand(study, PIPELINE) if u.name.startswith("evaluate/random"))
    assert Workspace(workspace).manifest(unit)["provenance"]["threads"] == 1
    assert main([*args, "--method", "random", "--seed", "0", "--threads", "2"]) == 0
    assert json.loads(capsys.readouterr().out)["units"]["cached"] == 2  # threads: not in keys
    assert main([*args, "--threads", "0"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "--threads" in err
    assert "greater than or equal to 1" in err


@pytest.mark.slow
def test_diagnose_reads_the_edge_tables_of_a_tracked_study(tmp_path, capsys, monkeypatch):
    doc = tiny_with(methods=[{"name": "random"}, {"name": "scripted"}])
    path = write_study(tmp_path, doc)
    workspace = Workspace(tmp_path / "ws")
    run_study(resolve_study(path), PIPELINE, workspace)
    args = ["diagnose", str(path), "--workspace", str(workspace.root), "--out", str(tmp_path)]
    assert main([*args, "--json"]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert payload["study"] == "tiny"
    assert payload["scripted/edge_success"] == 1.0  # the instruments never fail an edge
    assert payload["scripted/false_deletion_rate"] != payload["scripted/false_deletion_rate"]
    assert {Path(p).name for p in payload["files"]} == {
        "diagnosis.md",
        "edges.csv",
        "edge_success.png",
        "outcomes.png",
    }
    text = (tmp_path / "diagnosis.md").read_text()
    assert "| random | 1 | 16 |" in text  # 2 seeds x 2 mazes x 4 tasks at distance 1
    through = text.split("## Through a block")[1].split("## Per-edge")[0]
    assert "| random | 1 | 8 |" in through  # the first of 4 tasks, 2 seeds x 2 mazes x 2 d
    assert main([*args, "--method", "her"]) == 2
    assert "--method her: not in the study's runs" in capsys.readouterr().err
    # --seed diagnoses one training seed's units alone.
    assert main([*args, "--seed", "1"]) == 0
    assert "| random | 1 | 8 |" in (tmp_path / "diagnosis.md").read_text()  # 2 mazes x 4
    edges = pd.read_csv(tmp_path / "edges.csv")
    assert set(edges.train_seed) == {1}
    capsys.readouterr()
    assert main([*args, "--seed", "7"]) == 2
    assert "--seed 7: not in the study's runs (0, 1)" in capsys.readouterr().err
    # Without --out, a profile's diagnosis has its own folder: another profile's is kept.
    monkeypatch.chdir(tmp_path)
    assert (
        main(["diagnose", str(path), "--workspace", str(workspace.root), "--profile", "smoke"]) == 0
    )
    assert (tmp_path / "reports" / "tiny" / "smoke" / "diagnosis" / "diagnosis.md").is_file()
    assert main(["report", "tiny", "--workspace", str(workspace.root), "--profile", "smoke"]) == 0
    assert (tmp_path / "reports" / "tiny" / "smoke" / "index.html").is_file()
    # report, like diagnose, takes the study file: its runs are tracked under the file's name.
    (tmp_path / "reports" / "tiny" / "smoke" / "index.html").unlink()
    assert (
        main(["report", str(path), "--workspace", str(workspace.root), "--profile", "smoke"]) == 0
    )
    assert (tmp_path / "reports" / "tiny" / "smoke" / "index.html").is_file()
    assert main(["report", "missing.yaml", "--workspace", str(workspace.root)]) == 2
    assert "study file missing.yaml does not exist" in capsys.readouterr().err


def test_status_says_why_a_unit_is_pending_and_cached_runs_keep_their_commit(
    tmp_path, monkeypatch, capsys
):
    from roughnav.pipeline import runner
    from roughnav.tracking import tracking_uri, unit_runs

    doc = tiny_with(methods=[{"name": "random"}], seeds=[0])
    path = write_study(tmp_path, doc)
    ws = Workspace(tmp_path / "ws")
    real = runner.invocation_provenance
    monkeypatch.setattr(
        runner, "invocation_provenance", lambda: {**real(), "git_commit": "c0ffee" * 6}
    )
    run_study(resolve_study(path), PIPELINE, ws)
    monkeypatch.setattr(runner, "invocation_provenance", real)
    # A new invocation (the report forced) logs the cached units with their own commit.
    second = run_study(resolve_study(path), PIPELINE, ws, force=("report",))
    assert {s for n, s in second.statuses.items() if n != "report/tiny"} == {"cached"}
    uri = tracking_uri(ws.root)
    from mlflow.tracking import MlflowClient

    parent = MlflowClient(uri).get_run(second.parent_run_id)
    runs = unit_runs(uri, second.parent_run_id, parent.info.experiment_id, "evaluate")
    assert set(runs["tags.git_commit"]) == {"c0ffee" * 6}  # the commit that computed them
    assert set(runs["tags.provenance.git_commit"]) == {"c0ffee" * 6}
    assert (runs["tags.cached"] == "true").all()
    # Change the evaluation config: status names the field that changed.
    doc["study"]["evaluation"]["n_tasks"] = 5
    write_study(tmp_path, doc)
    assert main(["study", "status", str(path), "--workspace", str(ws.root), "--json"]) == 0
    status = json.loads(capsys.readouterr().out)
    unit = status["units"]["evaluate/random/g5/q0-flip/seed0"]
    assert unit["status"] == "pending"
    assert any(r.startswith("config evaluation.n_tasks: 4 -> 5") for r in unit["why"])
    report = status["units"]["report/tiny"]
    assert any(r.startswith("input evaluate/random") for r in report["why"])
    assert main(["study", "status", str(path), "--workspace", str(ws.root)]) == 0
    assert "config evaluation.n_tasks: 4 -> 5" in capsys.readouterr().out


_HOLDS_A_LOCK = """
import concurrent.futures as cf, fcntl, multiprocessing, os, sys, time
from roughnav.pipeline.runner import make_executor

def hold(path):
    fd = os.open(path, os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX)
    os.write(fd, b"held")
    time.sleep(120)

if __name__ == "__main__":
    pool, _, _ = make_executor("local", 1, None)
    pool.submit(hold, sys.argv[1])
    time.sleep(300)
"""


def test_a_killed_runs_local_workers_end_with_it(tmp_path):
    # kill -9 of the run alone (no process group): its worker used to compute on, an orphan
    # holding the unit's claim; watch_parent ends it within about a second.
    import fcntl

    script, lock = tmp_path / "run.py", tmp_path / "claim.lock"
    script.write_text(_HOLDS_A_LOCK)
    proc = subprocess.Popen([sys.executable, str(script), str(lock)], start_new_session=True)
    try:
        deadline = time.time() + 120
        while time.time() < deadline and not (lock.is_file() and lock.read_bytes() == b"held"):
            time.sleep(0.1)
        assert lock.read_bytes() == b"held"
        proc.kill()
        proc.wait()
        fd = os.open(lock, os.O_RDONLY)
        free_at = time.time() + 20
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                assert time.time() < free_at, "the orphaned worker still holds its lock"
                time.sleep(0.2)
        os.close(fd)
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # the worker too, should the test fail
        except ProcessLookupError:
            pass


def _cut_map_planner_training(unit, path: Path) -> None:
    """Leave the mid-run state a Map Planner unit killed at step 60 would leave."""
    from roughnav.baselines.mapplanner.train import RESUME_KIND, train_map_planner
    from roughnav.learned.resume import Resume
    from roughnav.pipeline.registry import component_config, resolve_mazes

    spec = unit.spec
    config = component_config(
        "map-planner", spec["config"], {**spec["changes"], "env": spec["env"]}
    )

    def cut(step: int, total: int, row: dict) -> None:
        if step == 60:  # 20-step episodes: the last state written is step 40's
            raise _Cut

    path.parent.mkdir(parents=True, exist_ok=True)
    with pytest.raises(_Cut):
        train_map_planner(
            resolve_mazes(spec["mazes"]), config, cut, Resume(path, 0.0, kind=RESUME_KIND)
        )


class _Cut(Exception):
    pass


_CTRL_C_BETWEEN_UNITS = """
import os, signal, sys, time
from roughnav.pipeline.runner import make_executor

if __name__ == "__main__":
    pool, _, _ = make_executor("local", 1, None)
    worker = pool.submit(os.getpid).result()
    os.kill(worker, signal.SIGINT)  # what a terminal's Ctrl-C does to the whole process group
    time.sleep(1.5)
    print(worker, pool.submit(os.getpid).result())
    pool.shutdown()
"""


def test_a_local_worker_between_units_is_deaf_to_ctrl_c(tmp_path):
    # Ctrl-C reached an idle worker too: it died printing a traceback ("Process SpawnProcess-1:")
    # over the run's one-line interrupted message. The run ends its workers itself.
    script = tmp_path / "run.py"
    script.write_text(_CTRL_C_BETWEEN_UNITS)
    done = subprocess.run(
        [sys.executable, str(script)],
        capture_output=True,
        text=True,
        timeout=120,
        preexec_fn=partial(signal.signal, signal.SIGINT, signal.SIG_DFL),
    )
    assert done.returncode == 0, done.stderr
    first, second = done.stdout.split()
    assert first == second  # the same worker, alive
    assert done.stderr == ""
