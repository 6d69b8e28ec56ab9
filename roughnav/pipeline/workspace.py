"""The workspace: finished units, failures and run records, all written atomically.

Layout (``--workspace``, ``$ROUGHNAV_WORKSPACE`` or ``./workspace``)::

    units/<stage>/<key16>/unit.json   the manifest, written last; the folder appears by rename
    units/<stage>/.tmp-<key16>-...    in flight (removed on failure; swept as runs start, end)
    units/<stage>/.broken-<key16>-... a unit that failed its check, moved aside (``workspace gc``)
    claims/<key16>.lock               held (flock) by the process computing the unit
    resume/<key16>.pt, .json          a long unit's mid-run state and whose it is
    failures/<key16>.json             the traceback of a failed unit
    runs/<study>/<profile>.json       per-unit status of the latest invocation
    mlflow.db, mlartifacts/           the embedded MLflow store (default tracking)
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import platform
import shutil
import sys
import time
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from roughnav.errors import RoughnavError
from roughnav.pipeline.fingerprint import file_digest
from roughnav.pipeline.units import Unit
from roughnav.storage import atomic_write_text

MANIFEST = "unit.json"
#: Output files up to this size are digested on every reuse; larger ones are checked by size
#: (``roughnav study verify`` digests every file).
SMALL_DIGEST = 16 * 2**20


def output_records(folder: Path) -> dict[str, dict[str, Any]]:
    """Every file of a unit folder but its manifest: relative path -> {bytes, sha256}."""
    out = {}
    for path in sorted(p for p in folder.rglob("*") if p.is_file()):
        name = path.relative_to(folder).as_posix()
        if name != MANIFEST:
            out[name] = {"bytes": path.stat().st_size, "sha256": file_digest(path)}
    return out


def check_folder(
    folder: Path, key: str | None = None, full: bool = False
) -> tuple[dict[str, Any] | None, str | None]:
    """(manifest, problem) of a unit folder: (None, None) when there is no folder; a problem
    when the manifest is missing or unreadable, names another key, or its outputs differ from
    what it records (every file's size; the digest of files up to ``SMALL_DIGEST``, or of all
    with ``full``)."""
    if not folder.is_dir():
        return None, None
    path = folder / MANIFEST
    try:
        manifest = json.loads(path.read_text())
    except FileNotFoundError:
        return None, f"{MANIFEST} is missing"
    except (OSError, ValueError) as error:
        return None, f"{MANIFEST} is unreadable ({type(error).__name__})"
    if not isinstance(manifest, dict):
        return None, f"{MANIFEST} is not a JSON object"
    if key is not None and manifest.get("key") != key:
        return None, f"{MANIFEST} names another key ({str(manifest.get('key'))[:16]})"
    files = manifest.get("files")
    if not isinstance(files, dict):
        return None, f"{MANIFEST} records no output sizes or digests"
    for name, record in sorted(files.items()):
        target = folder / name
        if not target.is_file():
            return None, f"{name} is missing"
        size = target.stat().st_size
        if size != record.get("bytes"):
            return None, f"{name} is {size} bytes, its manifest says {record.get('bytes')}"
        if (full or size <= SMALL_DIGEST) and file_digest(target) != record.get("sha256"):
            return None, f"{name} does not match its recorded sha256"
    return manifest, None


def inputs_match(manifest: dict[str, Any], present: list[str]) -> bool:
    """Whether a stored unit was computed from exactly the inputs finished now (a stage that
    tolerates failed inputs records which it had: ``inputs_present``)."""
    had = manifest.get("inputs_present", manifest.get("inputs", []))
    return sorted(had) == sorted(present)


def _warn(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def default_workspace() -> Path:
    """$ROUGHNAV_WORKSPACE, else ./workspace."""
    return Path(os.environ.get("ROUGHNAV_WORKSPACE", "workspace")).resolve()


class Workspace:
    """Where units, failures and run records live."""

    def __init__(
        self,
        root: str | os.PathLike[str] | None = None,
        warn: Callable[[str], None] = _warn,
    ) -> None:
        self.root = Path(root).resolve() if root is not None else default_workspace()
        self.warn = warn
        """Hears one line for each broken unit moved aside (default: standard error)."""

    def unit_dir(self, unit: Unit) -> Path:
        """The folder of a finished unit."""
        return self.root / "units" / unit.stage / unit.short

    def check(self, unit: Unit, full: bool = False) -> tuple[dict[str, Any] | None, str | None]:
        """(manifest, problem) of a unit's folder, changing nothing (``check_folder``)."""
        return check_folder(self.unit_dir(unit), unit.key, full)

    def manifest(self, unit: Unit) -> dict[str, Any] | None:
        """The manifest of a finished unit whose outputs pass their check, or None.

        A folder that fails it (a truncated or deleted output, a corrupt or missing manifest)
        is moved aside with one line saying why, so the unit is computed again: a result
        that cannot be verified is never reused."""
        manifest, problem = self.check(unit)
        if problem is not None:
            self.set_aside(self.unit_dir(unit), f"{unit.name}: {problem}")
        return manifest

    def reusable(self, unit: Unit, present: list[str]) -> tuple[dict[str, Any] | None, bool]:
        """(manifest, stale) of a stored unit: its manifest when its outputs pass their check
        and it was computed from exactly the inputs finished now (``present``), else None;
        ``stale`` when it is stored but from other inputs (a report built while an input had
        failed), so the caller removes it and computes it again."""
        manifest = self.manifest(unit)
        if manifest is None:
            return None, False
        if not inputs_match(manifest, present):
            return None, True
        return manifest, False

    def remove_unit(self, unit: Unit, why: str) -> None:
        """Remove a stored unit: one rename (it stops counting as finished at once), then the
        files (``sweep`` removes them if this is cut short)."""
        folder = self.unit_dir(unit)
        if folder.exists():
            doomed = folder.with_name(f".tmp-{unit.short}-{why}-{os.getpid()}")
            os.rename(folder, doomed)
            shutil.rmtree(doomed, ignore_errors=True)

    def set_aside(self, folder: Path, why: str) -> Path | None:
        """Move a broken unit folder to ``.broken-*`` beside it (one rename); where it went."""
        target = folder.with_name(f".broken-{folder.name}-{uuid.uuid4().hex[:8]}")
        try:
            os.rename(folder, target)
        except FileNotFoundError:  # another process moved it first
            return None
        self.warn(f"roughnav: {why}; moved aside to {target.relative_to(self.root)}, recomputing")
        return target

    def verify(self, repair: bool = False) -> tuple[int, list[tuple[Path, str]]]:
        """Check every stored unit against its manifest, digesting every file: (units checked,
        [(folder, problem)]); with ``repair`` each broken folder is set aside, so the next run
        computes it again."""
        checked, broken = 0, []
        for folder in sorted((self.root / "units").glob("*/*")):
            if folder.name.startswith(".") or not folder.is_dir():
                continue
            checked += 1
            manifest, problem = check_folder(folder, full=True)
            if manifest is not None and str(manifest.get("key", ""))[:16] != folder.name:
                problem = f"{MANIFEST} names another key ({str(manifest.get('key'))[:16]})"
            if problem is not None:
                broken.append((folder, problem))
                if repair:
                    self.set_aside(folder, f"{folder.parent.name}/{folder.name}: {problem}")
        return checked, broken

    def broken(self) -> list[Path]:
        """Folders set aside as broken (``workspace gc`` removes them)."""
        return sorted((self.root / "units").glob("*/.broken-*"))

    def manifests(self, stage: str) -> list[dict[str, Any]]:
        """Every finished unit's manifest of a stage (any key), oldest first."""
        found = []
        for path in (self.root / "units" / stage).glob(f"*/{MANIFEST}"):
            try:
                found.append(json.loads(path.read_text()))
            except (OSError, ValueError):
                continue
        return sorted(found, key=lambda m: m.get("finished", 0))

    def staging_dir(self, unit: Unit) -> Path:
        """A fresh private folder to build a unit in."""
        path = (
            self.root
            / "units"
            / unit.stage
            / f".tmp-{unit.short}-{os.getpid()}-{uuid.uuid4().hex[:8]}"
        )
        path.mkdir(parents=True)
        return path

    def commit(self, unit: Unit, staging: Path, manifest: dict[str, Any]) -> Path:
        """Record every output's size and digest in the manifest, write it, then move the
        folder into place in one rename."""
        manifest = {**manifest, "files": output_records(staging)}
        atomic_write_text(staging / MANIFEST, json.dumps(manifest, indent=1, default=str))
        final = self.unit_dir(unit)
        for _ in range(2):
            try:
                os.rename(staging, final)
                break
            except OSError:
                if self.manifest(unit) is not None:  # another worker finished it first
                    shutil.rmtree(staging, ignore_errors=True)
                    break
                # a broken folder in the way was moved aside just now: the rename goes again
        else:
            raise RoughnavError(f"cannot store {unit.name}: {final} is in the way")
        self.failure_path(unit).unlink(missing_ok=True)
        return final

    def resume_path(self, unit: Unit) -> Path:
        """Where a running unit keeps its mid-run state (a controller's training), so that a
        killed run takes up where it stopped; removed once the unit is stored."""
        return self.root / "resume" / f"{unit.short}.pt"

    def write_resume_owner(self, unit: Unit, record: dict[str, Any]) -> None:
        """Say which unit (name, key, spec, inputs, deps) a resume file belongs to, so that
        ``study adopt`` can hand it on across a code edit."""
        path = self.resume_path(unit).with_suffix(".json")
        atomic_write_text(path, json.dumps(record, indent=1, default=str))

    def resume_owners(self) -> list[dict[str, Any]]:
        """The owner records of the resume files that exist."""
        found = []
        for path in sorted((self.root / "resume").glob("*.json")):
            if path.with_suffix(".pt").is_file():
                try:
                    found.append(json.loads(path.read_text()))
                except (OSError, ValueError):
                    continue
        return found

    def clear_resume(self, unit: Unit, keep_state: bool = False) -> None:
        """Remove a unit's resume file and its owner record (``keep_state``: the owner record
        only where no state was written)."""
        state = self.resume_path(unit)
        if keep_state and state.is_file():
            return
        state.unlink(missing_ok=True)
        state.with_suffix(".json").unlink(missing_ok=True)

    def progress_path(self, unit: Unit) -> Path:
        """Where a running unit's worker writes its progress record."""
        return self.root / "progress" / f"{unit.short}.json"

    def failure_path(self, unit: Unit) -> Path:
        """Where a unit's failure record lives."""
        return self.root / "failures" / f"{unit.short}.json"

    def record_failure(self, unit: Unit, traceback: str) -> None:
        """Keep a failed unit's traceback."""
        record = {"unit": unit.name, "stage": unit.stage, "key": unit.key, "traceback": traceback}
        record["time"] = time.time()
        atomic_write_text(self.failure_path(unit), json.dumps(record, indent=1))

    def failure(self, unit: Unit) -> dict[str, Any] | None:
        """A unit's failure record, or None (an unreadable one counts as none)."""
        return _read_record(self.failure_path(unit))

    def claim_path(self, short: str) -> Path:
        """The lock file of the unit whose key starts with ``short``."""
        return self.root / "claims" / f"{short}.lock"

    @contextlib.contextmanager
    def claim(self, short: str, wait: bool = True) -> Iterator[bool]:
        """Hold the unit's claim (an exclusive ``flock``) while computing it: True once held.

        Several processes may run studies or tuning searches in one workspace; the claim
        makes one of them compute a unit while another waits for it (``wait``) or, without
        waiting, gets False. The kernel drops the lock of a killed process, so a claim never
        outlives its holder. The lock files stay: removing one while a process waits on it
        would let two processes hold the same unit.
        """
        path = self.claim_path(short)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                held = True
            except BlockingIOError:
                held = wait
                if wait:
                    fcntl.flock(fd, fcntl.LOCK_EX)
            if held:  # who holds it, for `study status` (read only while the lock is held)
                holder = {"host": platform.node(), "pid": os.getpid(), "since": time.time()}
                os.ftruncate(fd, 0)
                os.pwrite(fd, json.dumps(holder).encode(), 0)
            yield held
        finally:
            os.close(fd)  # closing the descriptor releases the lock

    def claim_holder(self, short: str) -> dict[str, Any] | None:
        """Who computes the unit now (host, pid, since), or None when no process does."""
        path = self.claim_path(short)
        if not path.is_file():
            return None
        fd = os.open(path, os.O_RDONLY)
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
            except BlockingIOError:  # held: the record is its holder's
                try:
                    return json.loads(os.pread(fd, 4096, 0).decode() or "{}")
                except ValueError:
                    return {}
            return None
        finally:
            os.close(fd)

    def held_claims(self) -> list[dict[str, Any]]:
        """Every unit some process computes now: its holder record (host, pid, since) and
        ``short`` (the key's first 16 digits)."""
        out = []
        for path in sorted((self.root / "claims").glob("*.lock")):
            holder = self.claim_holder(path.stem)
            if holder is not None:
                out.append({**holder, "short": path.stem})
        return out

    def sweep(self) -> int:
        """Remove staging folders and progress records left by killed runs (not those of
        units another process is computing now: their claim is held); how many folders."""
        n = 0
        for path in (self.root / "units").glob("*/.tmp-*"):
            short = path.name.split("-")[1]
            with self.claim(short, wait=False) as free:
                if free:
                    shutil.rmtree(path, ignore_errors=True)
                    n += 1
        for path in (self.root / "progress").glob("*.json"):
            with self.claim(path.stem, wait=False) as free:
                if free:  # a killed unit's last record: `study status` would show it running
                    path.unlink(missing_ok=True)
        return n

    def run_record_path(self, study: str, profile: str) -> Path:
        """The latest invocation's per-unit statuses."""
        return self.root / "runs" / study / f"{profile}.json"

    def write_run_record(self, study: str, profile: str, record: dict[str, Any]) -> None:
        """Atomically replace the run record."""
        atomic_write_text(self.run_record_path(study, profile), json.dumps(record, indent=1))

    def run_record(self, study: str, profile: str) -> dict[str, Any] | None:
        """The latest invocation's record, or None (an unreadable one is named and ignored:
        the units themselves say what is finished)."""
        path = self.run_record_path(study, profile)
        record = _read_record(path)
        if record is None and path.is_file():
            self.warn(f"roughnav: {path} is unreadable; ignoring it (the next run rewrites it)")
        return record


def _read_record(path: Path) -> dict[str, Any] | None:
    """A JSON object from a file, or None when it is absent or unreadable."""
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) else None
