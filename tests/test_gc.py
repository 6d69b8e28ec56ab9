"""Workspace garbage collection."""

import json
import shutil

from helpers import (
    PIPELINE,
    TINY,
    edited_module,
    edited_packages,
    unit_keys,
    write_study,
)

from roughnav.cli import main
from roughnav.pipeline import (
    Workspace,
    expand,
    resolve_study,
    run_study,
)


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
    before, after = unit_keys(study), unit_keys(study, edited_packages("evaluation"))
    rekeyed = {name for name in before if before[name] != after[name]}
    assert {n.split("/")[0] for n in rekeyed} == {"evaluate", "report"}
    stale = plan(workspace, _edited_digest("roughnav/evaluation"))
    assert sorted(item.name for item in stale) == sorted(rekeyed)
    reasons = {item.name: item.reason for item in stale}
    assert all(reasons[n] == "code of roughnav/evaluation changed" for n in rekeyed if "eval" in n)
    # An edit of the train stage's module, which the evaluate stage does not declare, makes
    # the trainings garbage and, through their keys, the evaluations and report after them.
    stage = "roughnav.pipeline.stages.train"
    moved = unit_keys(study, edited_module(stage))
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
        edited_packages("evaluation"),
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
    old = {u.name: u for u in expand(study, PIPELINE, edited_packages("baselines"))}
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
