"""What the test modules share: the stage graph and the tiny studies they run, with the
functions that copy, change and write them (each test gets its own copy)."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import yaml

from roughnav.pipeline import expand, load_pipeline

ROOT = Path(__file__).resolve().parents[1]
PIPELINE = load_pipeline(ROOT / "pipelines" / "standard.yaml")
P = "controller.relabel_proportion"

#: Baselines only (random, scripted, a small Map Planner), two seeds: seconds to run.
TINY: dict[str, Any] = {
    "study": {
        "name": "tiny",
        "title": "tiny",
        "paper": {"section": "5.1"},
        "claims": ["seen-random"],
        "groups": [{"name": "g5", "train": ["5:0"], "evaluate": ["5:0", "5:1"]}],
        "methods": [
            {"name": "random"},
            {"name": "scripted"},
            {"name": "map-planner", "options": {"n_landmarks": 8}},
        ],
        "components": {"map-planner": {"config": "smoke", "changes": {"total_steps": 300}}},
        "seeds": [0, 1],
        "evaluation": {"distances": [1, 2], "n_tasks": 4, "budget": 10},
        "execution": {"threads": 1},
    },
    "default_profile": "smoke",
    "profiles": {"smoke": {}},
}


#: A study of untrained methods: a run takes seconds, and every fault below is its own.
UNTRAINED: dict[str, Any] = {
    "study": {
        "name": "faults",
        "title": "faults",
        "paper": {"section": "5.1"},
        "claims": ["seen-random"],
        "groups": [{"name": "g5", "evaluate": ["5:0", "5:1"]}],
        "methods": [{"name": "random"}, {"name": "scripted"}],
        "seeds": [0, 1],
        "evaluation": {"distances": [1, 2], "n_tasks": 4, "budget": 10},
        "execution": {"threads": 1},
    },
    "default_profile": "smoke",
    "profiles": {"smoke": {}},
}


# A few seconds a training unit: 5x5 maze, 80 env steps (40 updates of 8), a curve point every
# 40. The tests assert the search's mechanics, not what it finds.
TUNING: dict[str, Any] = {
    "study": {
        "name": "tiny_tune",
        "title": "tiny tuning",
        "paper": {"section": "Appendix D"},
        "claims": ["relabel-50"],
        "groups": [{"name": "g5", "train": ["5:0"], "evaluate": ["5:0"]}],
        "methods": [{"name": "our-oracle"}],
        "components": {
            "cvae": {"config": "default", "changes": {"epochs": 1}},
            "controller": {
                "config": "quick",
                "changes": {
                    "total_steps": 80,
                    "learning_starts": 40,
                    "eval_every": 40,
                    "eval_tasks": 10,
                    "batch_size": 8,
                    "pool_refresh": 80,
                },
            },
        },
        "cvae_data": {"views": 300, "mazes": ["5:0"], "held_out": ["5:1"]},
        "evaluation": {"distances": [1], "n_tasks": 2, "budget": 10},
        "execution": {"threads": 1},
        "tune": {
            "space": {P: {"type": "float", "low": 0.0, "high": 1.0}},
            "n_trials": 3,
            "seeds_per_trial": 2,
            "sampler": {"kind": "tpe", "seed": 7},
            "pruner": {"kind": "none"},
        },
    },
    "default_profile": "smoke",
    "profiles": {"smoke": {}},
}


def tiny_controller(**changes: Any) -> Any:
    """The ``tiny`` controller config (150 steps on batches of 8) with changes: what the
    tests that check training mechanics, resumes and bits train."""
    from roughnav.learned.controller import CONTROLLER_CONFIGS, with_changes

    return with_changes(CONTROLLER_CONFIGS["tiny"], **changes)


def study_copy(base: dict[str, Any], **study_changes: Any) -> dict[str, Any]:
    """A deep copy of a study document with keys of ``study:`` replaced."""
    doc = copy.deepcopy(base)
    doc["study"].update(study_changes)
    return doc


def write_study(folder: Path, doc: dict[str, Any], name: str | None = None) -> Path:
    """Write a study document as FOLDER/NAME (default: the study's name + .yaml)."""
    path = folder / (name or f"{doc['study']['name']}.yaml")
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def tiny_with(**study_changes: Any) -> dict[str, Any]:
    """The baselines-only tiny study with keys of ``study:`` replaced."""
    return study_copy(TINY, **study_changes)


def unit_keys(study: Any, fingerprint: Any = None) -> dict[str, str]:
    """Each unit's key by name (under an edited code fingerprint, when given)."""
    from roughnav.pipeline.fingerprint import code_fingerprint

    units = expand(study, PIPELINE, fingerprint or code_fingerprint)
    return {u.name: u.key for u in units}


def edited_packages(*edited: str) -> Any:
    """A code fingerprint as after an edit of the named roughnav subpackages."""
    from roughnav.pipeline.fingerprint import code_fingerprint

    def fingerprint(packages, run):
        digests = code_fingerprint(packages, run)
        for package in edited:
            if f"roughnav/{package}" in digests:
                digests[f"roughnav/{package}"] = "edited"
        return digests

    return fingerprint


def edited_module(module: str) -> Any:
    """A code fingerprint as after an edit of one stage module."""
    from roughnav.pipeline.fingerprint import code_fingerprint

    def fingerprint(packages, run):
        digests = code_fingerprint(packages, run)
        if module in digests:
            digests[module] = "edited"
        return digests

    return fingerprint
