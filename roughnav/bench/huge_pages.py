"""``roughnav bench huge-pages``: our controller's update with large tensors on transparent
huge pages against the same update without (``roughnav.learned.huge_pages``).

PyTorch reads its switch once a process, so the two sides are two child processes, one with
``ROUGHNAV_HUGE_PAGES=auto`` and one with ``off``, each building the same seeded ``quick``,
``paper`` or ``continuous`` update as ``roughnav bench train`` builds its own. The parent
times them in alternating rounds (this machine's speed drifts over minutes); the speed-up is
the median of per-round ratios.
Both sides run the same updates in the same order, so their networks' digests must be equal:
huge pages change where memory lies, not what is computed.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from typing import Any

import numpy as np

from roughnav.learned.huge_pages import TORCH_VARIABLE


def serve(size: int, config: str, precision: str, threads: int) -> None:
    """A child: build the update, say its huge-page state, then answer each line of stdin
    ('N': run N updates, print the seconds; 'digest': print the network's digest)."""
    import torch

    from roughnav.bench.bits import state_digest
    from roughnav.bench.train import ours_stepper
    from roughnav.learned.huge_pages import huge_pages_state

    # Answers go to the parent on a copy of stdout; anything else written there (a library's
    # own prints, from Python or C) goes to stderr instead.
    answers = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    torch.set_num_threads(threads)
    stepper, _ = ours_stepper(size, config, precision)
    print(huge_pages_state(), file=answers)
    for line in sys.stdin:
        word = line.strip()
        if word == "digest":
            print(state_digest(stepper.module), file=answers)
            continue
        start = time.perf_counter()
        stepper(int(word))
        print(time.perf_counter() - start, file=answers)


class _Side:
    """One child process and its answers."""

    def __init__(self, setting: str, args: list[str]) -> None:
        env = {k: v for k, v in os.environ.items() if k != TORCH_VARIABLE}
        env["ROUGHNAV_HUGE_PAGES"] = setting
        self.process = subprocess.Popen(
            [sys.executable, "-m", "roughnav.bench.huge_pages", *args],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            env=env,
        )
        self.state = self._read()

    def _read(self) -> str:
        line = self.process.stdout.readline()  # type: ignore[union-attr]
        if not line:
            raise RuntimeError(f"the huge-pages bench's child exited ({self.process.wait()})")
        return line.strip()

    def ask(self, word: str) -> str:
        """Send a line, read the answer."""
        self.process.stdin.write(word + "\n")  # type: ignore[union-attr]
        self.process.stdin.flush()  # type: ignore[union-attr]
        return self._read()

    def close(self) -> None:
        """End the child."""
        self.process.stdin.close()  # type: ignore[union-attr]
        self.process.wait()


def compare_huge_pages(
    size: int, config: str, precision: str, rounds: int, updates: int, warmup: int, threads: int
) -> dict[str, Any]:
    """Updates/s with huge pages and without, the speed-up and whether the bits agree."""
    args = [str(size), config, precision, str(threads)]
    sides = {"on": _Side("auto", args), "off": _Side("off", args)}
    try:
        for side in sides.values():
            side.ask(str(warmup))
        seconds: dict[str, list[float]] = {name: [] for name in sides}
        for _ in range(rounds):
            for name, side in sides.items():
                side.ask("2")  # right after the other side's round: not timed
                seconds[name].append(float(side.ask(str(updates))))
        digests = {name: side.ask("digest") for name, side in sides.items()}
    finally:
        for side in sides.values():
            side.close()
    ratios = [off / on for on, off in zip(seconds["on"], seconds["off"], strict=True)]
    return {
        "with": sides["on"].state,
        "without": sides["off"].state,
        "updates_per_s": float(updates / np.median(seconds["on"])),
        "updates_per_s_without": float(updates / np.median(seconds["off"])),
        "speedup": float(np.median(ratios)),
        "speedup_min": float(min(ratios)),
        "bits_equal": digests["on"] == digests["off"],
    }


def bench_huge_pages(
    quick: bool = False, precision: str = "auto", size: int = 13, config: str = "quick"
) -> dict[str, Any]:
    """All keys of the huge-pages benchmark, with the CPU and the precision chosen."""
    from roughnav.bench.train import bench_setup, machine_fields

    where, chosen = bench_setup(precision, "cpu")
    rounds, updates, warmup = (2, 4, 3) if quick else (5, 16, 30)
    result = compare_huge_pages(size, config, chosen, rounds, updates, warmup, threads=2)
    result = {k: round(v, 4) if isinstance(v, float) else v for k, v in result.items()}
    result.update(maze_size=size, config=config, **machine_fields(where, precision, chosen))
    result["targets"] = {
        "bits_equal": {"target": "True (the same numbers)", "met": result["bits_equal"]},
    }
    return result


if __name__ == "__main__":  # a child of compare_huge_pages
    serve(int(sys.argv[1]), sys.argv[2], sys.argv[3], int(sys.argv[4]))
