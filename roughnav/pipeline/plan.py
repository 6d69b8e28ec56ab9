"""Know a study's cost before it runs: every unit still to compute, with its estimated time on
this machine, the total, and the wall time at a number of workers.

A unit's work is counted in its stage's own measure (``work``): views collected, samples a
training run learns from (CVAE: epochs times views; the baselines: updates times the batch
size), panoramas the controller's updates encode (each batch encodes its distinct panoramas
once, so an update costs more in a larger maze: ``encoded_panoramas``), the steps an
evaluation's episodes take: at each distance its mazes have, the episodes times the mean
length episodes of that kind of evaluation took at that distance in the evaluations finished
on this machine (``record_episode_steps``), or times the step budget, the most they can take,
where none has finished yet. Seconds per measure come from a calibration on this machine
(``calibrate``): the study's own ``smoke`` profile run twice in a scratch workspace, at its
size and at twice its steps, epochs, views and tasks, so each kind of unit gives a fixed cost
(start-up, a first evaluation) and a cost per measure (a line through its points).
Calibrations are kept per machine kind (CPU model, torch capability, threads, precision) under
the cache directory; a study whose kinds of unit are all calibrated plans at once.

An estimate is a straight line through a small calibration: panoramas of mazes not yet
rendered, episodes longer or shorter than the ones seen before and a machine busy with other
work all move the measured time; it is meant to tell minutes from hours from days.
"""

from __future__ import annotations

import functools
import heapq
import json
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from roughnav.errors import RoughnavError
from roughnav.pipeline.graph import Pipeline
from roughnav.pipeline.schema import Study
from roughnav.pipeline.units import Unit, expand
from roughnav.pipeline.workspace import Workspace

#: The calibration's second run scales the smoke profile's work by this factor.
SCALE = 2
#: The format of a stored calibration.
FORMAT = 2


@dataclass(frozen=True)
class Work:
    """What one unit does, in its stage's own measure."""

    kind: str
    """What calibrates it: 'collect', 'train-cvae', 'train/controller/discrete', ...,
    'evaluate/our-oracle/discrete', 'report'."""
    amount: float
    measure: str
    """'views', 'samples', 'panoramas', 'episode steps' or 'reports'."""


#: Config fields of a training component's update cadence: env steps per update, and
#: gradient steps per update (the controller and Map Planner say ``update_every``, SB3's HER
#: ``train_freq`` and ``gradient_steps``).
_CADENCE = ("update_every", "train_freq")


def samples(config: dict[str, Any]) -> float:
    """The replay samples a training run learns from: updates times the batch size."""
    every = next((config[k] for k in _CADENCE if k in config), 1)
    updates = max(0, config["total_steps"] - config.get("learning_starts", 0)) / every
    return updates * config.get("gradient_steps", 1) * config["batch_size"]


#: An update's own work besides encoding (heads, loss, optimiser), in encoded panoramas per
#: row of the batch: measured on the quick config at 7x7 and 15x15, where an update took
#: 0.05 s plus 3.5 ms a distinct panorama on one core (so 0.05 / 0.0035 / 128 rows).
ROW_WORK = 0.11


def expected_distinct(items: float, draws: float) -> float:
    """The expected number of distinct items among ``draws`` uniform draws from ``items``."""
    return float(items * -np.expm1(-draws / items)) if items > 0 else 0.0


def encoded_panoramas(config: dict[str, Any], cells: int, env: str, relabels: bool) -> float:
    """The panoramas a controller's training encodes, in all its updates: per update the
    expected distinct ones among observations, next observations (cells in the discrete env,
    replay frames, all distinct, in the continuous one) and goals (true ones, or a pooled
    generated one with the relabel proportion when a CVAE is given), plus ``ROW_WORK`` a row.
    """
    rows = config["batch_size"]
    relabel = config.get("relabel_proportion", 0.0) if relabels else 0.0
    true_goals = rows * (1 - relabel)
    if env == "continuous":
        per_update = 2 * rows + expected_distinct(cells, true_goals)
    else:
        per_update = expected_distinct(cells, 2 * rows + true_goals)
    pooled = cells * config.get("pool_size", 1)
    per_update += expected_distinct(pooled, rows * relabel) + ROW_WORK * rows
    return samples(config) / rows * per_update


@functools.lru_cache(maxsize=256)
def _free_cells(refs: tuple[str, ...]) -> int:
    """Free cells of the mazes the references name (built, or read from their files)."""
    from roughnav.pipeline.registry import resolve_mazes

    return sum(len(m.free_cells) for m in resolve_mazes(list(refs)))


@functools.lru_cache(maxsize=256)
def _diameters(refs: tuple[str, ...]) -> tuple[int, ...]:
    """The longest shortest path of each maze the references name."""
    from roughnav.pipeline.registry import resolve_mazes

    return tuple(
        int(m.distances[np.isfinite(m.distances)].max()) for m in resolve_mazes(list(refs))
    )


def evaluation_kind(spec: dict[str, Any]) -> str:
    """What calibrates an evaluate unit: 'evaluate/METHOD/ENV'."""
    method = spec["method"]
    return f"evaluate/{method.get('method') or method['name']}/{spec['env']}"


def episode_steps_path() -> Path:
    """Where the episode lengths of finished evaluations are kept (any machine kind)."""
    from roughnav.storage import cache_dir

    return cache_dir() / "calibration" / "episode-steps.json"


def load_episode_steps() -> dict[str, dict[int, dict[int, float]]]:
    """Per kind of evaluation, step budget and distance, the mean steps its finished
    episodes took (``record_episode_steps``)."""
    try:
        data = json.loads(episode_steps_path().read_text())
    except (OSError, ValueError):
        return {}
    return {
        kind: {
            int(budget): {int(d): total / count for d, (total, count) in by_d.items() if count}
            for budget, by_d in by_budget.items()
        }
        for kind, by_budget in data.items()
    }


def record_episode_steps(kind: str, budget: int, results: Any) -> None:
    """Add a finished evaluation's episodes (``steps`` per row, at each ``distance``) to the
    lengths plans read for its kind and step budget; a lock keeps two evaluations that
    finish together from losing one's."""
    from filelock import FileLock

    from roughnav.storage import atomic_write_text

    path = episode_steps_path()
    path.parent.mkdir(parents=True, exist_ok=True)
    with FileLock(str(path) + ".lock", timeout=30):
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError):
            data = {}
        by_d = data.setdefault(kind, {}).setdefault(str(int(budget)), {})
        for d, rows in results.groupby("distance"):
            total, count = by_d.get(str(int(d)), [0.0, 0])
            by_d[str(int(d))] = [total + float(rows.steps.sum()), count + int(len(rows))]
        atomic_write_text(path, json.dumps(data, indent=1, sort_keys=True))


def work(
    unit: Unit,
    by_key: dict[str, Unit],
    lengths: dict[str, dict[int, dict[int, float]]] | None = None,
) -> Work:
    """A unit's kind and amount of work (see the module's docstring).

    An evaluation's amount is the steps its episodes are expected to take: at each distance
    its mazes have, the episodes times the mean length in ``lengths`` (``load_episode_steps``)
    at its budget, or the budget where ``lengths`` has none; such a bound says
    'at most' in its measure (a calibration counts the steps its episodes took)."""

    config = unit.deps.get("config") or {}
    if unit.stage == "collect":
        return Work("collect", float(unit.spec["views"]), "views")
    if unit.stage == "train-cvae":
        views = next(by_key[k].spec["views"] for k in unit.inputs if by_key[k].stage == "collect")
        return Work("train-cvae", float(config["epochs"] * views), "samples")
    if unit.stage == "train":
        kind = f"train/{unit.spec['component']}/{unit.spec['env']}"
        if unit.spec["component"] == "controller":
            relabels = any(by_key[k].stage == "train-cvae" for k in unit.inputs)
            cells = _free_cells(tuple(unit.spec["mazes"]))
            amount = encoded_panoramas(config, cells, unit.spec["env"], relabels)
            return Work(kind, amount, "panoramas")
        return Work(kind, samples(config), "samples")
    if unit.stage == "evaluate":
        evaluation = unit.spec["evaluation"]
        kind = evaluation_kind(unit.spec)
        budget = evaluation["budget"]
        seen = (lengths or {}).get(kind, {}).get(budget, {})
        steps, bound = 0.0, False
        for diameter in _diameters(tuple(unit.spec["mazes"])):
            for d in evaluation["distances"]:
                if d > diameter:  # no pair of cells that far apart: no episode
                    continue
                bound |= d not in seen
                steps += evaluation["n_tasks"] * min(budget, seen.get(d, budget))
        return Work(kind, steps, "episode steps" + (" at most" if bound else ""))
    return Work(unit.stage, 1.0, f"{unit.stage}s")


@dataclass(frozen=True)
class Line:
    """Seconds of one kind of unit: ``fixed + per * amount``, from its calibration points."""

    fixed: float
    per: float
    points: tuple[tuple[float, float], ...] = ()

    def seconds(self, amount: float) -> float:
        """The estimate for an amount of work."""
        return self.fixed + self.per * amount

    @classmethod
    def through(cls, points: list[tuple[float, float]]) -> Line:
        """The least-squares line through (amount, seconds) points, erring long where the
        points cannot give both costs: a line that would cross zero (the cost per amount
        rising faster than the points' own ratio, as it does where a larger batch encodes
        more slowly a panorama) keeps its slope and drops the negative fixed cost; one that
        would slope down (the points too close for the cost per amount to show, or noise)
        becomes the line through the origin."""
        points = [(float(x), float(y)) for x, y in points]
        xs = [x for x, _ in points]
        ys = [y for _, y in points]
        mean_x, mean_y = sum(xs) / len(xs), sum(ys) / len(ys)
        spread = sum((x - mean_x) ** 2 for x in xs)
        if spread > 0:
            per = sum((x - mean_x) * (y - mean_y) for x, y in points) / spread
            fixed = mean_y - per * mean_x
            if per > 0:
                return cls(max(fixed, 0.0), per, tuple(points))
        return cls(0.0, sum(ys) / sum(xs) if sum(xs) else 0.0, tuple(points))


def machine_kind(threads: int) -> dict[str, str]:
    """What a calibration holds for: CPU model, torch capability, precision, threads, and
    the devices (and GPU) the training and evaluation units run on."""
    from roughnav.learned.device import device_info, device_setting, resolve_device
    from roughnav.learned.precision import probe_cpu, resolve_precision

    cpu = probe_cpu()
    kind = {
        "cpu_model": cpu.model,
        "cpu_capability": cpu.capability,
        "precision": resolve_precision("auto"),
        "threads": str(threads),
    }
    train, evaluation = resolve_device(device_setting()), resolve_device(device_setting(True))
    if train != "cpu" or evaluation != "cpu":  # a CPU-only kind keeps its stored calibration
        kind["precision"] = resolve_precision("auto", device=train)
        kind["devices"] = f"{train} / {evaluation}"
        kind["gpu"] = device_info(train if train != "cpu" else evaluation)["device_name"]
    return kind


def calibration_path(threads: int) -> Path:
    """Where this machine kind's calibration is kept."""
    import hashlib

    from roughnav.storage import cache_dir

    text = json.dumps(machine_kind(threads), sort_keys=True)
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    return cache_dir() / "calibration" / f"{digest}.json"


def load_calibration(threads: int) -> dict[str, Line]:
    """This machine kind's stored lines (none when absent or unreadable)."""
    path = calibration_path(threads)
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    if data.get("format") != FORMAT or data.get("machine") != machine_kind(threads):
        return {}
    return {
        kind: Line(v["fixed"], v["per"], tuple(map(tuple, v["points"])))
        for kind, v in data["lines"].items()
    }


def save_calibration(threads: int, lines: dict[str, Line]) -> Path:
    """Store (atomically) this machine kind's lines, merged over the stored ones."""
    from roughnav.storage import atomic_write_text

    merged = {**load_calibration(threads), **lines}
    data = {
        "format": FORMAT,
        "machine": machine_kind(threads),
        "lines": {
            kind: {"fixed": line.fixed, "per": line.per, "points": [list(p) for p in line.points]}
            for kind, line in sorted(merged.items())
        },
    }
    path = calibration_path(threads)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(data, indent=1))
    return path


def scaled(study: Study, factor: int) -> Study:
    """A study with ``factor`` times the steps, epochs, views and tasks."""
    from roughnav.pipeline.registry import component_config

    components = {}
    for name, component in study.components.items():
        resolved = component_config(name, component.config, component.changes)
        changes = dict(component.changes)
        for key in ("total_steps", "epochs"):
            if hasattr(resolved, key):
                changes[key] = getattr(resolved, key) * factor
        if hasattr(resolved, "eval_every"):  # as many curve points as before
            changes["eval_every"] = resolved.eval_every * factor
        components[name] = component.model_copy(update={"changes": changes})
    data = study.cvae_data.model_copy(update={"views": study.cvae_data.views * factor})
    evaluation = study.evaluation.model_copy(update={"n_tasks": study.evaluation.n_tasks * factor})
    return study.model_copy(
        update={"components": components, "cvae_data": data, "evaluation": evaluation}
    )


def _points(study: Study, pipeline: Pipeline, workspace: Workspace) -> dict[str, list]:
    """Run a study in a workspace; (amount, seconds) per kind of unit it computed."""
    import pandas as pd

    from roughnav.pipeline.runner import run_study

    summary = run_study(study, pipeline, workspace)
    if summary.failed:
        name = summary.failed[0]
        last = (summary.errors.get(name) or "").strip().splitlines()[-1:] or ["failed"]
        raise RoughnavError(
            f"calibrating {study.name}'s smoke profile: unit {name} failed: {last[0]}"
        )
    units = expand(study, pipeline)
    by_key = {u.key: u for u in units}
    points: dict[str, list] = {}
    for unit in units:
        manifest = workspace.manifest(unit)
        if manifest is None or manifest.get("seconds") is None:
            continue
        job = work(unit, by_key)
        amount = job.amount
        if unit.stage == "evaluate":  # the steps its episodes took, not their budget
            results = pd.read_parquet(workspace.unit_dir(unit) / "results.parquet")
            amount = float(results["steps"].sum())
        points.setdefault(job.kind, []).append((amount, float(manifest["seconds"])))
    return points


def calibrate(smoke: Study, pipeline: Pipeline, threads: int) -> dict[str, Line]:
    """Time a study's smoke profile at its size and at ``SCALE`` times it on this machine,
    in a scratch workspace with warm panoramas, and store a line per kind of unit."""
    from roughnav.pipeline.registry import resolve_mazes
    from roughnav.sim import default_cache

    execution = smoke.execution.model_copy(update={"threads": threads})
    smoke = smoke.model_copy(update={"execution": execution})
    refs = [r for g in smoke.groups for r in (*g.train, *g.evaluate)]
    for maze in resolve_mazes([*refs, *smoke.cvae_data.mazes, *smoke.cvae_data.held_out]):
        default_cache().get(maze)  # rendering is a maze's one-off cost, not the units'
    points: dict[str, list] = {}
    with tempfile.TemporaryDirectory(prefix="roughnav-calibrate-") as scratch:
        for factor in (1, SCALE):
            ws = Workspace(Path(scratch) / f"x{factor}")
            for kind, found in _points(scaled(smoke, factor), pipeline, ws).items():
                points.setdefault(kind, []).extend(found)
    lines = {kind: Line.through(found) for kind, found in points.items()}
    save_calibration(threads, lines)
    return lines


@dataclass(frozen=True)
class PlannedUnit:
    """One unit of the plan."""

    name: str
    stage: str
    work: Work
    status: str
    """'to compute', 'cached' or, in a search's plan, 'earlier trial'."""
    seconds: float | None
    """The estimate (None for a kind the calibration lacks; 0 for a cached unit)."""
    inputs: tuple[str, ...]


def plan_units(
    study: Study, pipeline: Pipeline, workspace: Workspace, lines: dict[str, Line]
) -> list[PlannedUnit]:
    """Every unit of a study with its work, whether it is cached and its estimated time."""
    return _plan_of(expand(study, pipeline), workspace, lines)


def _plan_of(
    units: list[Unit],
    workspace: Workspace,
    lines: dict[str, Line],
    earlier: set[str] | frozenset[str] = frozenset(),
) -> list[PlannedUnit]:
    """Units with their work, status and estimate; those keyed in ``earlier`` are planned
    already (status 'earlier trial', no time of their own)."""
    by_key = {u.key: u for u in units}
    lengths = load_episode_steps()
    planned = []
    for unit in units:
        job = work(unit, by_key, lengths)
        if unit.key in earlier:
            status, seconds = EARLIER, 0.0
        elif workspace.check(unit)[0] is not None:
            status, seconds = "cached", 0.0
        else:
            line = lines.get(job.kind)
            status, seconds = "to compute", line.seconds(job.amount) if line else None
        inputs = tuple(by_key[k].name for k in unit.inputs)
        planned.append(PlannedUnit(unit.name, unit.stage, job, status, seconds, inputs))
    return planned


#: The status of a search's unit that an earlier trial computes (a shared CVAE, a value
#: visited twice).
EARLIER = "earlier trial"


@dataclass(frozen=True)
class PlannedTrial:
    """One trial of a search's plan: its values and the units it runs."""

    params: dict[str, Any]
    units: list[PlannedUnit]


def plan_search(
    study: Study, pipeline: Pipeline, workspace: Workspace, lines: dict[str, Line]
) -> list[PlannedTrial]:
    """The trials a study's ``tune:`` search would run (``planned_params``), each with the
    units it needs; a unit an earlier trial computes is marked so and costs nothing again."""
    from roughnav.pipeline.runner import needed_units
    from roughnav.pipeline.tuning import planned_params, trial_study, trial_targets

    if study.tune is None:
        raise RoughnavError(f"study {study.name!r} has no 'tune:' section to plan")
    earlier: set[str] = set()
    trials = []
    for params in planned_params(study.tune):
        units = needed_units(
            expand(trial_study(study, params), pipeline), trial_targets(study.tune)
        )
        trials.append(PlannedTrial(params, _plan_of(units, workspace, lines, earlier)))
        earlier.update(u.key for u in units)
    return trials


def search_summary(trials: list[PlannedTrial], workers: list[int]) -> dict[str, Any]:
    """A search's totals (as ``plan_summary``'s, over its distinct units) with its wall time
    at each worker count: one trial at a time, as a ``roughnav tune`` process runs them."""
    units = [u for t in trials for u in t.units if u.status != EARLIER]
    summary = plan_summary(units, [])
    summary["n_trials"] = len(trials)
    summary["wall_seconds"] = {str(n): sum(wall_time(t.units, n) for t in trials) for n in workers}
    return summary


def needed_kinds(study: Study, pipeline: Pipeline, workspace: Workspace) -> set[str]:
    """The kinds of unit a study still has to compute."""
    return {u.work.kind for u in plan_units(study, pipeline, workspace, {}) if u.status != "cached"}


def wall_time(planned: list[PlannedUnit], workers: int) -> float:
    """Seconds until the last unit ends with ``workers`` running units as their inputs allow
    (each slot takes the next ready unit in the plan's order; unknown estimates count 0)."""
    finish: dict[str, float] = {}
    slots = [0.0] * max(1, workers)
    heapq.heapify(slots)
    for unit in planned:  # inputs come before their consumers
        free = heapq.heappop(slots)
        ready = max([finish[name] for name in unit.inputs if name in finish], default=0.0)
        start = max(free, ready)
        finish[unit.name] = start + (unit.seconds or 0.0)
        heapq.heappush(slots, finish[unit.name])
    return max(finish.values(), default=0.0)


def plan_summary(planned: list[PlannedUnit], workers: list[int]) -> dict[str, Any]:
    """The totals: units to compute and cached, summed estimate, kinds not calibrated, and
    the wall time at each worker count."""
    todo = [u for u in planned if u.status == "to compute"]
    unknown = sorted({u.work.kind for u in todo if u.seconds is None})
    return {
        "to_compute": len(todo),
        "cached": len(planned) - len(todo),
        "seconds": sum(u.seconds or 0.0 for u in todo),
        "uncalibrated": unknown,
        "wall_seconds": {str(n): wall_time(planned, n) for n in workers},
    }


def default_threads(study: Study, workers: int = 1) -> int:
    """The threads each unit of a run would get (as ``study run`` chooses them)."""
    from roughnav.pipeline.runner import _threads

    return _threads(study, workers)
