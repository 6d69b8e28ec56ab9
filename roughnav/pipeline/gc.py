"""Workspace garbage collection: what no run of this checkout can use again, removed.

A unit is keyed by the code, library versions and inputs that computed it, so every code
edit or library upgrade leaves the units of the old key behind. ``plan`` finds, without
expanding any study (tuning trials and a user's own study files count as much as ours):

- units whose recorded code digests (``deps.code``) differ from this checkout's, or whose
  numeric libraries (``deps.libraries``) differ from those installed: no key of this checkout
  can be theirs again;
- units one of whose inputs is removed in the same pass (their key hashes that input's);
- mid-run states (``resume/KEY.pt`` and its owner record) that are stale in the same sense
  (their own code or libraries, or an input removed in the pass), or whose unit is stored;
- unit folders set aside as broken (``.broken-*``: an output or manifest that failed its
  check), and unit folders whose manifest is missing or unreadable.

A digest it cannot compute here (a user's module that does not import) keeps the unit, as
do a config this checkout's studies no longer name (another study or profile may) and a
unit whose claim is held (a process is computing or storing it). ``study adopt`` needs the
older units: adopt first, then collect. DVC's ``dvc gc`` does the same for its cache.
"""

from __future__ import annotations

import json
import os
import shutil
import uuid
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from roughnav.pipeline.fingerprint import library_versions, module_digest, package_digest
from roughnav.pipeline.workspace import MANIFEST, Workspace

#: The current digest of a ``deps.code`` entry ('roughnav/learned' or a module name), or
#: None where it cannot be computed here.
CodeDigest = Callable[[str], "str | None"]


@dataclass(frozen=True)
class Stale:
    """One thing the collection removes."""

    kind: str  # "unit", "resume" or "broken"
    stage: str
    name: str
    short: str
    reason: str
    paths: tuple[Path, ...]

    def as_dict(self) -> dict[str, Any]:
        """A JSON-ready record."""
        out = {k: getattr(self, k) for k in ("kind", "stage", "name", "short", "reason")}
        return out | {"paths": [str(p) for p in self.paths]}


def current_code_digest(entry: str) -> str | None:
    """This checkout's digest of a ``deps.code`` entry; 'gone' for a roughnav subpackage
    that no longer exists, None for a module that cannot be found from here."""
    if entry.startswith("roughnav/"):
        package = entry.partition("/")[2]
        if not (Path(__file__).resolve().parents[1] / package / "__init__.py").is_file():
            return "gone"
        return package_digest(package)
    try:
        digest = module_digest(entry)
    except (ImportError, ValueError):
        return None
    return None if digest == "unknown" else digest


def stale_reason(deps: dict[str, Any], code_digest: CodeDigest = current_code_digest) -> str | None:
    """Why a unit with these recorded deps can never be a cache hit here, or None."""
    for entry, digest in sorted((deps.get("code") or {}).items()):
        now = code_digest(entry)
        if now is not None and now != digest:
            return f"code of {entry} changed" if now != "gone" else f"{entry} is gone"
    installed = library_versions()
    for name, recorded in sorted((deps.get("libraries") or {}).items()):
        now = installed.get(name)
        if now is not None and now != recorded:
            return f"{name} {recorded} (installed: {now})"
    return None


def _manifests(workspace: Workspace) -> list[tuple[Path, dict[str, Any]]]:
    found = []
    for path in sorted((workspace.root / "units").glob(f"*/*/{MANIFEST}")):
        if path.parent.name.startswith("."):
            continue
        try:
            found.append((path.parent, _read_json(path)))
        except (OSError, ValueError):
            continue
    return found


def _unreadable(workspace: Workspace) -> list[Path]:
    """Unit folders whose manifest is missing or unreadable."""
    out = []
    for folder in sorted((workspace.root / "units").glob("*/*")):
        if folder.name.startswith(".") or not folder.is_dir():
            continue
        try:
            record = _read_json(folder / MANIFEST)
        except (OSError, ValueError):
            out.append(folder)
            continue
        if not isinstance(record, dict):
            out.append(folder)
    return out


def _read_json(path: Path) -> dict[str, Any]:
    return json.loads(path.read_text())


def plan(workspace: Workspace, code_digest: CodeDigest = current_code_digest) -> list[Stale]:
    """What a collection of ``workspace`` would remove, units before mid-run states."""
    manifests = _manifests(workspace)
    out: list[Stale] = []
    removed: dict[str, str] = {}  # full key -> name, of the units removed so far
    kept = []
    for folder, manifest in manifests:  # first the units stale by themselves
        reason = stale_reason(manifest.get("deps") or {}, code_digest)
        if reason is None:
            kept.append((folder, manifest))
            continue
        out.append(_unit(folder, manifest, reason))
        removed[manifest.get("key", "")] = manifest.get("name", folder.name)
    changed = True
    while changed:  # then their consumers, through as many stages as it takes
        changed = False
        for folder, manifest in list(kept):
            reason = _removed_input(manifest, removed)
            if reason is not None:
                out.append(_unit(folder, manifest, reason))
                removed[manifest.get("key", "")] = manifest.get("name", folder.name)
                kept.remove((folder, manifest))
                changed = True
    stored = {folder.name for folder, _ in kept}
    successor = {  # an older key's folder -> the folder of the unit that adopted it
        (m.get("adopted") or {}).get("from", "")[:16]: folder.name for folder, m in manifests
    }
    out = [_with_heir(item, successor, stored) for item in out]
    out.extend(_resume_states(workspace, stored, removed, code_digest))
    for folder in workspace.broken():  # set aside by a run or `study verify --repair`
        short = folder.name.split("-")[1]
        out.append(Stale("broken", folder.parent.name, folder.name, short, "broken", (folder,)))
    for folder in _unreadable(workspace):  # a manifest missing or unreadable: never reused
        out.append(
            Stale(
                "broken",
                folder.parent.name,
                folder.name,
                folder.name,
                "no readable manifest",
                (folder,),
            )
        )
    return [item for item in out if workspace.claim_holder(item.short) is None]


def _removed_input(record: dict[str, Any], removed: dict[str, str]) -> str | None:
    """Why a unit (or a mid-run state's owner) goes with an input removed in this pass."""
    gone = [k for k in record.get("inputs", []) if k in removed]
    return f"its input {removed[gone[0]]} ({gone[0][:16]}) is removed" if gone else None


def _with_heir(item: Stale, successor: dict[str, str], kept: set[str]) -> Stale:
    """The item, its reason naming the kept unit that adopted it, through a chain of
    adoptions (its results stay there)."""
    short, seen = item.short, set()
    while short in successor and short not in seen:
        seen.add(short)
        short = successor[short]
        if short in kept:
            return replace(item, reason=f"{item.reason}; adopted as {short}, which stays")
    return item


def _unit(folder: Path, manifest: dict[str, Any], reason: str) -> Stale:
    name = manifest.get("name", folder.name)
    return Stale("unit", folder.parent.name, name, folder.name, reason, (folder,))


def _resume_states(
    workspace: Workspace, stored: set[str], removed: dict[str, str], code_digest: CodeDigest
) -> list[Stale]:
    folder = workspace.root / "resume"
    shorts = sorted({p.stem for p in folder.glob("*.pt")} | {p.stem for p in folder.glob("*.json")})
    out = []
    for short in shorts:
        state, owner_path = folder / f"{short}.pt", folder / f"{short}.json"
        try:
            owner = _read_json(owner_path) if owner_path.is_file() else None
        except (OSError, ValueError):
            owner = None
        if short in stored:
            reason = "its unit is stored"
        elif owner is not None:
            deps = owner.get("deps") or {}
            reason = stale_reason(deps, code_digest) or _removed_input(owner, removed)
        else:
            reason = None  # no owner record: whose it is cannot be told, so it stays
        if reason is None:
            continue
        owner = owner or {}
        paths = tuple(p for p in (state, owner_path) if p.exists())
        name = owner.get("name", short)
        out.append(Stale("resume", owner.get("stage", "?"), name, short, reason, paths))
    return out


def size(items: list[Stale]) -> int:
    """Bytes the removal frees: a file hard-linked from a kept folder (an adopted unit's)
    frees nothing."""
    seen: dict[tuple[int, int], list[int]] = {}  # inode -> [links, occurrences, size]
    for item in items:
        for path in item.paths:
            files = [path] if path.is_file() else [p for p in path.rglob("*") if p.is_file()]
            for file in files:
                st = file.stat()
                entry = seen.setdefault((st.st_dev, st.st_ino), [st.st_nlink, 0, st.st_size])
                entry[1] += 1
    return sum(size for links, count, size in seen.values() if count >= links)


def collect(workspace: Workspace, items: list[Stale]) -> list[Stale]:
    """Remove what ``plan`` found (under each one's claim, skipping any held meanwhile);
    what was removed. A unit folder leaves in one rename, so no reader sees half of it."""
    done = []
    for item in items:
        with workspace.claim(item.short, wait=False) as free:
            if not free:
                continue
            for path in item.paths:
                if path.is_dir():  # sweep() removes the renamed folder if this is cut short
                    hidden = path.with_name(f".tmp-{item.short}-gc-{uuid.uuid4().hex[:8]}")
                    os.rename(path, hidden)
                    shutil.rmtree(hidden, ignore_errors=True)
                else:
                    path.unlink(missing_ok=True)
            done.append(item)
    workspace.sweep()
    return done
