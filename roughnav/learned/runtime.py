"""Torch run-time settings for reproducible training."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager

import torch


def set_deterministic_algorithms(mode: bool) -> None:
    """``torch.use_deterministic_algorithms(mode)`` without its import of ``torch._inductor``.

    The public call imports ``torch._inductor.config`` (and with it torch._dynamo) to set the
    compiler's own flag: seconds of every process, about as long as importing torch itself.
    roughnav never compiles, so that flag has no reader. An evaluation process now
    skips the import; a training one still pays it, since torch's optimisers import Dynamo on
    their first construction. Where inductor is loaded already, the public call sets both.
    """
    if "torch._inductor.config" in sys.modules or not hasattr(
        torch._C, "_set_deterministic_algorithms"
    ):
        torch.use_deterministic_algorithms(mode)
    else:
        torch._C._set_deterministic_algorithms(mode)


@contextmanager
def deterministic_torch(threads: int | None = None) -> Iterator[None]:
    """Deterministic kernels (and optionally a thread count) inside the block, then restored.

    Without deterministic kernels, two seeded runs on 2 threads differed in the 4th decimal of
    the loss after a few dozen updates (measured here); with them they are identical.

    Deterministic mode also fills every new tensor's memory with NaN by default
    (``fill_uninitialized_memory``), a debugging aid that changes no result: a controller
    update spent 58 of its 500 ms in those fills (float32, forced AVX2, 13x13). It is off here.
    """
    previous = torch.are_deterministic_algorithms_enabled()
    previous_fill = torch.utils.deterministic.fill_uninitialized_memory
    previous_threads = torch.get_num_threads()
    set_deterministic_algorithms(True)
    torch.utils.deterministic.fill_uninitialized_memory = False
    if threads is not None:
        torch.set_num_threads(threads)
    try:
        yield
    finally:
        set_deterministic_algorithms(previous)
        torch.utils.deterministic.fill_uninitialized_memory = previous_fill
        torch.set_num_threads(previous_threads)
