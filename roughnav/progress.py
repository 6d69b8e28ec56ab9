"""Progress of a running unit, visible from another process.

A training loop or an evaluation calls a plain callback ``progress(done, total, row)`` and
knows nothing of where it goes. In a study, the worker (a local process or a Dask worker)
hands it a ``ProgressFile``: a small JSON record per unit under ``WORKSPACE/progress/``,
rewritten atomically at most once a second, which the parent reads to draw its bars or print
its lines. Files work for both executors, since a Dask cluster already shares the workspace.

The record also carries the rows a training loop passes at its evaluations (``curve``: its
periodic one-step success), which is how a tuner hears a trial's intermediate values; and a
stop file beside it (``KEY.stop``) asks the unit to stop: the next progress call raises
``StopRequested``, so a pruned trial's training ends without the loop knowing why.
"""

from __future__ import annotations

import json
import os
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

from roughnav.storage import atomic_write_text

Callback = Callable[[int, int, dict[str, float]], None]


class StopRequested(Exception):
    """Raised inside a unit whose stop file exists (a pruned tuning trial)."""


def stop_path(progress: str | os.PathLike[str]) -> Path:
    """The stop file beside a progress file."""
    return Path(progress).with_suffix(".stop")


class ProgressFile:
    """A progress callback writing ``{what, done, total, rate, eta_s, ...}`` to one file.

    ``rate`` (and the ETA from it) is the speed over the last ``window_s`` seconds, not since
    the start: a controller runs fast until its updates begin (about 14 env steps/s, then 0.8
    on 2 cores), and a rate averaged from the start promised half the real time left."""

    def __init__(
        self,
        path: str | os.PathLike[str],
        what: str,
        min_interval: float = 1.0,
        window_s: float = 600.0,
    ):
        self.path = Path(path)
        self.what = what
        self.min_interval = min_interval
        self.window_s = window_s
        self.started = time.monotonic()
        self._last = -float("inf")
        self._samples: deque[tuple[int, float]] = deque()  # (done, time) of written records
        self.curve: list[dict[str, float]] = []
        self.stop = stop_path(self.path)

    def __call__(
        self, done: int, total: int, row: dict[str, float] | None = None, what: str | None = None
    ) -> None:
        """Record ``done`` of ``total`` ``what`` (throttled; the last call and every call with a
        curve row are always written); raise ``StopRequested`` if the stop file exists."""
        if self.stop.exists():
            raise StopRequested(f"stop requested ({self.stop.name})")
        now = time.monotonic()
        if (
            not self._samples
        ):  # the rate counts from the first call: a resumed run starts far past 0
            self._samples.append((int(done), now))
        if row:
            self.curve.append({k: float(v) for k, v in row.items()})
        if now - self._last < self.min_interval and done < total and not row:
            return
        self._last = now
        self._samples.append((int(done), now))
        while len(self._samples) > 2 and self._samples[1][1] <= now - self.window_s:
            self._samples.popleft()  # keep one sample at or before the window's start
        base, since = self._samples[0]
        rate = (done - base) / (now - since) if now > since and done > base else 0.0
        record = {
            "what": what or self.what,
            "done": int(done),
            "total": int(total),
            "elapsed_s": round(now - self.started, 2),
            "rate": round(rate, 3),
            "eta_s": round((total - done) / rate, 1) if rate > 0 and total else None,
            "time": time.time(),
            "curve": self.curve,
        }
        try:
            atomic_write_text(self.path, json.dumps(record))
        except OSError:  # progress is a courtesy; it never fails a unit
            pass


def read_progress(path: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The last progress record at path, or None."""
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None


def describe(record: dict[str, Any]) -> str:
    """'300/600 steps, 25.1/s, ETA 12 s' for a progress record."""
    text = f"{record['done']}/{record['total']} {record['what']}"
    if record.get("rate"):
        text += f", {record['rate']:.1f}/s"
    if record.get("eta_s") is not None:
        text += f", ETA {format_seconds(record['eta_s'])}"
    return text


def format_seconds(seconds: float) -> str:
    """'42 s', '3 min 5 s' or '2 h 5 min'."""
    seconds = int(round(seconds))
    if seconds < 60:
        return f"{seconds} s"
    if seconds < 3600:
        return f"{seconds // 60} min {seconds % 60} s"
    return f"{seconds // 3600} h {seconds % 3600 // 60} min"
