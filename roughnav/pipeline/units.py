"""A study expanded into units (stage x method x maze group x seed), content-addressed.

A unit's key hashes its stage, its resolved spec, its inputs' keys and the roughnav version,
so identical work (one controller shared by three ablation methods) is one unit, and a rerun
finds finished units by key.
"""

from __future__ import annotations

import hashlib
import json
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

from roughnav import __version__
from roughnav.pipeline.graph import Pipeline
from roughnav.pipeline.registry import method_kind
from roughnav.pipeline.study import Study


@dataclass(frozen=True)
class Unit:
    """One cached piece of work."""

    stage: str
    name: str
    spec: dict[str, Any]
    inputs: tuple[str, ...] = ()
    key: str = field(default="")

    @property
    def short(self) -> str:
        """The key's first 16 hex digits (folder names)."""
        return self.key[:16]


def unit_key(stage: str, spec: dict[str, Any], inputs: tuple[str, ...]) -> str:
    """sha256 of the stage, spec, input keys and roughnav version."""
    payload = {"stage": stage, "spec": spec, "inputs": sorted(inputs), "version": __version__}
    text = json.dumps(payload, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


class _Units:
    def __init__(self) -> None:
        self.by_key: dict[str, Unit] = {}

    def add(self, stage: str, name: str, spec: dict[str, Any], inputs: tuple[str, ...]) -> Unit:
        key = unit_key(stage, spec, inputs)
        if key not in self.by_key:
            self.by_key[key] = Unit(stage, name, spec, inputs, key)
        return self.by_key[key]


def expand(study: Study, pipeline: Pipeline) -> list[Unit]:
    """Every unit of a resolved study, inputs before consumers."""
    units = _Units()
    kinds = {m.name: method_kind(m.registry_name, m.entry) for m in study.methods}
    cvae_key = None
    if any("cvae" in k.components for k in kinds.values()):
        data = study.cvae_data.model_dump()
        collect = units.add("collect", "collect/cvae-data", data, ())
        cvae = study.components["cvae"]
        spec = {"config": cvae.config, "changes": cvae.changes, "held_out": data["held_out"]}
        cvae_key = units.add("train-cvae", f"train-cvae/{cvae.config}", spec, (collect.key,)).key
    evaluations = []
    for group in study.groups:
        for seed in study.seeds:
            for method in study.methods:
                kind = kinds[method.name]
                trained: dict[str, str] = {}
                for component in kind.components:
                    if component == "cvae":
                        trained["cvae"] = cvae_key  # type: ignore[assignment]
                        continue
                    base = study.components[component]
                    changes = {**base.changes, **method.train.get(component, {}), "seed": seed}
                    if component == "controller":
                        changes["pred"] = kind.pred
                    spec = {
                        "component": component,
                        "config": base.config,
                        "changes": changes,
                        "mazes": group.train,
                        "env": study.env,
                    }
                    inputs = (cvae_key,) if component == "controller" and cvae_key else ()
                    name = f"train/{component}/{method.name}/{group.name}/seed{seed}"
                    trained[component] = units.add("train", name, spec, inputs).key
                for noise in study.noise:
                    spec = {
                        "method": method.model_dump(),
                        "group": group.name,
                        "mazes": group.evaluate,
                        "noise": noise.model_dump(mode="json"),
                        "seed": seed,
                        "evaluation": study.evaluation.model_dump(),
                        "env": study.env,
                        "trained": trained,
                    }
                    tag = f"q{noise.proportion:g}-{noise.kind.value}"
                    name = f"evaluate/{method.name}/{group.name}/{tag}/seed{seed}"
                    unit = units.add("evaluate", name, spec, tuple(sorted(set(trained.values()))))
                    evaluations.append(unit.key)
    units.add("report", f"report/{study.name}", {"study": study.name}, tuple(evaluations))
    ordered = sorted(units.by_key.values(), key=lambda u: pipeline.order.index(u.stage))
    unknown = {u.stage for u in ordered} - set(pipeline.order)
    if unknown:  # pragma: no cover - guarded by Pipeline's own check
        raise ValueError(f"pipeline lacks stages {sorted(unknown)}")
    return ordered


def unit_counts(units: list[Unit]) -> dict[str, int]:
    """Units per stage, plus the total."""
    counts = dict(Counter(u.stage for u in units))
    counts["total"] = len(units)
    return counts
