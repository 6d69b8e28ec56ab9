"""The study harness: study files, units, caching, resumption, failures, plug-ins, MLflow, Dask."""

import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pandas as pd
import pytest
import yaml

from roughnav.cli import main
from roughnav.errors import RoughnavError
from roughnav.pipeline import (
    Workspace,
    expand,
    load_pipeline,
    resolve_study,
    run_study,
    study_profiles,
    unit_counts,
    unit_status,
)

ROOT = Path(__file__).resolve().parents[1]
STUDIES = sorted((ROOT / "studies").glob("*.yaml"))
PIPELINE = load_pipeline(ROOT / "pipelines" / "standard.yaml")

TINY = {
    "study": {
        "name": "tiny",
        "title": "tiny",
        "paper": {"section": "5.1"},
        "claims": ["seen-random"],
        "groups": [{"name": "g5", "train": ["5:0"], "evaluate": ["5:0", "5:1"]}],
        "methods": [
            {"name": "random"},
            {"name": "scripted"},
            {"name": "map-planner", "options": {"n_landmarks": 8}},
        ],
        "components": {"map-planner": {"config": "smoke", "changes": {"total_steps": 300}}},
        "seeds": [0, 1],
        "evaluation": {"distances": [1, 2], "n_tasks": 4, "budget": 10},
        "execution": {"threads": 1},
    },
    "default_profile": "smoke",
    "profiles": {"smoke": {}},
}


def write_study(folder: Path, doc: dict, name: str = "tiny.yaml") -> Path:
    path = folder / name
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def tiny_with(**study_changes) -> dict:
    doc = json.loads(json.dumps(TINY))
    doc["study"].update(study_changes)
    return doc


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A finished tiny study: (study file, workspace, first summary)."""
    folder = tmp_path_factory.mktemp("tiny")
    path = write_study(folder, TINY)
    workspace = Workspace(folder / "ws")
    summary = run_study(resolve_study(path), PIPELINE, workspace)
    return path, workspace, summary


# -- study files -------------------------------------------------------------------------------
@pytest.mark.parametrize("path", STUDIES, ids=[p.stem for p in STUDIES])
def test_every_study_file_validates_in_every_profile(path):
    profiles = study_profiles(path)
    assert profiles
    if path.stem != "smoke":
        assert {"smoke", "quick", "paper"} <= set(profiles)
    for profile in profiles:
        study = resolve_study(path, profile)
        assert (study.claims or study.paper.table) and study.paper.section
        counts = unit_counts(expand(study, PIPELINE))
        methods, groups = len(study.methods), len(study.groups)
        draws = sum(len(n.realisations()) for n in study.noise)
        expected = methods * groups * draws * len(study.seeds)
        assert counts["evaluate"] == expected
        assert counts["report"] == 1
        trained = {m.name for m in study.methods if m.registry_name not in ("random", "scripted")}
        assert counts.get("train", 0) <= len(trained) * groups * len(study.seeds)


def test_profiles_scale_the_studies():
    quick = resolve_study(ROOT / "studies" / "seen.yaml", "quick")
    paper = resolve_study(ROOT / "studies" / "seen.yaml", "paper")
    assert len(paper.seeds) == 5 and len(quick.seeds) < len(paper.seeds)
    assert paper.components["controller"].config == "paper"
    assert paper.evaluation.n_tasks == 50 and len(paper.evaluation.distances) == 11
    assert (
        unit_counts(expand(paper, PIPELINE))["total"]
        > unit_counts(expand(quick, PIPELINE))["total"]
    )


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="no affinity masks here")
def test_default_threads_follow_the_affinity_mask_not_the_machine():
    from roughnav.pipeline.runner import _threads, available_cores

    study = resolve_study(ROOT / "studies" / "smoke.yaml")
    assert study.execution.threads is None
    mask = os.sched_getaffinity(0)
    try:
        os.sched_setaffinity(0, {min(mask)})  # as `taskset -c 0` or a one-core cgroup would
        assert available_cores() == 1
        assert _threads(study, workers=1) == 1 and _threads(study, workers=4) == 1
    finally:
        os.sched_setaffinity(0, mask)
    assert available_cores() == len(mask)
    assert _threads(study, workers=1) == len(mask)


def test_a_busy_machine_gets_a_threads_hint_unless_the_threads_fit_or_were_chosen(monkeypatch):
    from roughnav.pipeline import runner

    study = resolve_study(ROOT / "studies" / "smoke.yaml")
    monkeypatch.setattr(runner, "available_cores", lambda: 2)
    monkeypatch.setattr(os, "getloadavg", lambda: (2.1, 2.0, 2.0))  # another study's 2 units
    hint = runner.oversubscription_warning(study, workers=1)
    assert hint and "load average 2.1 on 2 cores" in hint and "--threads 1" in hint
    assert runner.oversubscription_warning(study, workers=2) is None  # 1 thread a unit
    chosen = study.model_copy(
        update={"execution": study.execution.model_copy(update={"threads": 2})}
    )
    assert runner.oversubscription_warning(chosen, workers=1) is None
    monkeypatch.setattr(os, "getloadavg", lambda: (0.2, 0.5, 0.5))  # an idle machine
    assert runner.oversubscription_warning(study, workers=1) is None


def test_the_threads_hint_counts_units_another_run_computes_in_the_workspace(tmp_path, monkeypatch):
    from roughnav.pipeline import runner

    study = resolve_study(ROOT / "studies" / "smoke.yaml")
    workspace = Workspace(tmp_path / "ws")
    monkeypatch.setattr(runner, "available_cores", lambda: 2)
    monkeypatch.setattr(os, "getloadavg", lambda: (0.2, 0.5, 0.5))  # not caught up yet
    assert runner.oversubscription_warning(study, 1, workspace) is None
    # Another process's units: the claims' holders say which host and pid.
    script = (
        "import sys, time; from roughnav.pipeline import Workspace\n"
        "ws = Workspace(sys.argv[1])\n"
        "with ws.claim('a' * 16), ws.claim('b' * 16):\n"
        "    print('held', flush=True); time.sleep(60)\n"
    )
    other = subprocess.Popen(
        [sys.executable, "-c", script, str(workspace.root)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert other.stdout.readline().strip() == "held"
        held = workspace.held_claims()
        assert sorted(h["short"] for h in held) == ["a" * 16, "b" * 16]
        assert {h["pid"] for h in held} == {other.pid}
        hint = runner.oversubscription_warning(study, 1, workspace)
        assert hint and hint.startswith("2 unit(s) of another run compute in this workspace")
        assert runner.oversubscription_warning(study, 1) is None  # the load alone: idle
        assert runner.oversubscription_warning(study, 2, workspace) is None  # 1 thread a unit
    finally:
        other.kill()
        other.wait()
    assert workspace.held_claims() == []
    assert runner.oversubscription_warning(study, 1, workspace) is None


def test_study_run_says_the_threads_hint_once_and_only_when_a_unit_computes(
    tmp_path, capsys, monkeypatch
):
    from roughnav.pipeline import runner

    monkeypatch.setattr(runner, "available_cores", lambda: 2)
    monkeypatch.setattr(os, "getloadavg", lambda: (2.1, 2.0, 2.0))
    doc = tiny_with(methods=[{"name": "random"}], seeds=[0, 1], execution={})  # default threads
    path = write_study(tmp_path, doc)
    args = ["study", "run", str(path), "--workspace", str(tmp_path / "ws"), "--quiet"]
    assert main(args) == 0
    err = capsys.readouterr().err
    assert err.count("roughnav: warning: load average 2.1 on 2 cores") == 1
    assert main(args) == 0  # every unit cached: nothing to oversubscribe
    assert "warning" not in capsys.readouterr().err
    assert main([*args, "--force", "report"]) == 0  # the report alone runs no torch
    assert "warning" not in capsys.readouterr().err
    assert main([*args, "--threads", "1", "--force", "evaluate"]) == 0
    assert "warning" not in capsys.readouterr().err


def test_shared_training_is_one_unit():
    study = resolve_study(ROOT / "studies" / "ablation.yaml", "quick")
    counts = unit_counts(expand(study, PIPELINE))
    assert len(study.methods) == 3 and counts["train"] == len(study.seeds)  # one controller


@pytest.mark.parametrize(
    "change, message",
    [
        ({"colour": "blue"}, "study.colour: unknown key; allowed:"),
        ({"seeds": "zero"}, "study.seeds: "),
        ({"methods": [{"name": "teleport"}]}, "unknown method 'teleport'"),
        ({"claims": ["seen-randum"]}, "unknown claim id 'seen-randum'"),
        ({"groups": [{"name": "g", "evaluate": ["4:0"]}]}, "maze size 4 is invalid"),
        ({"groups": [{"name": "g", "evaluate": ["13"]}]}, "is not SIZE:SEEDS"),
        (
            {"components": {"map-planner": {"config": "smoke", "changes": {"clip": "far"}}}},
            "clip: expected a number",
        ),
        (
            {"components": {"map-planner": {"config": "huge"}}},
            "unknown map-planner config 'huge'",
        ),
        ({"noise": [{"proportion": 0.1, "kind": "fog"}]}, "noise.0.kind"),
        ({"env": "water"}, "study.env"),
    ],
)
def test_bad_study_files_get_one_line_errors(tmp_path, capsys, change, message):
    doc = tiny_with(**change)
    path = write_study(tmp_path, doc)
    assert main(["study", "show", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert str(path) in err and message in err and len(err.splitlines()) == 1
    with pytest.raises(RoughnavError):
        resolve_study(path)


def test_bad_profiles_and_yaml(tmp_path, capsys):
    path = write_study(tmp_path, TINY)
    assert main(["study", "show", str(path), "--profile", "huge"]) == 2
    assert "unknown profile 'huge': use one of smoke" in capsys.readouterr().err
    broken = tmp_path / "broken.yaml"
    broken.write_text("study: [unclosed\n")
    assert main(["study", "show", str(broken)]) == 2
    assert "is not valid YAML" in capsys.readouterr().err
    assert main(["study", "run", "no-such-study"]) == 2
    assert "unknown study 'no-such-study'" in capsys.readouterr().err


# -- running -----------------------------------------------------------------------------------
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
    import shutil

    from roughnav.report.study import build_report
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
    from roughnav.report.study import build_report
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
    from roughnav.report.data import read_export
    from roughnav.report.study import build_report, report_from_export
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
    from roughnav.report.index import BLOCK_END, BLOCK_START
    from roughnav.report.study import build_report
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
    assert "[tiny](reports/tiny/smoke/tiny-success.md) (smoke) |" in front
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
    import shutil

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

    monkeypatch.setattr(tracking, "_client", Late)
    made = tracking.ensure_experiment(uri, "tiny", tmp_path)
    assert made == real(uri).get_experiment_by_name("tiny").experiment_id


# -- real MLflow server and real Dask cluster ----------------------------------------------------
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


@pytest.mark.slow
def test_a_real_mlflow_server_receives_the_runs_and_reports_as_the_embedded_store(
    tmp_path, monkeypatch
):
    from mlflow.tracking import MlflowClient

    from roughnav.report.study import build_report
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
def test_a_real_dask_cluster_gives_the_local_executors_results(tmp_path):
    port = _free_port()
    scheduler = subprocess.Popen(
        [_bin("dask"), "scheduler", "--host", "127.0.0.1", "--port", str(port),
         "--dashboard-address", ":0", "--no-show"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
    )  # fmt: skip
    worker = None
    try:
        _wait_for_port(port, scheduler, 60)
        address = f"tcp://127.0.0.1:{port}"
        worker = subprocess.Popen(
            [_bin("dask"), "worker", address, "--nworkers", "1", "--nthreads", "1",
             "--no-dashboard"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
        )  # fmt: skip
        path = write_study(tmp_path, TINY)
        study = resolve_study(path)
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
    finally:
        for proc in (worker, scheduler):
            if proc is not None:
                os.killpg(proc.pid, signal.SIGTERM)
                proc.wait(timeout=30)


# -- keys over what computed a result ---------------------------------------------------------
def _keys(study, fingerprint=None) -> dict[str, str]:
    from roughnav.pipeline.fingerprint import code_fingerprint

    units = expand(study, PIPELINE, fingerprint or code_fingerprint)
    return {u.name: u.key for u in units}


def _edited(*edited):
    from roughnav.pipeline.fingerprint import code_fingerprint

    def fingerprint(packages, run):
        digests = code_fingerprint(packages, run)
        for package in edited:
            if f"roughnav/{package}" in digests:
                digests[f"roughnav/{package}"] = "edited"
        return digests

    return fingerprint


def _edited_module(module):
    from roughnav.pipeline.fingerprint import code_fingerprint

    def fingerprint(packages, run):
        digests = code_fingerprint(packages, run)
        if module in digests:
            digests[module] = "edited"
        return digests

    return fingerprint


def test_adopting_a_code_edit_keeps_finished_units_and_records_what_it_accepted(finished, tmp_path):
    from roughnav.pipeline.adopt import adopt

    path, original, _ = finished
    shutil.copytree(original.root / "units", tmp_path / "ws" / "units")
    workspace = Workspace(tmp_path / "ws")
    study, edited = resolve_study(path), _edited("evaluation")
    before = {u.name: u.key for u in expand(study, PIPELINE)}
    # Accepting another package's edit adopts nothing and names the edit that blocks.
    wrong = adopt(study, PIPELINE, workspace, {"roughnav/report"}, fingerprint=edited)
    assert wrong and not any(a.adopted for a in wrong)
    assert all("code of roughnav/evaluation changed" in a.reasons for a in wrong)
    dry = adopt(study, PIPELINE, workspace, {"roughnav/evaluation"}, True, edited)
    assert all(a.adopted for a in dry) and len(dry) == 7  # six evaluations and the report
    units = expand(study, PIPELINE, edited)
    assert all(workspace.manifest(u) is None for u in units if u.stage == "evaluate")
    done = adopt(study, PIPELINE, workspace, {"roughnav/evaluation"}, fingerprint=edited)
    assert {a.unit for a in done if a.adopted} == {a.unit for a in dry}
    for unit in units:  # every unit is finished under the edited code's keys
        manifest = workspace.manifest(unit)
        old = original.manifest(next(u for u in expand(study, PIPELINE) if u.name == unit.name))
        assert manifest["metrics"] == old["metrics"] and manifest["key"] == unit.key
        if unit.stage in ("evaluate", "report"):
            assert manifest["adopted"]["from"] == before[unit.name] != unit.key
            assert manifest["adopted"]["accepted"] == ["code of roughnav/evaluation changed"]
            assert manifest["provenance"] == old["provenance"]  # who computed it, still
    assert adopt(study, PIPELINE, workspace, {"roughnav/evaluation"}, fingerprint=edited) == []
    # A config change is never adopted.
    fewer = resolve_study(
        write_study(
            tmp_path, tiny_with(evaluation={"distances": [1, 2], "n_tasks": 3, "budget": 10})
        )
    )
    blocked = adopt(fewer, PIPELINE, workspace, {"roughnav/evaluation"}, fingerprint=edited)
    assert blocked and not any(a.adopted for a in blocked if a.unit.startswith("evaluate"))
    assert any("config evaluation.n_tasks: 4 -> 3" in a.reasons for a in blocked)


def test_a_second_adoption_follows_the_keys_of_the_first(finished, tmp_path):
    from roughnav.pipeline.adopt import adopt

    path, original, _ = finished
    shutil.copytree(original.root / "units", tmp_path / "ws" / "units")
    workspace, study = Workspace(tmp_path / "ws"), resolve_study(path)
    first, second = _edited("baselines"), _edited("baselines", "planning")
    units = expand(study, PIPELINE)
    done = adopt(study, PIPELINE, workspace, {"roughnav/baselines"}, fingerprint=first)
    assert done and all(a.adopted for a in done)
    # As in a real workspace: the evaluations exist only under the adopted keys (computed
    # after the first adoption), and the original training manifests sort as the newest.
    for unit in units:
        if unit.stage in ("evaluate", "report"):
            shutil.rmtree(workspace.unit_dir(unit))
        elif unit.stage == "train":
            manifest_path = workspace.unit_dir(unit) / "unit.json"
            manifest = json.loads(manifest_path.read_text())
            manifest_path.write_text(json.dumps({**manifest, "finished": time.time() + 60}))
    accept = {"roughnav/baselines", "roughnav/planning"}
    again = adopt(study, PIPELINE, workspace, accept, fingerprint=second)
    assert all(a.adopted for a in again), [(a.unit, a.reasons) for a in again if not a.adopted]
    assert all(workspace.manifest(u) is not None for u in expand(study, PIPELINE, second))


def test_adopt_hands_a_killed_units_mid_run_state_on_to_its_new_key(tmp_path, capsys):
    from roughnav.pipeline.adopt import adopt
    from roughnav.pipeline.worker import unit_payload

    study_path = write_study(tmp_path, TINY)
    study, edited = resolve_study(study_path), _edited("baselines")
    workspace = Workspace(tmp_path / "ws")
    old = next(u for u in expand(study, PIPELINE) if u.stage == "train")
    new = next(u for u in expand(study, PIPELINE, edited) if u.name == old.name)
    assert new.key != old.key
    workspace.resume_path(old).parent.mkdir(parents=True)
    workspace.resume_path(old).write_bytes(b"mid-run state")
    workspace.write_resume_owner(old, unit_payload(old))
    assert unit_status(study, PIPELINE, workspace)["units"][old.name]["resume"]["bytes"] == 13
    assert main(["study", "status", str(study_path), "--workspace", str(workspace.root)]) == 0
    assert "mid-run state saved" in capsys.readouterr().out
    with workspace.claim(old.short):  # a run computes it now: the state is that run's
        assert main(["study", "status", str(study_path), "--workspace", str(workspace.root)]) == 0
    shown = capsys.readouterr().out
    assert "running: " in shown and ": its run rewrites it" in shown
    other = adopt(study, PIPELINE, workspace, {"roughnav/planning"}, fingerprint=edited)
    assert not any(a.resumed for a in other)  # the edit of baselines is not accepted
    with workspace.claim(old.short):  # its run goes on: the state stays where it writes it
        busy = adopt(study, PIPELINE, workspace, {"roughnav/baselines"}, fingerprint=edited)
    assert not any(a.resumed for a in busy) and workspace.resume_path(old).is_file()
    assert any(r.startswith("running now (pid ") for a in busy for r in a.reasons)
    done = adopt(study, PIPELINE, workspace, {"roughnav/baselines"}, fingerprint=edited)
    moved = [a for a in done if a.resumed]
    assert [(a.unit, a.old_key) for a in moved] == [(old.name, old.key)]
    assert moved[0].reasons == ["code of roughnav/baselines changed"]
    assert workspace.resume_path(new).read_bytes() == b"mid-run state"
    assert not workspace.resume_path(old).exists()
    assert [o["key"] for o in workspace.resume_owners()] == [new.key]


# -- workspace garbage collection -------------------------------------------------------------
def _edited_digest(*entries):
    """gc's view of this checkout after an edit of the named code ('roughnav/evaluation',
    a stage module)."""
    from roughnav.pipeline.gc import current_code_digest

    return lambda entry: "edited" if entry in entries else current_code_digest(entry)


def test_gc_removes_exactly_the_units_an_edit_leaves_unreachable(finished, tmp_path, capsys):
    from roughnav.pipeline.gc import collect, plan

    path, original, _ = finished
    shutil.copytree(original.root / "units", tmp_path / "ws" / "units")
    workspace, study = Workspace(tmp_path / "ws"), resolve_study(path)
    assert plan(workspace) == []  # every unit is this checkout's
    assert main(["workspace", "gc", "--workspace", str(workspace.root), "--yes"]) == 0
    assert "nothing to remove" in capsys.readouterr().out
    # After an edit of roughnav/evaluation, the units whose keys it changes are garbage.
    before, after = _keys(study), _keys(study, _edited("evaluation"))
    rekeyed = {name for name in before if before[name] != after[name]}
    assert {n.split("/")[0] for n in rekeyed} == {"evaluate", "report"}
    stale = plan(workspace, _edited_digest("roughnav/evaluation"))
    assert sorted(item.name for item in stale) == sorted(rekeyed)
    reasons = {item.name: item.reason for item in stale}
    assert all(reasons[n] == "code of roughnav/evaluation changed" for n in rekeyed if "eval" in n)
    # An edit of the train stage's module, which the evaluate stage does not declare, makes
    # the trainings garbage and, through their keys, the evaluations and report after them.
    stage = "roughnav.pipeline.stages.train"
    moved = _keys(study, _edited_module(stage))
    downstream = {name for name in before if before[name] != moved[name]}
    found = {item.name: item.reason for item in plan(workspace, _edited_digest(stage))}
    assert set(found) == downstream and any(n.startswith("evaluate/") for n in downstream)
    assert {n for n, r in found.items() if r == f"code of {stage} changed"} == {
        n for n in downstream if n.startswith("train/")
    }
    assert all(" is removed" in r for n, r in found.items() if not n.startswith("train/"))
    removed = collect(workspace, stale)
    assert len(removed) == len(stale) and not list(workspace.root.glob("units/*/.tmp-*"))
    # What stays is intact and cached; what went is computed again, and nothing else.
    summary = run_study(study, PIPELINE, workspace)
    assert {n for n, s in summary.statuses.items() if s == "computed"} == rekeyed
    assert {n for n, s in summary.statuses.items() if s == "cached"} == set(before) - rekeyed


def test_gc_after_adopt_keeps_the_adopted_units_and_frees_only_unshared_bytes(finished, tmp_path):
    from roughnav.pipeline.adopt import adopt
    from roughnav.pipeline.gc import collect, plan, size

    path, original, _ = finished
    shutil.copytree(original.root / "units", tmp_path / "ws" / "units")
    workspace, study, edited = (
        Workspace(tmp_path / "ws"),
        resolve_study(path),
        _edited("evaluation"),
    )
    adopted = adopt(study, PIPELINE, workspace, {"roughnav/evaluation"}, fingerprint=edited)
    assert sum(a.adopted for a in adopted) == 7
    stale = plan(workspace, _edited_digest("roughnav/evaluation"))
    assert {item.short for item in stale} == {a.old_key[:16] for a in adopted}
    heirs = {u.name: u.short for u in expand(study, PIPELINE, edited)}
    for item in stale:  # each names the unit that keeps its results
        assert item.reason.endswith(f"; adopted as {heirs[item.name]}, which stays")
    folders = [p for item in stale for p in item.paths]
    apparent = sum(f.stat().st_size for d in folders for f in d.rglob("*") if f.is_file())
    assert 0 < size(stale) < apparent  # the adopted units hard-link the old results
    collect(workspace, stale)
    assert adopt(study, PIPELINE, workspace, {"roughnav/evaluation"}, fingerprint=edited) == []
    assert all(workspace.manifest(u) for u in expand(study, PIPELINE, edited))


def test_gc_takes_stale_or_stored_mid_run_states_and_spares_claimed_or_unowned_ones(
    tmp_path, capsys
):
    from roughnav.pipeline.gc import collect, plan
    from roughnav.pipeline.worker import unit_payload

    study = resolve_study(write_study(tmp_path, TINY))
    workspace = Workspace(tmp_path / "ws")
    units = expand(study, PIPELINE)
    old = {u.name: u for u in expand(study, PIPELINE, _edited("baselines"))}
    stale = next(u for u in units if u.stage == "train")  # Map Planner's: baselines code
    current, unowned, stored, ancient = [u for u in units if u.stage == "evaluate"][:4]
    (workspace.root / "resume").mkdir(parents=True)
    for unit in (stale, current, unowned, stored):
        workspace.resume_path(unit).write_bytes(b"state")
    workspace.write_resume_owner(stale, unit_payload(old[stale.name]))  # older code's deps
    workspace.write_resume_owner(current, unit_payload(current))
    workspace.write_resume_owner(stored, unit_payload(stored))
    staging = workspace.staging_dir(stored)  # the unit was stored after its last state write
    workspace.commit(stored, staging, unit_payload(stored))
    # A unit whose numeric library differs from the installed one is stale too.
    payload = unit_payload(ancient)
    payload["deps"] = {**ancient.deps, "libraries": {**ancient.deps["libraries"], "torch": "0.1"}}
    workspace.commit(ancient, workspace.staging_dir(ancient), payload)
    report = next(u for u in units if u.stage == "report")  # its inputs name `ancient`
    workspace.resume_path(report).write_bytes(b"state")
    workspace.write_resume_owner(report, unit_payload(report))
    with workspace.claim(stale.short):  # a process computes it now: it stays
        assert {i.short for i in plan(workspace)} == {stored.short, ancient.short, report.short}
    found = {item.short: item for item in plan(workspace)}
    assert set(found) == {stale.short, stored.short, ancient.short, report.short}
    assert found[stale.short].reason == "code of roughnav/baselines changed"
    assert found[stored.short].reason == "its unit is stored"
    assert found[ancient.short].reason.startswith("torch 0.1 (installed: ")
    assert found[report.short].reason == f"its input {ancient.name} ({ancient.short}) is removed"
    code = main(["workspace", "gc", "--workspace", str(workspace.root), "--dry-run"])
    assert code == 0 and "would remove 1 units and 3 mid-run states" in capsys.readouterr().out
    assert main(["workspace", "gc", "--workspace", str(workspace.root), "--yes", "--json"]) == 0
    record = json.loads(capsys.readouterr().out)
    assert {r["short"] for r in record["removed"]} == set(found)
    assert sorted(p.name for p in (workspace.root / "resume").iterdir()) == sorted(
        [f"{current.short}.pt", f"{current.short}.json", f"{unowned.short}.pt"]
    )
    assert workspace.manifest(stored) and workspace.manifest(ancient) is None
    assert collect(workspace, plan(workspace)) == []


def test_gc_names_a_folder_that_is_not_a_workspace(tmp_path, capsys):
    assert main(["workspace", "gc", "--workspace", str(tmp_path / "none"), "--dry-run"]) == 2
    assert "no units/ folder there (not a workspace)" in capsys.readouterr().err


@pytest.mark.slow
def test_study_run_warns_of_a_mid_run_state_left_under_an_older_key(tmp_path, capsys):
    from roughnav.pipeline.adopt import stranded_states
    from roughnav.pipeline.worker import unit_payload

    study_path = write_study(tmp_path, TINY)
    study, workspace = resolve_study(study_path), Workspace(tmp_path / "ws")
    edited = expand(study, PIPELINE, _edited("baselines"))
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


class _Cut(Exception):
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


def test_adopt_names_an_unknown_package(finished, capsys):
    path, workspace, _ = finished
    code = main(["study", "adopt", str(path), "--workspace", str(workspace.root), "--code", "nope"])
    assert code != 0
    err = capsys.readouterr().err
    assert "--code 'nope': not a roughnav subpackage or module" in err and "learned" in err


def test_editing_a_declared_subpackage_rekeys_its_stages_and_their_consumers_only(tmp_path):

    doc = tiny_with(
        methods=[{"name": "our-oracle"}, {"name": "random"}],
        components={"controller": {"config": "quick"}, "cvae": {"config": "default"}},
        cvae_data={"views": 100, "mazes": ["5:0"], "held_out": ["5:1"]},
    )
    study = resolve_study(write_study(tmp_path, doc))
    base = _keys(study)

    after_report = _keys(study, _edited("report"))
    changed = {n for n in base if base[n] != after_report[n]}
    assert changed == {"report/tiny"}  # nothing upstream
    after_learned = _keys(study, _edited("learned"))
    changed = {n.split("/")[0] for n in base if base[n] != after_learned[n]}
    assert changed == {"collect", "train-cvae", "train", "evaluate", "report"}
    # The train stage declares planning (a retrieval relabel pool uses its index), not the
    # CVAE's stages before it; evaluation declares it too.
    after_planning = _keys(study, _edited("planning"))
    changed = {n.split("/")[0] for n in base if base[n] != after_planning[n]}
    assert changed == {"train", "evaluate", "report"}
    after_evaluation = _keys(study, _edited("evaluation"))
    changed = {n.split("/")[0] for n in base if base[n] != after_evaluation[n]}
    assert changed == {"evaluate", "report"}

    # Each stage function has a module of its own: editing the evaluate stage's code
    # recomputes evaluations (and reports), never the training before them.
    after_stage = _keys(study, _edited_module("roughnav.pipeline.stages.evaluate"))
    changed = {n.split("/")[0] for n in base if base[n] != after_stage[n]}
    assert changed == {"evaluate", "report"}
    after_stage = _keys(study, _edited_module("roughnav.pipeline.stages.train"))
    changed = {n.split("/")[0] for n in base if base[n] != after_stage[n]}
    assert changed == {"train", "evaluate", "report"}


def record_render(spec, inputs, out, **context):
    """A stage function for the test below: the world the worker set up around it."""
    from roughnav.sim import default_render_settings

    per_face = default_render_settings().wall_textures == "per-face"
    return {"outputs": {}, "metrics": {"per_face": float(per_face)}}


def test_a_studys_render_settings_key_its_units_and_are_the_world_its_stages_run_in(tmp_path):
    from roughnav.pipeline.worker import execute, unit_payload
    from roughnav.sim import default_render_settings

    doc = tiny_with(methods=[{"name": "random"}])
    plain = resolve_study(write_study(tmp_path, doc))
    doc["study"]["render"] = {"wall_textures": "per-face"}
    per_face = resolve_study(write_study(tmp_path, doc, "per-face.yaml"))
    assert plain.render["wall_textures"] == "theme"  # resolved: every field, defaults filled
    assert per_face.render == {**plain.render, "wall_textures": "per-face"}
    before, after = _keys(plain), _keys(per_face)
    assert before.keys() == after.keys() and all(before[n] != after[n] for n in before)
    for bad, match in (
        ({"wall_textures": "random"}, "wall_textures 'random': allowed are 'theme'"),
        ({"walls": "theme"}, "render: unknown key 'walls'"),
    ):
        with pytest.raises(RoughnavError, match=match):
            resolve_study(write_study(tmp_path, tiny_with(render=bad), "bad.yaml"))
    unit = next(u for u in expand(per_face, PIPELINE) if u.stage == "evaluate")
    job = {
        "unit": unit_payload(unit),
        "run": f"{__name__}:record_render",
        "workspace": str(tmp_path / "ws"),
        "inputs": {},
        "threads": 1,
    }
    done = execute(job)
    assert done["status"] == "computed", done
    assert done["manifest"]["metrics"]["per_face"] == 1.0
    assert default_render_settings().wall_textures == "theme"  # restored after the unit


def test_editing_a_maze_file_rekeys_its_evaluation(tmp_path):
    from roughnav.maze import generate_maze, write_dmlab

    maze_file = tmp_path / "m.txt"
    write_dmlab(generate_maze(7, 0), maze_file)
    doc = tiny_with(
        groups=[{"name": "g", "train": ["5:0"], "evaluate": [f"file:{maze_file}"]}],
        methods=[{"name": "random"}],
    )
    study = resolve_study(write_study(tmp_path, doc))
    before = _keys(study)
    write_dmlab(generate_maze(7, 1), maze_file)  # same path, other text
    after = _keys(study)
    assert {n for n in before if before[n] != after[n]} == {
        n for n in before if n.startswith(("evaluate/", "report/"))
    }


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
    from roughnav.report.study import build_report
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


def test_maze_style_paper_names_every_generated_maze_of_the_study_in_that_style(tmp_path):
    doc = tiny_with(maze_style="paper")
    doc["study"]["groups"] = [{"name": "g", "train": ["5:0"], "evaluate": ["5:1", "labmaze:5:2"]}]
    study = resolve_study(write_study(tmp_path, doc))
    (group,) = study.groups
    assert group.train == ["paper:5:0"] and group.evaluate == ["paper:5:1", "labmaze:5:2"]
    assert all(ref.startswith("paper:") for ref in study.cvae_data.mazes)
    from roughnav.pipeline.registry import cvae_maze_specs

    assert cvae_maze_specs(["paper:5:0", "7:1"]) == [(5, 0, "paper"), (7, 1)]  # CVAE's data
    with pytest.raises(RoughnavError, match="generated mazes"):
        cvae_maze_specs(["file:/nowhere.txt"])
    units = expand(study, PIPELINE)
    evaluate = [u for u in units if u.stage == "evaluate"]
    assert evaluate and all(u.spec["mazes"] == group.evaluate for u in evaluate)
    labmaze = expand(resolve_study(write_study(tmp_path, tiny_with(), "plain.yaml")), PIPELINE)
    assert not {u.key for u in units} & {u.key for u in labmaze if u.stage != "report"}
    bad = write_study(tmp_path, tiny_with(maze_style="rooms"), "bad.yaml")
    with pytest.raises(RoughnavError, match="maze_style"):
        resolve_study(bad)
    # A tune objective without its own mazes keeps its default (each group's evaluation).
    tuned = tiny_with(maze_style="paper")
    tuned["study"]["tune"] = {
        "space": {"map-planner.total_steps": {"type": "int", "low": 100, "high": 300}},
        "objective": {"kind": "navigation"},
    }
    assert resolve_study(write_study(tmp_path, tuned, "tuned.yaml")).tune.objective.mazes == []


def test_the_papers_studies_use_its_maze_style_and_its_navigator_in_paper():
    for name in ("seen", "unseen", "ablation", "imprecise_map", "larger_mazes", "continuous"):
        path = ROOT / "studies" / f"{name}.yaml"
        quick, paper = resolve_study(path, "quick"), resolve_study(path, "paper")
        assert quick.maze_style == paper.maze_style == "paper", name
        assert paper.navigator == "paper" and quick.navigator == "authors", name
        assert all(r.startswith("paper:") for g in paper.groups for r in g.evaluate), name
        if name != "continuous":  # improved: labelled beyond the paper, run on 3 seeds
            improved = resolve_study(path, "improved")
            assert "beyond the paper" in improved.title and len(improved.seeds) >= 3, name
            assert "BEYOND THE PAPER" in path.read_text(), name
            # improved's our-* retrieve their landmarks (the -z0 rows beside them decode at
            # z = 0); quick and paper decode them with the CVAE, z as the navigator says.
            ours = [
                m
                for m in improved.methods
                if (m.method or m.name) in ("our-oracle", "our-pred") and "-z0" not in m.name
            ]
            planned = [m for m in ours if m.options.get("planner") != "none"]
            assert planned and all(m.options["landmarks"] == "retrieval" for m in planned), name
            for m in improved.methods:
                if m.name.endswith("-z0"):
                    assert m.options["landmarks"] == "cvae" and m.options["landmark_z"] == "zero"
            for profile in (quick, paper):
                assert all("landmarks" not in m.options for m in profile.methods), name
    from roughnav.report.study import beyond_paper_note

    assert "Beyond the paper: the improved profile" in beyond_paper_note("improved, quick")
    assert beyond_paper_note("quick") is None and beyond_paper_note("-") is None


def test_the_studys_navigator_and_its_options_reach_the_planning_methods(tmp_path):
    from roughnav.pipeline.stages.evaluate import unit_method

    doc = tiny_with(navigator="paper", navigator_options={"retry_epsilon": 0.25})
    doc["study"]["methods"] = [
        {"name": "scripted"},
        {"name": "scripted-authors", "method": "scripted", "options": {"navigator": "authors"}},
        {"name": "random"},
    ]
    units = expand(resolve_study(write_study(tmp_path, doc)), PIPELINE)
    built = {
        u.spec["method"]["name"]: unit_method(u.spec, {}) for u in units if u.stage == "evaluate"
    }
    paper, authors = built["scripted"].navigator, built["scripted-authors"].navigator
    assert (paper.max_failures, paper.persist_deletions, paper.retry_epsilon) == (0, False, 0.25)
    assert (authors.max_failures, authors.persist_deletions) == (10, True)
    assert authors.retry_epsilon == 0.25  # the study's option, under the method's navigator
    bad = tiny_with(navigator_options={"epsilon": 0.1})
    with pytest.raises(RoughnavError, match="navigator_options: unknown key 'epsilon'"):
        resolve_study(write_study(tmp_path, bad, "bad.yaml"))
    bad = tiny_with(navigator="fast")
    with pytest.raises(RoughnavError, match="study.navigator: .*'paper' or 'authors'"):
        resolve_study(write_study(tmp_path, bad, "bad2.yaml"))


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


# -- noise realisations ------------------------------------------------------------------------
def test_noise_realisations_are_a_unit_each_and_the_first_draw_keeps_its_key(tmp_path):
    single = tiny_with(noise=[{"proportion": 0.1, "kind": "flip"}], methods=[{"name": "random"}])
    drawn = tiny_with(
        noise=[{"proportion": 0.1, "kind": "flip", "seed": [0, 3]}], methods=[{"name": "random"}]
    )
    one = _keys(resolve_study(write_study(tmp_path, single, "one.yaml")))
    two = _keys(resolve_study(write_study(tmp_path, drawn, "two.yaml")))
    evals = sorted(n for n in two if n.startswith("evaluate/"))
    assert evals == [
        "evaluate/random/g5/q0.1-flip-draw3/seed0",
        "evaluate/random/g5/q0.1-flip-draw3/seed1",
        "evaluate/random/g5/q0.1-flip/seed0",
        "evaluate/random/g5/q0.1-flip/seed1",
    ]
    # Listing more draws adds units; the draw a study evaluated before keeps its cache.
    assert two["evaluate/random/g5/q0.1-flip/seed0"] == one["evaluate/random/g5/q0.1-flip/seed0"]
    for bad, shown in (([], "[]"), ([1, 1], "[1, 1]")):
        doc = tiny_with(noise=[{"proportion": 0.1, "seed": bad}])
        path = write_study(tmp_path, doc, "bad.yaml")
        pattern = rf"noise\.0\.seed: .*distinct noise seeds.*{re.escape(shown)}"
        with pytest.raises(RoughnavError, match=pattern):
            resolve_study(path)


def test_a_studys_own_noise_kind_is_evaluated_and_keys_its_units(tmp_path, monkeypatch):
    (tmp_path / "study_noise.py").write_text(
        "from roughnav.plugins import noise_plugin\n"
        "from roughnav.roughmap import NOISE_FUNCTIONS\n\n\n"
        "@noise_plugin\n"
        "def again(grid, q, rng):\n"
        "    return NOISE_FUNCTIONS['flip'](grid, q, rng)  # the built-in kind, as a plug-in\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    doc = tiny_with(
        noise=[
            {"proportion": 0.0},
            *({"proportion": 0.5, "kind": k} for k in ("flip", "study_noise:again")),
        ],
        methods=[{"name": "scripted"}],
        seeds=[0],
    )
    study = resolve_study(write_study(tmp_path, doc))
    units = {u.name: u for u in expand(study, PIPELINE)}
    mine = [n for n in units if "study_noise" in n]
    assert mine == ["evaluate/scripted/g5/q0.5-study_noise:again/seed0"]
    assert "study_noise" in units[mine[0]].deps["code"]
    assert all("study_noise" not in u.deps["code"] for n, u in units.items() if n not in mine)
    workspace = Workspace(tmp_path / "ws")
    summary = run_study(study, PIPELINE, workspace, track=False, targets=("evaluate",))
    assert not summary.failed and summary.count("computed") == 3
    folder = tmp_path / "ws" / "units" / "evaluate"
    results = pd.concat(pd.read_parquet(p) for p in folder.glob("*/results.parquet"))
    columns = ["maze", "distance", "task", "success", "steps", "replans", "outcome"]
    runs = {
        (q, kind): rows[columns].sort_values(columns[:3]).reset_index(drop=True)
        for (q, kind), rows in results.groupby(["noise", "noise_kind"])
    }
    pd.testing.assert_frame_equal(runs[(0.5, "flip")], runs[(0.5, "study_noise:again")])
    assert not runs[(0.5, "flip")].equals(runs[(0.0, "flip")])  # the noise reached the map


@pytest.mark.slow
def test_a_study_with_two_noise_draws_pools_them_and_reports_each(tmp_path):
    from roughnav.report.study import build_report
    from roughnav.tracking import tracking_uri

    doc = tiny_with(
        noise=[{"proportion": 0.5, "kind": "flip", "seed": [0, 1]}],
        methods=[{"name": "scripted", "options": {"navigator": "paper"}}],
        groups=[{"name": "g9", "evaluate": ["9:0"]}],
        seeds=[0],
        evaluation={"distances": [4, 8], "n_tasks": 12, "budget": 40},
    )
    workspace = Workspace(tmp_path / "ws")
    summary = run_study(resolve_study(write_study(tmp_path, doc)), PIPELINE, workspace)
    assert not summary.failed
    report = build_report(tracking_uri(workspace.root), "tiny", tmp_path / "report")
    drawn = pd.read_csv(tmp_path / "report" / "tiny-realisations.csv")
    assert sorted(set(drawn.noise_seed)) == [0, 1]
    assert drawn["mean"].nunique() > 1  # the two draws of the map differ, and so do the results
    table = report["table"].set_index("distance")
    for d in (4, 8):
        per_draw = drawn[drawn.distance == d]["mean"]
        assert len(per_draw) == 2
        # One table row per distance: the draws pooled (equal task counts, so the mean of them).
        assert table.loc[d, "mean"] == pytest.approx(per_draw.mean())
    text = report["markdown"].read_text()
    assert "## Noise realisations" in text and "Noise realisations" in report["html"].read_text()


def test_code_digests_ignore_comments_docstrings_and_formatting(tmp_path):
    from roughnav.pipeline.fingerprint import package_digest

    def digest(root, source):  # the package "pkg" under its own root
        (tmp_path / root / "pkg").mkdir(parents=True)
        (tmp_path / root / "pkg" / "__init__.py").write_text(source)
        return package_digest("pkg", tmp_path / root)

    code = 'def f(x):\n    """Twice x."""\n    return 2 * x\n'
    base = digest("a", code)
    reworded = "# a comment\ndef f(x):  # inline\n    '''Double.'''\n\n    return 2*x\n"
    assert digest("b", '"""A module."""\n' + reworded) == base
    assert digest("c", code.replace("2 * x", "3 * x")) != base
    used = 'def f(x):\n    """Twice x."""\n    y = "Twice x."\n    return 2 * x\n'
    assert digest("d", used) != base  # a string the code uses is code
    assert digest("e", "def f(x:\n") != digest("f", "def f(x:\n  ")  # unparsable: the bytes


def test_what_changed_compares_a_unit_as_its_manifest_stores_it():
    from roughnav.pipeline.changes import what_changed
    from roughnav.pipeline.units import Unit

    deps = {"config": {"net_arch": (64,)}, "files": {}, "code": {}, "libraries": {}}
    unit = Unit("train", "train/x", {"sizes": (1, 2)}, (), "k", {**deps, "precision": None})
    stored = json.loads(json.dumps({"spec": unit.spec, "inputs": [], "deps": unit.deps}))
    assert what_changed(unit, stored, {}) == []  # a tuple is a list in JSON, not a change
    stored["deps"]["config"]["net_arch"] = [128]
    assert what_changed(unit, stored, {}) == ["config net_arch: [128] -> [64]"]


def test_what_changed_tags_each_line_with_its_kind_and_name():
    from roughnav.pipeline.changes import what_changed
    from roughnav.pipeline.units import Unit

    deps = {"config": {"lr": 1}, "files": {"m.txt": "a"}, "code": {"roughnav/sim": "x"}}
    unit = Unit("train", "train/x", {}, ("k2",), "k", {**deps, "libraries": {"torch": "2"}})
    stored = json.loads(json.dumps({"spec": {}, "inputs": [], "deps": unit.deps}))
    stored["deps"].update(config={"lr": 2}, files={"m.txt": "b"}, code={"roughnav/sim": "y"})
    stored["deps"]["libraries"] = {"torch": "1"}
    found = what_changed(unit, stored, {"k2": "train-cvae/default"})
    tags = [(c.kind, c.name) for c in found]
    assert tags == [
        ("config", "lr"),
        ("file", "m.txt"),
        ("code", "roughnav/sim"),
        ("library", "torch"),
        ("input", "train-cvae/default"),
    ]
    assert found[2] == "code of roughnav/sim changed" and json.dumps(found[2]) == json.dumps(
        "code of roughnav/sim changed"
    )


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
