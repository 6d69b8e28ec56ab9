"""``roughnav bench bits``: the parameters' digest after short seeded trainings, with the kernels.

A seed gives the same numbers on one kind of CPU, in every process; across kinds of CPU it
need not. torch picks its kernels by the CPU's instructions at run time:
ATen's vectorised ops by ``torch.backends.cpu.get_cpu_capability()`` (AVX2, AVX512, ...),
oneDNN's convolutions by the ISA it finds (capped by ``ONEDNN_MAX_CPU_ISA``) and MKL's
products by its own dispatch (pinned by ``MKL_CBWR``); each sums in its own order, float
rounding differs in the last bit, and training amplifies the difference. This command trains
the smoke HER (SB3) and a short controller (the ``quick`` config cut to 150 steps, CVAE
landmarks from an untrained seeded generator) on two 5x5 mazes, float32 on one thread, and
prints a sha256 of each one's parameters with the settings that chose the kernels. Two
machines (or two settings of those variables on one) that print the same digests train to
the same bits.
"""

from __future__ import annotations

import hashlib
import os
import time
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import torch

if TYPE_CHECKING:
    from roughnav.learned.controller.config import ControllerConfig
    from roughnav.learned.cvae.train import CVAEGenerator

#: The variables that pick torch's CPU kernels (each changes the bits when set lower).
KERNEL_VARIABLES = ("ATEN_CPU_CAPABILITY", "ONEDNN_MAX_CPU_ISA", "MKL_CBWR")


def state_digest(module: torch.nn.Module) -> str:
    """A sha256 (16 hex digits) of a module's state dict: names, dtypes and bytes in order."""
    digest = hashlib.sha256()
    for name, tensor in sorted(module.state_dict().items()):
        value = tensor.detach().cpu().contiguous()
        digest.update(f"{name}:{value.dtype}:{tuple(value.shape)}".encode())
        digest.update(value.reshape(-1).view(torch.uint8).numpy().tobytes())  # 0-dim too
    return digest.hexdigest()[:16]


def _her_digest(mazes: list[Any]) -> str:
    from roughnav.baselines.her import her_config, train_her

    config = her_config(
        "smoke",
        total_steps=120,
        learning_starts=40,
        target_update_interval=30,
        log_every=20,
        precision="float32",
        switch_every=2,
    )
    return state_digest(train_her(mazes, config).policy)


def short_controller_config(**changes: Any) -> ControllerConfig:
    """The ``tiny`` controller config (150 steps on tiny batches), ``changes`` on top."""
    from roughnav.learned.controller import CONTROLLER_CONFIGS, with_changes

    return with_changes(CONTROLLER_CONFIGS["tiny"], **changes)


def sampling_generator() -> CVAEGenerator:
    """An untrained CVAE generator, seeded (torch seed 0), that samples z for each landmark."""
    from roughnav.learned.cvae import CVAE, CVAE_CONFIGS, CVAEGenerator

    torch.manual_seed(0)
    cvae = replace(CVAE_CONFIGS["default"], decode_at_zero=False)  # z sampled: pools differ
    return CVAEGenerator(CVAE(cvae.arch), cvae)


def _controller_digest(mazes: list[Any]) -> str:
    from roughnav.learned.controller import train_controller

    config = short_controller_config()
    generator = sampling_generator()
    return state_digest(train_controller(mazes, config, generator=generator).network)


PARTS = {"her": _her_digest, "controller": _controller_digest}


def bench_bits(parts: tuple[str, ...] = tuple(PARTS)) -> dict[str, Any]:
    """Digests of the smoke HER and a short controller training, with the kernel settings."""
    from roughnav.learned.precision import probe_cpu
    from roughnav.learned.runtime import deterministic_torch
    from roughnav.maze import generate_maze

    mazes = [generate_maze(5, 0), generate_maze(5, 1)]
    cpu = probe_cpu()
    result: dict[str, Any] = {
        "cpu_model": cpu.model,
        "cpu_capability": cpu.capability,
        "torch": torch.__version__,
    }
    result.update({name: os.environ.get(name, "") for name in KERNEL_VARIABLES})
    start = time.perf_counter()
    with deterministic_torch(threads=1):
        for part in parts:
            result[f"{part}_sha"] = PARTS[part](mazes)
    result["seconds"] = round(time.perf_counter() - start, 1)
    return result
