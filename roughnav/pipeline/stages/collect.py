"""The collect stage: the CVAE's random-policy views (Appendix B)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from roughnav.pipeline.registry import cvae_maze_specs
from roughnav.pipeline.stages import UnitInput


def collect(
    spec: dict[str, Any], inputs: dict[str, UnitInput], out: Path, **context: Any
) -> dict[str, Any]:
    """Collect the CVAE's random-policy views (compact indices into cached panoramas)."""
    from roughnav.learned.cvae import collect_views

    mazes = tuple(cvae_maze_specs(spec["mazes"]))
    dataset = collect_views(mazes, spec["views"], seed=spec["seed"])
    dataset.save(out / "cvae-data.npz")
    return {"outputs": {"dataset": "cvae-data.npz"}, "metrics": {"views": float(len(dataset))}}
