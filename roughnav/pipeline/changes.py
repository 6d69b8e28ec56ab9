"""Why a unit is pending: what differs from the same unit computed under an older key."""

from __future__ import annotations

import json
from typing import Any

from roughnav.pipeline.units import Unit


def _flat(d: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(d, dict):
        out: dict[str, Any] = {}
        for k, v in d.items():
            out.update(_flat(v, f"{prefix}{k}."))
        return out
    return {prefix.rstrip("."): d}


def _short(value: Any) -> str:
    text = str(value)
    return text if len(text) <= 40 else text[:37] + "..."


class Change(str):
    """One difference, as its line reads, with the kind of dependency that differs and its name.

    ``kind`` is one of ``config``, ``file``, ``code``, ``library``, ``precision``, ``device``,
    ``spec``,
    ``input`` or ``unrecorded``; ``name`` is the config key, file path, code name (``roughnav/
    evaluation``, a stage module), library or input unit. A ``str``, so lines join and serialise
    as before."""

    kind: str
    name: str

    def __new__(cls, line: str, kind: str = "", name: str = "") -> Change:
        """The line, tagged with its kind and name."""
        change = super().__new__(cls, line)
        change.kind, change.name = kind, name
        return change


def as_stored(value: Any) -> Any:
    """A value as a manifest holds it (JSON: tuples become lists)."""
    return json.loads(json.dumps(value, default=str))


def what_changed(unit: Unit, old: dict[str, Any], names: dict[str, str]) -> list[Change]:
    """Lines naming each difference between a unit and an older manifest of the same name.

    ``names`` maps input keys to unit names (of the current study). The unit's deps and spec
    are compared as a manifest stores them (a config's tuple is a list there).
    """
    deps = old.get("deps")
    if not deps:
        line = "computed by a roughnav that recorded no dependencies (before keys hashed them)"
        return [Change(line, "unrecorded")]
    reasons: list[Change] = []
    current = as_stored({"deps": unit.deps, "spec": unit.spec})
    before, now = _flat(deps.get("config", {})), _flat(current["deps"].get("config", {}))
    for key in sorted(set(before) | set(now)):
        if key.startswith("trained."):  # input unit keys: named below as changed inputs
            continue
        if before.get(key) != now.get(key):
            line = f"config {key}: {_short(before.get(key, '-'))} -> {_short(now.get(key, '-'))}"
            reasons.append(Change(line, "config", key))
    old_files, new_files = deps.get("files", {}), current["deps"].get("files", {})
    for path in sorted(set(old_files) | set(new_files)):
        if old_files.get(path) != new_files.get(path):
            reasons.append(Change(f"input file {path} changed", "file", path))
    old_code, new_code = deps.get("code", {}), current["deps"].get("code", {})
    for package in sorted(set(old_code) | set(new_code)):
        if old_code.get(package) != new_code.get(package):
            reasons.append(Change(f"code of {package} changed", "code", package))
    old_libs, new_libs = deps.get("libraries", {}), current["deps"].get("libraries", {})
    for name in sorted(set(old_libs) | set(new_libs)):
        if old_libs.get(name) != new_libs.get(name):
            line = f"{name} {old_libs.get(name, '-')} -> {new_libs.get(name, '-')}"
            reasons.append(Change(line, "library", name))
    if deps.get("precision") != current["deps"].get("precision"):
        line = f"precision {deps.get('precision')} -> {unit.deps.get('precision')}"
        reasons.append(Change(line, "precision"))
    old_device, new_device = deps.get("device", "cpu"), current["deps"].get("device", "cpu")
    if old_device != new_device:
        reasons.append(Change(f"device {old_device} -> {new_device}", "device"))
    if old.get("spec") != current["spec"] and not reasons:
        reasons.append(Change("spec changed", "spec"))
    for key in sorted(set(unit.inputs) - set(old.get("inputs", []))):
        name = names.get(key, key[:16])
        reasons.append(Change(f"input {name} changed", "input", name))
    return reasons
