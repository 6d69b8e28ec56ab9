"""A study expanded into units (stage x method x maze group x seed), content-addressed.

A unit's key hashes its stage, its spec, its inputs' keys and its ``deps``: the fully resolved
config (every field after the named config and its changes), the digest of every input file
(a ``file:`` maze by its text), the source of the subpackages its stage declares, the
versions of the libraries that change numbers, the precision chosen on this CPU
(``roughnav.pipeline.fingerprint``) and, for a unit whose networks run on a GPU, the kind of
device (``roughnav.learned.device``; a CPU unit's key has no device, so keys computed before
the setting existed still hold). Identical work (one controller shared by three ablation
methods) is one unit, a rerun finds finished units by key, and a change of any of these makes
a new key: the old unit stays on disk and ``roughnav study status`` says what changed.
"""

from __future__ import annotations

import hashlib
import json
from collections import Counter
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

from roughnav.pipeline.fingerprint import code_fingerprint, file_digest, library_versions
from roughnav.pipeline.graph import Pipeline
from roughnav.pipeline.registry import component_config, method_kind, noise_code, plugin_code
from roughnav.pipeline.schema import Study

Fingerprint = Callable[[tuple[str, ...], str], dict[str, str]]


@dataclass(frozen=True)
class Unit:
    """One cached piece of work."""

    stage: str
    name: str
    spec: dict[str, Any]
    inputs: tuple[str, ...] = ()
    key: str = field(default="")
    deps: dict[str, Any] = field(default_factory=dict, compare=False, hash=False)
    """What the key hashes besides spec and inputs: config, files, code, libraries, precision."""

    @property
    def short(self) -> str:
        """The key's first 16 hex digits (folder names)."""
        return self.key[:16]


def unit_key(
    stage: str, spec: dict[str, Any], inputs: tuple[str, ...], deps: dict[str, Any] | None = None
) -> str:
    """sha256 of the stage, spec, input keys and deps."""
    payload = {"stage": stage, "spec": spec, "inputs": sorted(inputs), "deps": deps or {}}
    text = json.dumps(payload, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def _files(refs: list[str]) -> dict[str, str]:
    """Digests of the ``file:`` mazes among maze references (globs expanded)."""
    from roughnav.pipeline.registry import maze_files

    return {str(path): file_digest(path) for ref in refs for path in maze_files(ref)}


def _resolved(component: str, config: str, changes: dict[str, Any]) -> dict[str, Any]:
    return asdict(component_config(component, config, changes))


def _device(evaluation: bool = False) -> str:
    """The kind of device (cpu or cuda) a training (or evaluation) unit of this run uses."""
    from roughnav.learned.device import device_kind, device_setting

    return device_kind(device_setting(evaluation))


def _precision(setting: str, device: str = "cpu") -> str:
    """The precision a setting resolves to on the device kind (on a GPU not seen here, the
    setting itself: a study submitted to a cluster's GPU workers)."""
    from roughnav.learned.device import cuda_count
    from roughnav.learned.precision import resolve_precision

    if device == "cuda":
        return resolve_precision(setting, device="cuda:0") if cuda_count() else setting
    return resolve_precision(setting)


class _Units:
    def __init__(self, pipeline: Pipeline, fingerprint: Fingerprint) -> None:
        self.by_key: dict[str, Unit] = {}
        self.pipeline = pipeline
        self.fingerprint = fingerprint

    def add(
        self,
        stage: str,
        name: str,
        spec: dict[str, Any],
        inputs: tuple[str, ...],
        config: dict[str, Any] | None = None,
        mazes: list[str] = (),  # type: ignore[assignment]
        precision: str | None = None,
        code: dict[str, str] | None = None,
        device: str = "cpu",
    ) -> Unit:
        declared = self.pipeline.stage(stage)
        deps = {
            "config": spec if config is None else config,
            "files": _files(list(mazes)),
            # The stage's declared code, and a plug-in's own module (``code``) where it runs one.
            "code": {**self.fingerprint(declared.code, declared.run), **(code or {})},
            "libraries": library_versions(),
            "precision": precision,
        }
        if device != "cpu":
            deps["device"] = device
        # A stage with a resolved config is keyed by it, not by how its changes were written:
        # a tuning trial's p = 0.5 and a study's default 0.5 are the same unit.
        key = unit_key(stage, spec if config is None else {}, inputs, deps)
        if key not in self.by_key:
            self.by_key[key] = Unit(stage, name, spec, inputs, key, deps)
        return self.by_key[key]


def expand(
    study: Study, pipeline: Pipeline, fingerprint: Fingerprint = code_fingerprint
) -> list[Unit]:
    """Every unit of a resolved study, inputs before consumers.

    ``fingerprint(packages, run)`` gives the code digests of a stage (injectable for tests).
    """
    units = _Units(pipeline, fingerprint)
    # Resolved once, and only for a study with trained parts (``auto`` asks torch).
    devices: dict[bool, str] = {}

    def device(evaluation: bool = False) -> str:
        if evaluation not in devices:
            devices[evaluation] = _device(evaluation)
        return devices[evaluation]

    kinds = {m.name: method_kind(m.registry_name, m.entry) for m in study.methods}
    cvae_key = None
    if any("cvae" in k.components for k in kinds.values()):
        data = {**study.cvae_data.model_dump(), "render": study.render}
        collect = units.add("collect", "collect/cvae-data", data, (), mazes=data["mazes"])
        cvae = study.components["cvae"]
        spec = {
            "config": cvae.config,
            "changes": cvae.changes,
            "held_out": data["held_out"],
            "render": study.render,
        }
        resolved = {
            **_resolved("cvae", cvae.config, cvae.changes),
            "held_out": data["held_out"],
            "render": study.render,
        }
        cvae_key = units.add(
            "train-cvae",
            f"train-cvae/{cvae.config}",
            spec,
            (collect.key,),
            config=resolved,
            mazes=data["held_out"],
            device=device(),
        ).key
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
                        "render": study.render,
                    }
                    inputs = (cvae_key,) if component == "controller" and cvae_key else ()
                    name = f"train/{component}/{method.name}/{group.name}/seed{seed}"
                    resolved = _resolved(component, base.config, changes)
                    trained[component] = units.add(
                        "train",
                        name,
                        spec,
                        inputs,
                        config={
                            **resolved,
                            "mazes": group.train,
                            "env": study.env,
                            "render": study.render,
                        },
                        mazes=group.train,
                        precision=_precision(resolved["precision"], device())
                        if "precision" in resolved
                        else None,
                        device=device(),
                    ).key
                for noise in (r for n in study.noise for r in n.realisations()):
                    spec = {
                        "method": method.model_dump(),
                        "group": group.name,
                        "mazes": group.evaluate,
                        "noise": noise,
                        "seed": seed,
                        "evaluation": study.evaluation.model_dump(),
                        "env": study.env,
                        "trained": trained,
                        "navigator": study.navigator,
                        "navigator_options": study.navigator_options,
                        "render": study.render,
                    }
                    tag = f"q{noise['proportion']:g}-{noise['kind']}"
                    tag += f"-draw{noise['seed']}" if noise["seed"] else ""
                    name = f"evaluate/{method.name}/{group.name}/{tag}/seed{seed}"
                    unit = units.add(
                        "evaluate",
                        name,
                        spec,
                        tuple(sorted(set(trained.values()))),
                        mazes=group.evaluate,
                        # A checkpoint's network runs at the precision its config resolves to
                        # here; ``auto`` is every named config's setting.
                        precision=_precision("auto", device(True)) if trained else None,
                        device=device(True) if trained else "cpu",
                        code={
                            **plugin_code(method.registry_name, method.entry),
                            **noise_code(noise["kind"]),
                        },
                    )
                    evaluations.append(unit.key)
    report = {
        "study": study.name,
        "title": study.report_title,
        "claims": list(study.claims),
        "table": study.paper.table,
        "training": study.training_mazes(),
    }
    units.add("report", f"report/{study.name}", report, tuple(evaluations))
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
