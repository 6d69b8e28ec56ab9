"""The stage functions: one unit's spec and inputs in, files in its folder and metrics out.

One module a stage (``collect``, ``cvae``, ``train``, ``evaluate``, ``report``), because a
unit's key hashes the source of its stage function's module: editing the evaluate stage then rekeys
evaluations only, not training. Each function gets the unit's resolved spec, its input units
(key -> ``UnitInput``), a private staging folder and keyword context (``tracking``: the MLflow
run to read from). It returns ``{"outputs": {name: file}, "metrics": {...}, "history":
[...]}``. They call the same entry points as ``roughnav train`` and ``roughnav evaluate``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class UnitInput:
    """A finished input unit: its folder and manifest."""

    folder: Path
    manifest: dict[str, Any]

    def output(self, name: str) -> Path:
        """The path of one of its outputs."""
        return self.folder / self.manifest["outputs"][name]


def trained_result(summary: dict[str, Any]) -> dict[str, Any]:
    """A training entry point's summary as a stage result: the checkpoint and its metrics."""
    return {
        "outputs": {"checkpoint": Path(summary["checkpoint"]).name},
        "metrics": summary["metrics"],
        "history": summary["history"],
        "runtime": summary.get("runtime", {}),
    }
