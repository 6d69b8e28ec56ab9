"""Resuming a controller's training mid-run: the whole loop's state, written atomically.

A multi-hour training unit (``improved`` profile: about 2 hours a controller on a float32
CPU) should not start over when its session ends, its laptop sleeps or its cluster job is
preempted. Every ``every_s`` seconds the loop writes everything its next step depends on:
the online and target networks, Adam's moments, the update count, numpy's and torch's
random states, the replay memory, each env's cell, goal and step count, the maze rotation
and the curve so far. A resumed run then takes exactly the steps an uninterrupted one would
have taken, to the bit (``tests/test_resume.py``). Cached target projections are rebuilt
from the restored target network, and generated goal pools are made again rather than
stored (a pool is up to hundreds of MB): round 0 as at the start, the current round from the
generator's random state before it. That state matters because ``CVAEGenerator.panoramas``
draws z from the generator's own stream, not from the per-round seed ``generate_pool``
offers it: a pool depends on every draw before it. A generator with such hidden state
offers ``get_rng_state``/``set_rng_state``; one without (the retrieval pool) must be a
function of its seed. Discrete env only: the continuous env's pybullet state is not saved.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

from roughnav.errors import RoughnavError
from roughnav.storage import atomic_torch_save, load_checkpoint

KIND = "controller-resume"
#: Seconds between resume-state writes by default (a write takes well under a second).
DEFAULT_EVERY_S = 600.0


def rng_state_of(generator: Any) -> Any:
    """A goal generator's hidden random state (``get_rng_state``), or None."""
    get = getattr(generator, "get_rng_state", None)
    return get() if callable(get) else None


def set_rng_state_of(generator: Any, state: Any) -> None:
    """Restore what ``rng_state_of`` returned (nothing to do for None)."""
    if state is not None:
        generator.set_rng_state(state)


class Resume:
    """Where one training run keeps its resume state, and how often it writes it."""

    def __init__(self, path: str | os.PathLike[str], every_s: float = DEFAULT_EVERY_S) -> None:
        if every_s < 0:
            raise ValueError(f"resume every_s {every_s}: use 0 (every step) or more seconds")
        self.path = Path(path)
        self.every_s = float(every_s)
        self._last = time.monotonic()

    def due(self) -> bool:
        """Whether ``every_s`` seconds have passed since the last write (or the start)."""
        return time.monotonic() - self._last >= self.every_s

    def save(self, identity: dict[str, Any], state: dict[str, Any]) -> None:
        """Write the state atomically (a reader sees the old file or the new one)."""
        atomic_torch_save({"kind": KIND, "format": 1, "identity": identity, **state}, self.path)
        self._last = time.monotonic()

    def load(self, identity: dict[str, Any]) -> dict[str, Any] | None:
        """The saved state of this run, None if there is none; an error if the file was
        written by a run with another config, mazes or env."""
        if not self.path.is_file():
            return None
        data = load_checkpoint(self.path, KIND, "controller resume")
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
