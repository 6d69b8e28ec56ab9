"""Training entry points: one function per learned part, config in, checkpoints and metrics out.

The CLI calls these, and so will the study harness, so that a study trains exactly what
``roughnav train`` trains.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from roughnav.env_kind import EnvKind
from roughnav.errors import RoughnavError
from roughnav.learned.controller import (
    ControllerConfig,
    Resume,
    save_controller,
    train_controller,
)
from roughnav.learned.cvae import (
    CVAEConfig,
    CVAEGenerator,
    ReferenceGenerator,
    ViewDataset,
    all_cell_views,
    collect_views,
    load_cvae,
    patch_fidelity,
    reconstruction_error,
    save_cvae,
    train_cvae,
)
from roughnav.learned.cvae.train import RESUME_KIND as CVAE_RESUME_KIND
from roughnav.learned.precision import runtime_info
from roughnav.maze import CVAE_SEEDS, CVAE_SIZES, maze_from_spec
from roughnav.maze.specs import as_mazes

#: CVAE training mazes (Appendix B: sizes <= 13, 10 mazes a size).
CVAE_DATA_MAZES: tuple[tuple[int, int], ...] = tuple(
    (size, seed) for size in CVAE_SIZES for seed in CVAE_SEEDS
)
#: Held-out 13x13 mazes for the generator's quality metrics.
HELD_OUT_MAZES: tuple[tuple[int, int], ...] = ((13, 10), (13, 11), (13, 12))


def run_cvae_training(
    config: CVAEConfig,
    out_dir: str | os.PathLike[str],
    n_views: int = 22_000,
    data_seed: int = 0,
    data_mazes: Sequence[tuple] = CVAE_DATA_MAZES,
    held_out: Sequence[tuple] = HELD_OUT_MAZES,
    progress: Callable[[int, int], None] | None = None,
    dataset_path: str | os.PathLike[str] | None = None,
    resume: str | os.PathLike[str] | Resume | None = None,
    resume_every_s: float = 600.0,
) -> dict[str, Any]:
    """Collect data (or read ``dataset_path``), train, measure quality; write the checkpoint.

    ``resume``: a file (or a ``Resume``) for the training's mid-run state, written every
    ``resume_every_s`` seconds, taken up by a rerun, removed at the end."""
    out = Path(out_dir)
    if dataset_path is not None:
        dataset = ViewDataset.load(dataset_path)
        data_path = Path(dataset_path)
    else:
        dataset = collect_views(tuple(data_mazes), n_views, seed=data_seed)
        data_path = dataset.save(out / "cvae-data.npz")
    held_mazes = [maze_from_spec(spec) for spec in held_out]
    held_views = all_cell_views(tuple(held_out))

    def evaluate(model: Any, epoch: int) -> dict[str, float]:
        scores = patch_fidelity(CVAEGenerator(model, config).panorama, held_mazes)
        return {
            "eval/patch_fidelity": scores["patch_fidelity"],
            "eval/reconstruction": reconstruction_error(model, held_views),
        }

    state = Resume.of(resume, resume_every_s, CVAE_RESUME_KIND)
    result = train_cvae(dataset, config, evaluate=evaluate, progress=progress, resume=state)
    checkpoint = save_cvae(result, out / "cvae.pt")
    generator = result.generator()
    final = patch_fidelity(generator.panorama, held_mazes)
    reference = patch_fidelity(ReferenceGenerator(dataset).panorama, held_mazes)
    metrics = {
        "patch_fidelity": final["patch_fidelity"],
        "exact_cell": final["exact_cell"],
        "chance": final["chance"],
        "reference_patch_fidelity": reference["patch_fidelity"],
        "held_out_reconstruction": reconstruction_error(result.model, held_views),
        "views": float(len(dataset)),
    }
    return {
        "checkpoint": str(checkpoint),
        "dataset": str(data_path),
        "metrics": metrics,
        "history": result.history,
        "runtime": {
            **runtime_info("float32", result.device),
            "resumed_from_step": result.resumed_from,
        },
    }


def run_controller_training(
    config: ControllerConfig,
    maze_specs: Sequence[Any],
    out_dir: str | os.PathLike[str],
    cvae_checkpoint: str | os.PathLike[str] | None = None,
    progress: Callable[[int, int, dict[str, float]], None] | None = None,
    name: str = "controller",
    env: str = EnvKind.DISCRETE.value,
    pool_index: Any | None = None,
    resume: str | os.PathLike[str] | Resume | None = None,
    resume_every_s: float = 600.0,
) -> dict[str, Any]:
    """Train the controller on the mazes (relabelling with the CVAE if given, or with the
    retrieval index ``pool_index`` under ``pool_source: retrieval``); checkpoint it.

    ``resume``: a file (or a ``Resume``) for the run's mid-run state, written every
    ``resume_every_s`` seconds, taken up by a rerun, removed at the end (either env)."""
    mazes = as_mazes(maze_specs)
    if config.pool_source == "retrieval":
        if pool_index is None:
            raise RoughnavError("pool_source retrieval needs a retrieval index (pool_index)")
        generator: Any = pool_index
    elif cvae_checkpoint:
        generator = load_cvae(cvae_checkpoint).generator(seed=config.seed)
    else:
        generator = None
    state = Resume.of(resume, resume_every_s)
    result = train_controller(mazes, config, generator, progress, env=env, resume=state)
    checkpoint = save_controller(result, Path(out_dir) / f"{name}.pt")
    last = result.history[-1] if result.history else {}
    metrics = {k: float(v) for k, v in last.items() if isinstance(v, (int, float, np.floating))}
    return {
        "checkpoint": str(checkpoint),
        "metrics": metrics,
        "history": result.history,
        "runtime": {
            **runtime_info(result.precision, result.device),
            "resumed_from_step": result.resumed_from,
        },
    }
