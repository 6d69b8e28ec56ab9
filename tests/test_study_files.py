"""Study files: validation, profiles, threads, one-line errors."""

import os
import subprocess
import sys

import pytest
from helpers import (
    PIPELINE,
    ROOT,
    TINY,
    tiny_with,
    write_study,
)

from roughnav.cli import main
from roughnav.errors import RoughnavError
from roughnav.pipeline import (
    Workspace,
    expand,
    resolve_study,
    study_profiles,
    unit_counts,
)

STUDIES = sorted((ROOT / "studies").glob("*.yaml"))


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


@pytest.mark.skipif(
    not os.environ.get("PYTEST_XDIST_WORKER") or not hasattr(os, "sched_setaffinity"),
    reason="only xdist workers are pinned to a share of the cores",
)
def test_a_test_worker_runs_as_many_torch_threads_as_its_share_of_the_cores():
    import torch

    # More threads than cores make torch's threads spin against each other.
    assert torch.get_num_threads() == len(os.sched_getaffinity(0))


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
    from roughnav.report.build import beyond_paper_note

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


def test_every_named_config_is_an_instance_of_its_components_config_class():
    from roughnav.pipeline.registry import COMPONENT_CONFIGS, CONFIG_CLASSES

    assert set(CONFIG_CLASSES) == set(COMPONENT_CONFIGS)
    for component, configs in COMPONENT_CONFIGS.items():
        for name, config in configs.items():
            assert type(config) is CONFIG_CLASSES[component], (component, name)
