"""Unit keys over what computed a result: code, configs, files, adoption of code edits."""

import json
import shutil
import time

import pytest
from helpers import (
    PIPELINE,
    TINY,
    edited_module,
    edited_packages,
    tiny_with,
    unit_keys,
    write_study,
)

from roughnav.cli import main
from roughnav.errors import RoughnavError
from roughnav.pipeline import (
    Workspace,
    expand,
    resolve_study,
    unit_status,
)


def test_adopting_a_code_edit_keeps_finished_units_and_records_what_it_accepted(finished, tmp_path):
    from roughnav.pipeline.adopt import adopt

    path, original, _ = finished
    shutil.copytree(original.root / "units", tmp_path / "ws" / "units")
    workspace = Workspace(tmp_path / "ws")
    study, edited = resolve_study(path), edited_packages("evaluation")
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


def test_a_unit_written_another_way_to_the_same_config_is_adopted(finished, tmp_path):
    from roughnav.pipeline.adopt import adopt

    path, original, _ = finished
    shutil.copytree(original.root / "units", tmp_path / "ws" / "units")
    workspace = Workspace(tmp_path / "ws")
    # As a tuning trial writes a study's default value out: the same config, one unit.
    planner = {"name": "map-planner", "options": {"n_landmarks": 8}}
    planner["train"] = {"map-planner": {"batch_size": 64}}  # the smoke config's own value
    methods = [{"name": "random"}, {"name": "scripted"}, planner]
    spelled = resolve_study(write_study(tmp_path, tiny_with(methods=methods)))
    ours, theirs = unit_keys(spelled), unit_keys(resolve_study(path))
    assert {n: k for n, k in ours.items() if n.startswith("train/")} == {
        n: k for n, k in theirs.items() if n.startswith("train/")
    }
    edited = edited_packages("baselines")
    done = adopt(spelled, PIPELINE, workspace, {"roughnav/baselines"}, fingerprint=edited)
    trained = [a for a in done if a.unit.startswith("train/")]
    assert trained and all(a.adopted for a in trained), [(a.unit, a.reasons) for a in trained]


def test_a_second_adoption_follows_the_keys_of_the_first(finished, tmp_path):
    from roughnav.pipeline.adopt import adopt

    path, original, _ = finished
    shutil.copytree(original.root / "units", tmp_path / "ws" / "units")
    workspace, study = Workspace(tmp_path / "ws"), resolve_study(path)
    first, second = edited_packages("baselines"), edited_packages("baselines", "planning")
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
    study, edited = resolve_study(study_path), edited_packages("baselines")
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
    base = unit_keys(study)

    after_report = unit_keys(study, edited_packages("report"))
    changed = {n for n in base if base[n] != after_report[n]}
    assert changed == {"report/tiny"}  # nothing upstream
    after_learned = unit_keys(study, edited_packages("learned"))
    changed = {n.split("/")[0] for n in base if base[n] != after_learned[n]}
    assert changed == {"collect", "train-cvae", "train", "evaluate", "report"}
    # The train stage declares planning (a retrieval relabel pool uses its index), not the
    # CVAE's stages before it; evaluation declares it too.
    after_planning = unit_keys(study, edited_packages("planning"))
    changed = {n.split("/")[0] for n in base if base[n] != after_planning[n]}
    assert changed == {"train", "evaluate", "report"}
    after_evaluation = unit_keys(study, edited_packages("evaluation"))
    changed = {n.split("/")[0] for n in base if base[n] != after_evaluation[n]}
    assert changed == {"evaluate", "report"}

    # Each stage function has a module of its own: editing the evaluate stage's code
    # recomputes evaluations (and reports), never the training before them.
    after_stage = unit_keys(study, edited_module("roughnav.pipeline.stages.evaluate"))
    changed = {n.split("/")[0] for n in base if base[n] != after_stage[n]}
    assert changed == {"evaluate", "report"}
    after_stage = unit_keys(study, edited_module("roughnav.pipeline.stages.train"))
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
    before, after = unit_keys(plain), unit_keys(per_face)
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
    before = unit_keys(study)
    write_dmlab(generate_maze(7, 1), maze_file)  # same path, other text
    after = unit_keys(study)
    assert {n for n in before if before[n] != after[n]} == {
        n for n in before if n.startswith(("evaluate/", "report/"))
    }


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
