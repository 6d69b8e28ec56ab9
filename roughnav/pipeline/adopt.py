"""Adopting finished units across a code change that leaves their numbers alone.

A unit's key hashes the code of the subpackages its stage declares, so any edit there (a new
resume feature, a faster path giving the same bits) makes every unit of that stage pending.
Where the user knows the edit changes no number, ``roughnav study adopt --code PKG`` stores
each finished unit again under its new key: DVC's ``dvc commit`` and Snakemake's
``--rerun-triggers`` without ``code``. Only units whose sole differences are code digests of
the named packages (or modules), and whose inputs are finished or adopted themselves, are
adopted; config, input files, libraries and precision must all match. The copy (hard links)
keeps the original manifest's provenance and adds an ``adopted`` record: the old key, the
differences accepted and the commit that accepted them. ``roughnav study status`` names them.
"""

from __future__ import annotations

import os
import shutil
import time
from dataclasses import dataclass, field
from typing import Any

from roughnav.errors import RoughnavError
from roughnav.pipeline.changes import Change, as_stored, what_changed
from roughnav.pipeline.fingerprint import code_fingerprint, git_state, subpackages
from roughnav.pipeline.graph import Pipeline
from roughnav.pipeline.schema import Study
from roughnav.pipeline.units import Fingerprint, Unit, expand
from roughnav.pipeline.workspace import MANIFEST, Workspace, inputs_match


@dataclass
class Adoption:
    """What ``adopt`` did with one unfinished unit."""

    unit: str
    adopted: bool
    old_key: str | None = None
    reasons: list[str] = field(default_factory=list)
    """The differences accepted (adopted) or the ones that block it (left pending)."""
    resumed: bool = False
    """A pending unit whose mid-run state (``resume/``) was handed on to its new key."""


def code_names(packages: tuple[str, ...], modules: tuple[str, ...] = ()) -> set[str]:
    """The fingerprint names of roughnav subpackages (``learned``) and modules (dotted)."""
    known = subpackages()
    names = set()
    for package in packages:
        name = package.removeprefix("roughnav/").removeprefix("roughnav.")
        if "." in name:
            names.add(f"roughnav.{name}")  # a stage function's module
        elif name in known:
            names.add(f"roughnav/{name}")
        else:
            allowed = ", ".join(known)
            raise RoughnavError(
                f"--code {package!r}: not a roughnav subpackage or module (use one of {allowed}, "
                "or a dotted module such as roughnav.pipeline.stages.train)"
            )
    return names | set(modules)


def _mapped_spec(spec: Any, mapping: dict[str, str]) -> Any:
    if isinstance(spec, dict):
        return {k: _mapped_spec(v, mapping) for k, v in spec.items()}
    if isinstance(spec, list):
        return [_mapped_spec(v, mapping) for v in spec]
    return mapping.get(spec, spec) if isinstance(spec, str) else spec


def _blocking(
    unit: Unit, old: dict[str, Any], mapping: dict[str, str], names: dict[str, str], accepted
) -> tuple[list[str], list[str]]:
    """(accepted differences, blocking ones) between a unit and an older manifest."""
    reasons = what_changed(unit, old, names)
    code = [r for r in reasons if r.kind == "code" and r.name in accepted]
    other: list[str] = [r for r in reasons if r not in code and r.kind != "input"]
    old_inputs = {mapping.get(k, k) for k in old.get("inputs", [])}
    if old_inputs != set(unit.inputs):
        other.append("an input is not finished under its current key (adopt or run it first)")
    # A stage with a resolved config is keyed by it, not by how its changes were written (a
    # tuning trial's p = 0.5 and a study's default 0.5 are one unit): only the config counts.
    keyed_by_spec = "config" not in unit.deps
    spec_changed = _mapped_spec(old.get("spec"), mapping) != as_stored(unit.spec)
    if keyed_by_spec and spec_changed and not other:
        other.append("spec changed")
    return code, other


def adopt(
    study: Study,
    pipeline: Pipeline,
    workspace: Workspace,
    accept: set[str],
    dry_run: bool = False,
    fingerprint: Fingerprint = code_fingerprint,
) -> list[Adoption]:
    """Store again, under their current keys, the finished units that differ from the study's
    units only in the accepted code digests; what happened to each unfinished unit.

    ``fingerprint`` as ``expand`` takes it (injectable for tests)."""
    units = expand(study, pipeline, fingerprint)
    names = {u.key: u.name for u in units}
    mapping: dict[str, str] = {}  # an older key -> the current key of the same work
    out: list[Adoption] = []
    older: dict[str, list[dict[str, Any]]] = {}
    owners = workspace.resume_owners()
    for unit in units:  # inputs before consumers
        manifest = workspace.manifest(unit)
        if unit.stage not in older:
            older[unit.stage] = workspace.manifests(unit.stage)[::-1]  # newest first
        candidates = [m for m in older[unit.stage] if m.get("name") == unit.name]
        if manifest is not None:
            for key in _same_work(manifest, candidates):
                mapping[key] = unit.key
            continue
        best = None
        for old in candidates:
            code, other = _blocking(unit, old, mapping, names, accept)
            if not other:
                best = (old, code)
                break
        if best is None:
            moved = _hand_on_resume(workspace, unit, owners, mapping, names, accept, dry_run)
            if moved is not None:
                out.append(moved)
            elif candidates:
                _, other = _blocking(unit, candidates[0], mapping, names, accept)
                out.append(Adoption(unit.name, False, candidates[0].get("key"), other))
            else:
                out.append(Adoption(unit.name, False, reasons=["never computed"]))
            continue
        old, code = best
        for key in _same_work(old, candidates):  # consumers may name any key of the chain
            mapping[key] = unit.key
        if not dry_run:
            _store(workspace, unit, old, code)
        out.append(Adoption(unit.name, True, old["key"], code))
    return out


@dataclass(frozen=True)
class Stranded:
    """A killed run's mid-run state of a unit, saved under an older key of it."""

    unit: str
    old_key: str
    saved: float
    """When the state was last written (seconds since the epoch)."""
    reasons: list[Change]
    """What differs between the unit and the state's owner record."""

    def code(self) -> list[str]:
        """The ``--code`` names of the code differences ('roughmap', a module name)."""
        return [r.name.removeprefix("roughnav/") for r in self.reasons if r.kind == "code"]


def stranded_states(workspace: Workspace, units: list[Unit]) -> list[Stranded]:
    """Of a study's units (``expand``), the unfinished ones that hold no mid-run state under
    their key while one of the same unit waits under an older key (a code edit since the run
    was killed): a run would start them over, where ``study adopt`` may hand the state on.
    States another process still writes (their claim is held) are not stranded."""
    names = {u.key: u.name for u in units}
    by_name = {u.name: u for u in units}
    out = []
    for owner in workspace.resume_owners():
        unit = by_name.get(owner.get("name", ""))
        if unit is None or owner.get("key") == unit.key or "key" not in owner:
            continue
        if workspace.manifest(unit) is not None or workspace.resume_path(unit).is_file():
            continue
        if workspace.claim_holder(owner["key"][:16]) is not None:
            continue
        old = Unit(unit.stage, unit.name, owner.get("spec", {}), (), owner["key"])
        saved = workspace.resume_path(old).stat().st_mtime
        out.append(Stranded(unit.name, owner["key"], saved, what_changed(unit, owner, names)))
    return out


def _same_work(manifest: dict[str, Any], candidates: list[dict[str, Any]]) -> set[str]:
    """The keys joined to a manifest's by earlier adoptions (``adopted.from`` links, both
    ways, through every manifest of the unit's name): one piece of work under several keys.

    A consumer computed after one adoption names the adopted key, an older one the original
    key; the next adoption must map both to the current key."""
    links: dict[str, set[str]] = {}
    for m in [manifest, *candidates]:
        source = (m.get("adopted") or {}).get("from")
        if source:
            links.setdefault(m["key"], set()).add(source)
            links.setdefault(source, set()).add(m["key"])
    found, frontier = {manifest["key"]}, [manifest["key"]]
    while frontier:
        for key in links.get(frontier.pop(), ()):
            if key not in found:
                found.add(key)
                frontier.append(key)
    return found


def _hand_on_resume(
    workspace: Workspace,
    unit: Unit,
    owners: list[dict[str, Any]],
    mapping: dict[str, str],
    names: dict[str, str],
    accept: set[str],
    dry_run: bool,
) -> Adoption | None:
    """Move a killed run's mid-run state of the same unit under an older key to the unit's
    key, where only accepted code differs (the state's own check still guards its config)."""
    if workspace.resume_path(unit).is_file():
        return None
    for owner in owners:
        if owner.get("name") != unit.name or owner.get("key") == unit.key:
            continue
        code, other = _blocking(unit, owner, mapping, names, accept)
        if other:
            continue
        holder = workspace.claim_holder(owner["key"][:16])
        if holder is not None:  # its run goes on and keeps writing the state: leave it
            where = f"pid {holder.get('pid', '?')} on {holder.get('host', '?')}"
            return Adoption(unit.name, False, owner["key"], [f"running now ({where})"])
        if not dry_run:
            old = Unit(unit.stage, unit.name, owner["spec"], (), owner["key"])
            os.replace(workspace.resume_path(old), workspace.resume_path(unit))
            workspace.write_resume_owner(
                unit,
                {"name": unit.name, "key": unit.key, "stage": unit.stage, "spec": unit.spec}
                | {"inputs": list(unit.inputs), "deps": unit.deps},
            )
            workspace.clear_resume(old)
        return Adoption(unit.name, False, owner["key"], code, resumed=True)
    return None


def _store(workspace: Workspace, unit: Unit, old: dict[str, Any], accepted: list[str]) -> None:
    source = workspace.root / "units" / unit.stage / old["key"][:16]
    staging = workspace.staging_dir(unit)
    try:
        for path in source.iterdir():
            if path.name == MANIFEST:
                continue
            target = staging / path.name
            if path.is_dir():
                shutil.copytree(path, target, copy_function=_link_or_copy)
            else:
                _link_or_copy(path, target)
        manifest = {
            **old,
            "key": unit.key,
            "spec": unit.spec,
            "inputs": list(unit.inputs),
            # every input, where the older unit had every one; else none (recomputed)
            "inputs_present": list(unit.inputs) if inputs_match(old, old["inputs"]) else [],
            "deps": unit.deps,
            "adopted": {
                "from": old["key"],
                "accepted": accepted,
                "commit": git_state()["git_commit"],
                "time": time.time(),
            },
        }
        workspace.commit(unit, staging, manifest)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise


def _link_or_copy(source: Any, target: Any) -> Any:
    try:
        os.link(source, target)
    except OSError:  # another file system, or links refused
        shutil.copy2(source, target)
    return target
