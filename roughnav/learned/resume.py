"""A training run's mid-run state file: written atomically every so often, checked on load.

A multi-hour training unit should not start over when its session ends, its laptop sleeps or
its cluster job is preempted. Each trainer that can resume (the controller,
``roughnav.learned.controller.resume``; the CVAE, ``roughnav.learned.cvae.train``; SB3 HER,
``roughnav.baselines.her_resume``) writes everything its next step depends on through a
``Resume``, and a rerun that finds the file takes up where it stopped, to the bit
(``tests/test_resume.py``). A file is checked against the run's identity (config, mazes,
data): another run's file is refused by name.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

from roughnav.errors import RoughnavError
from roughnav.storage import atomic_torch_save, load_checkpoint

#: Seconds between resume-state writes by default (a write takes seconds at most).
DEFAULT_EVERY_S = 600.0
#: The kind a resume file carries unless its trainer names another (the controller's, the
#: first trainer that resumed, so that its files stay readable).
KIND = "controller-resume"


class Resume:
    """Where one training run keeps its resume state, and how often it writes it."""

    def __init__(
        self, path: str | os.PathLike[str], every_s: float = DEFAULT_EVERY_S, kind: str = KIND
    ) -> None:
        if every_s < 0:
            raise ValueError(f"resume every_s {every_s}: use 0 (every step) or more seconds")
        self.path = Path(path)
        self.every_s = float(every_s)
        self.kind = kind
        self._last = time.monotonic()

    @classmethod
    def of(
        cls, resume: str | os.PathLike[str] | Resume | None, every_s: float, kind: str = KIND
    ) -> Resume | None:
        """A trainer's Resume from what its entry point was given: a file path (wrapped), a
        Resume (kept as it is) or None (no mid-run state)."""
        if resume is None or isinstance(resume, Resume):
            return resume
        return cls(resume, every_s, kind=kind)

    def due(self) -> bool:
        """Whether ``every_s`` seconds have passed since the last write (or the start)."""
        return time.monotonic() - self._last >= self.every_s

    def save(self, identity: dict[str, Any], state: dict[str, Any]) -> None:
        """Write the state atomically (a reader sees the old file or the new one)."""
        record = {"kind": self.kind, "format": 1, "identity": identity, **state}
        atomic_torch_save(record, self.path)
        self._last = time.monotonic()

    def load(self, identity: dict[str, Any]) -> dict[str, Any] | None:
        """The saved state of this run, None if there is none; an error if the file was
        written by a run with another config, mazes or env."""
        if not self.path.is_file():
            return None
        data = load_checkpoint(self.path, self.kind, "resume")
        saved = data.get("identity", {})
        if saved != identity:
            differs = sorted(
                k for k in set(saved) | set(identity) if saved.get(k) != identity.get(k)
            )
            raise RoughnavError(
                f"resume file {self.path} was written by another training run (its "
                f"{', '.join(differs)} differ); delete it to start this run over"
            )
        return data

    def clear(self) -> None:
        """Remove the state (the run finished and its result is stored)."""
        self.path.unlink(missing_ok=True)
