"""``roughnav bench compile``: ``torch.compile`` against eager on the two hot training steps.

The controller's update (the ``quick`` config's, as ``roughnav bench train`` times it: batch
128, relabelling from a generated pool, the chosen precision) with its encoder compiled, in
the network and in the target, and the CVAE's training step (the ``default`` config: a batch
of views, the ELBO with the decoded mean's term, Adam; float32) with the model compiled.
Eager and compiled rows are timed in alternating rounds and a speed-up is the median of the
per-round ratios; the first compiled call, the compilation itself, is timed on its own.
Beside the speed, the bits: a compiled run repeated from the same seed in the same process
(``*_compiled_repeats_bits``), and against the eager run of the same updates
(``*_compiled_equals_eager_bits``). A step that fails compiled (a backend error, compiled
numbers a loss rejects) gives ``*_compile_error`` instead, its last line.

roughnav trains eagerly; this command is how a machine (a CPU kind, a GPU) shows whether
compiling would pay there.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from roughnav.bench.train import (
    Stepper,
    bench_setup,
    machine_fields,
    ours_stepper,
    synchronize,
)


def cvae_stepper(device: str, compiled: bool, views: Any) -> Stepper:
    """Runs n of the ``default`` CVAE's training steps on random batches of ``views``."""
    from roughnav.learned.cvae import CVAE, CVAE_CONFIGS
    from roughnav.learned.cvae.model import condition_vector
    from roughnav.learned.cvae.train import cvae_optimiser, cvae_step
    from roughnav.learned.encoder import views_to_tensor

    config = CVAE_CONFIGS["default"]
    torch.manual_seed(0)
    model = CVAE(config.arch).to(device)
    optimiser = cvae_optimiser(model, config)
    forward = torch.compile(model) if compiled else model
    decode = torch.compile(model.decode) if compiled else model.decode
    rng = np.random.default_rng(0)
    generator = torch.Generator().manual_seed(0)

    def run(n: int) -> None:
        for _ in range(n):
            idx = rng.integers(0, len(views), config.batch_size)
            batch, patches, dirs = views.batch(idx, config.patch_noise, rng)
            x = views_to_tensor(batch, device)
            c = condition_vector(torch.as_tensor(patches), torch.as_tensor(dirs)).to(device)
            # The KL weight past its warm-up.
            cvae_step(forward, decode, optimiser, config, x, c, config.beta, generator)
        synchronize(device)

    return Stepper(run, model)


def _compare(make: Callable[[bool], Stepper], rounds: int, steps: int, warmup: int) -> dict:
    """Eager against compiled for one kind of step: rates, speed-up, compile time, bits."""
    from roughnav.bench.bits import state_digest

    eager, compiled = make(False), make(True)
    eager(warmup)
    start = time.perf_counter()
    compiled(1)  # the compilation: graphs traced and code generated on this first call
    first = time.perf_counter() - start
    compiled(warmup - 1)
    rates: dict[str, list[float]] = {"eager": [], "compiled": []}
    for _ in range(rounds):
        for name, stepper in (("eager", eager), ("compiled", compiled)):
            start = time.perf_counter()
            stepper(steps)
            rates[name].append(steps / (time.perf_counter() - start))
    again = make(True)
    again(warmup + rounds * steps)
    ratios = [c / e for c, e in zip(rates["compiled"], rates["eager"], strict=True)]
    return {
        "eager_per_s": float(np.median(rates["eager"])),
        "compiled_per_s": float(np.median(rates["compiled"])),
        "compile_speedup": float(np.median(ratios)),
        "compile_speedup_min": float(min(ratios)),
        "first_compiled_call_s": first,
        "compiled_repeats_bits": state_digest(compiled.module) == state_digest(again.module),
        "compiled_equals_eager_bits": state_digest(compiled.module) == state_digest(eager.module),
    }


def compare_part(make: Callable[[bool], Stepper], rounds: int, steps: int, warmup: int) -> dict:
    """``_compare``'s figures, or ``compile_error`` (its last line) where a step fails."""
    try:
        return _compare(make, rounds, steps, warmup)
    except Exception as error:  # noqa: BLE001 - a step that fails compiled is a result
        lines = str(error).strip().splitlines() or [""]
        return {"compile_error": f"{type(error).__name__}: {lines[-1]}"}


def bench_compile(
    quick: bool = False, precision: str = "auto", size: int = 13, device: str | None = None
) -> dict[str, Any]:
    """Every key of the compile benchmark, with the CPU, the device and the precision."""
    from roughnav.learned.cvae import collect_views
    from roughnav.learned.entry import CVAE_DATA_MAZES

    where, chosen = bench_setup(precision, device)
    rounds, steps, warmup = (2, 3, 2) if quick else (5, 16, 10)
    views = collect_views(CVAE_DATA_MAZES, 256 if quick else 2_000, seed=0)
    result: dict[str, Any] = {}
    parts = {
        "controller": lambda compiled: ours_stepper(size, "quick", chosen, where, compiled)[0],
        "cvae": lambda compiled: cvae_stepper(where, compiled, views),
    }
    for part, make in parts.items():
        for key, value in compare_part(make, rounds, steps, warmup).items():
            result[f"{part}_{key}"] = round(value, 4) if isinstance(value, float) else value
    result.update(
        maze_size=size,
        cvae_precision="float32",
        torch=torch.__version__,
        **machine_fields(where, precision, chosen),
    )
    return result
