"""What ``roughnav study run`` shows while units run: bars in a terminal, lines elsewhere.

In a terminal: the units bar, a bar per running unit (its training steps or evaluation
episodes, with rate and ETA) and one summary line per finished unit. Without a terminal (a
log, CI, a Dask worker's output) or with ``--quiet``: plain lines on stderr, so ``--json``
output on stdout stays clean. Plain mode prints a line when a unit starts, its progress at
most every ``every_s`` seconds, and a line when it ends; ``--quiet`` prints only the end line.
"""

from __future__ import annotations

import sys
import time
from typing import Any

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.text import Text

from roughnav.progress import describe, format_seconds

#: Metrics worth one number in a unit's end line, by preference.
HEADLINE = (
    "eval/one_step_success",
    "eval/one_step_success_true_goal",
    "success_rate",
    "patch_fidelity",
    "views",
)


def headline(metrics: dict[str, Any]) -> str:
    """A short summary of a unit's metrics: success per distance, or its main metric."""
    success = sorted(
        (int(k.split("/d")[1]), v) for k, v in metrics.items() if k.startswith("success/d")
    )
    if success:
        return "success " + " ".join(f"d{d} {v:.2f}" for d, v in success)
    for key in HEADLINE:
        if key in metrics:
            return f"{key.split('/')[-1]} {metrics[key]:.3g}"
    return ""


def end_line(kind: str, name: str, finished: int, total: int, detail: dict[str, Any]) -> str:
    """'[3/12] computed train-controller in 14 s: one_step_success 0.85'."""
    text = f"[{finished}/{total}] {kind} {name}"
    if detail.get("seconds") is not None and kind == "computed":
        text += f" in {format_seconds(detail['seconds'])}"
    summary = headline(detail.get("metrics") or {})
    if detail.get("error"):
        summary = str(detail["error"]).strip().splitlines()[-1]
    return f"{text}: {summary}" if summary else text


class PlainLines:
    """Plain lines on stderr: start, periodic progress and end of each unit."""

    def __init__(self, quiet: bool = False, every_s: float = 15.0) -> None:
        self.quiet, self.every_s = quiet, every_s
        self._last: dict[str, float] = {}

    def __enter__(self) -> PlainLines:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def _print(self, text: str) -> None:
        print(text, file=sys.stderr, flush=True)

    def message(self, text: str) -> None:
        """A line of its own (a tuning trial's result)."""
        self._print(text)

    def __call__(
        self, kind: str, unit: Any, finished: int, total: int, detail: dict[str, Any]
    ) -> None:
        """One event of the runner."""
        if kind == "started":
            self._last[unit.key] = time.monotonic()
            if not self.quiet:
                self._print(f"[{finished}/{total}] started {unit.name}")
        elif kind == "progress":
            now = time.monotonic()
            if not self.quiet and now - self._last.get(unit.key, 0.0) >= self.every_s:
                self._last[unit.key] = now
                self._print(f"  {unit.name}: {describe(detail)}")
        else:
            self._print(end_line(kind, unit.name, finished, total, detail))


class Bars:
    """Rich bars on stderr: the units bar and one bar per running unit."""

    def __init__(self, title: str) -> None:
        self.console = Console(stderr=True)
        self.progress = Progress(
            TextColumn("{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("{task.fields[what]}"),
            TimeElapsedColumn(),
            TimeRemainingColumn(),
            console=self.console,
        )
        self.title = title
        self._units = self.progress.add_task(title, total=None, what="units")
        self._tasks: dict[str, Any] = {}

    def message(self, text: str) -> None:
        """A line of its own above the bars (a tuning trial's result)."""
        self.console.print(Text(text, style="bold"))

    def __enter__(self) -> Bars:
        self.progress.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        self.progress.__exit__(*exc)

    def __call__(
        self, kind: str, unit: Any, finished: int, total: int, detail: dict[str, Any]
    ) -> None:
        """One event of the runner."""
        self.progress.update(self._units, total=total, completed=finished)
        if kind == "started":
            self._tasks[unit.key] = self.progress.add_task(f"  {unit.name}", total=None, what="")
        elif kind == "progress":
            task = self._tasks.get(unit.key)
            if task is not None:
                self.progress.update(
                    task, total=detail["total"], completed=detail["done"], what=detail["what"]
                )
        else:
            task = self._tasks.pop(unit.key, None)
            if task is not None:
                self.progress.remove_task(task)
            style = {"failed": "red", "blocked": "red", "cached": "dim"}.get(kind, "green")
            line = end_line(kind, unit.name, finished, total, detail)
            self.console.print(Text(line, style=style))


def make_display(title: str, quiet: bool) -> PlainLines | Bars:
    """Bars in a terminal; plain lines without one or with --quiet."""
    if quiet or not sys.stderr.isatty():
        return PlainLines(quiet=quiet)
    return Bars(title)
