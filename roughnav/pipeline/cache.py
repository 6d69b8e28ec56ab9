"""The workspace: finished units, failures and run records, all written atomically.

Layout (``--workspace``, ``$ROUGHNAV_WORKSPACE`` or ``./workspace``)::

    units/<stage>/<key16>/unit.json   the manifest, written last; the folder appears by rename
    units/<stage>/.tmp-<key16>-...    in flight (removed on failure; swept as runs start, end)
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
import time
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from roughnav.pipeline.units import Unit
from roughnav.storage import atomic_write_text

MANIFEST = "unit.json"


def default_workspace() -> Path:
    """$ROUGHNAV_WORKSPACE, else ./workspace."""
    return Path(os.environ.get("ROUGHNAV_WORKSPACE", "workspace")).resolve()


class Workspace:
    """Where units, failures and run records live."""

    def __init__(self, root: str | os.PathLike[str] | None = None) -> None:
        self.root = Path(root).resolve() if root is not None else default_workspace()

    def unit_dir(self, unit: Unit) -> Path:
        """The folder of a finished unit."""
        return self.root / "units" / unit.stage / unit.short

    def manifest(self, unit: Unit) -> dict[str, Any] | None:
        """The manifest of a finished unit, or None."""
        path = self.unit_dir(unit) / MANIFEST
        if not path.is_file():
            return None
        return json.loads(path.read_text())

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
        """Write the manifest, then move the folder into place in one rename."""
        atomic_write_text(staging / MANIFEST, json.dumps(manifest, indent=1, default=str))
        final = self.unit_dir(unit)
        try:
            os.rename(staging, final)
        except OSError:
            if (final / MANIFEST).is_file():  # another worker finished it first
                shutil.rmtree(staging, ignore_errors=True)
            else:
                raise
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
        """A unit's failure record, or None."""
        path = self.failure_path(unit)
        return json.loads(path.read_text()) if path.is_file() else None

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
        """The latest invocation's record, or None."""
        path = self.run_record_path(study, profile)
        return json.loads(path.read_text()) if path.is_file() else None
