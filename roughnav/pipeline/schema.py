"""The study schema: every key of a study file, its type, default and meaning (pydantic).

A study names the paper section, figure or table and claim ids it reproduces, and declares
its mazes (groups of training and evaluation mazes), map noise, env, methods, component
configs, training seeds and evaluation protocol. ``roughnav.pipeline.study`` loads a file
and applies a profile; the docs' study-file reference is generated from these models.
"""

from __future__ import annotations

import re
from typing import Annotated, Any, Literal

from pydantic import (
    Field,
    ValidationInfo,
    field_validator,
    model_validator,
)

from roughnav.claims import claim_ids
from roughnav.env_kind import ENVS, EnvKind
from roughnav.errors import RoughnavError
from roughnav.maze import STYLES
from roughnav.pipeline.fields import MazeRefs, Seed, Strict
from roughnav.pipeline.registry import (
    COMPONENT_CONFIGS,
    check_component_changes,
    check_method_options,
    method_kind,
)
from roughnav.pipeline.tune_schema import Tune
from roughnav.roughmap import NoiseKind, parse_noise_kind

DEFAULT_PROFILE = "quick"


#: A study's name: a plain identifier, since it names folders and MLflow experiments.
STUDY_NAME = r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$"


class PaperRef(Strict):
    """Where in the paper a study's result appears."""

    section: str
    """The paper section the study reproduces (e.g. "5.2", "Appendix A")."""
    figure: str | None = None
    """The figure it regenerates, where it has one."""
    table: str | None = None
    """The published table it is set beside (a key of ``claims.yaml``, e.g. table_larger_mazes)."""


class Component(Strict):
    """A named config of a learned part, with changes."""

    config: str
    """The named config (e.g. quick, paper, authors, default)."""
    changes: dict[str, Any] = {}
    """Fields changed over the named config, e.g. ``{total_steps: 6000}``."""


class MethodEntry(Strict):
    """One method of a study: a registry name, or a label over a registry method or plug-in."""

    name: str
    """The label in tables and figures (also the registry name unless ``method`` is given)."""
    method: str | None = None
    """The registry method (random, scripted, our-oracle, our-pred, her, map-planner)."""
    entry: str | None = None
    """A user's own method: 'module:object' (a Method, or a callable returning one)."""
    options: dict[str, Any] = {}
    """Evaluation options (planner, epsilon, Map Planner's planner settings, ...)."""
    train: dict[str, dict[str, Any]] = {}
    """Changes to component configs for this method only, e.g. {controller: {relabel: ...}}."""

    @property
    def registry_name(self) -> str:
        """The registry name this entry resolves to."""
        return self.method or self.name

    @model_validator(mode="after")
    def _resolvable(self) -> MethodEntry:
        if self.entry is not None and self.method is not None:
            raise ValueError("give either 'method' or 'entry', not both")
        method_kind(self.registry_name, self.entry)  # raises with the allowed names
        for component, changes in self.train.items():
            if component not in COMPONENT_CONFIGS:
                allowed = ", ".join(COMPONENT_CONFIGS)
                raise ValueError(f"train: unknown component {component!r}: use one of {allowed}")
            check_component_changes(component, None, changes)
        return self


class Group(Strict):
    """Training mazes and the mazes their results are measured on."""

    name: str
    """The group label in unit names, tables and figures."""
    train: MazeRefs = []
    """The training mazes: 'SIZE:SEEDS' (e.g. 13:0-4) or 'file:PATH'."""
    evaluate: Annotated[MazeRefs, Field(min_length=1)]
    """The mazes its methods are evaluated on."""


class Noise(Strict):
    """One map-noise setting of the evaluation."""

    proportion: Annotated[float, Field(ge=0.0, le=1.0)] = 0.0
    """The map-noise proportion q in [0, 1] (0: the exact map)."""
    kind: str = NoiseKind.FLIP.value
    """A built-in kind, ``module:function`` or a ``roughnav.noise`` entry point's name."""
    seed: Seed | list[Seed] = 0
    """The noise realisation(s): one seed, or a list of distinct seeds, each evaluated (a unit
    each) and pooled in the report, which also shows them one by one."""

    @field_validator("kind")
    @classmethod
    def _known_kind(cls, kind: str) -> str:
        return str(parse_noise_kind(kind))  # raises with the allowed names

    @field_validator("seed")
    @classmethod
    def _distinct(cls, seed: int | list[int]) -> int | list[int]:
        if isinstance(seed, list) and (not seed or len(set(seed)) != len(seed)):
            raise ValueError(f"a list of distinct noise seeds, got {seed!r}")
        return seed

    def realisations(self) -> list[dict[str, Any]]:
        """One unit spec's noise per realisation: {proportion, kind, seed}."""
        seeds = self.seed if isinstance(self.seed, list) else [self.seed]
        base = self.model_dump(mode="json")
        return [{**base, "seed": s} for s in seeds]


class CVAEData(Strict):
    """The CVAE's random-policy data (Appendix B) and its held-out quality mazes."""

    views: Annotated[int, Field(gt=0)] = 22_000
    """Views collected by random-policy episodes (the paper: 22,000)."""
    mazes: MazeRefs = ["5:0-9", "7:0-9", "9:0-9", "11:0-9", "13:0-9"]
    """The mazes the views come from (each maze a share in proportion to its cells)."""
    held_out: MazeRefs = ["13:10-12"]
    """Mazes the CVAE never sees, on which its patch fidelity is measured."""
    seed: Seed = 0
    """The seed of the data collection."""


class Evaluation(Strict):
    """The evaluation protocol (defaults: the paper's)."""

    distances: Annotated[list[Annotated[int, Field(gt=0)]], Field(min_length=1)] = [
        1,
        5,
        10,
        15,
        20,
        25,
        30,
        35,
        40,
        45,
        50,
    ]
    """The start-goal distances (shortest path, in tiles) evaluated."""
    n_tasks: Annotated[int, Field(gt=0, le=100_000)] = 50
    """Tasks a distance and maze."""
    budget: Annotated[int, Field(gt=0, le=1_000_000)] = 100
    """Env steps an episode may take."""
    task_seed: Seed = 0
    """The seed of the task sets."""


class Execution(Strict):
    """How units run."""

    threads: Annotated[int, Field(gt=0)] | None = None
    """torch threads per unit (default: the machine's cores / workers)."""
    resume_every_s: Annotated[float, Field(gt=0)] = 600.0
    """Seconds between a long unit's mid-run state writes (a controller's, HER's, Map
    Planner's or the CVAE's training, discrete env): a killed run takes up its last state
    instead of starting over."""
    resources: dict[str, dict[str, Annotated[float, Field(gt=0)]]] = {}
    """Dask resources the units of a stage ask for, by stage (``train: {MEM: 64e9}``): a
    unit runs only on a worker that offers them (``dask worker --resources``). A unit whose
    networks run on a GPU asks for ``GPU: 1`` besides. The local executor ignores them."""


class Study(Strict):
    """A resolved study (one profile applied)."""

    name: str
    """Names the study's folders and MLflow experiment: letters, digits, '_', '.', '-'."""
    title: str
    """The title of the study's report and figures."""
    paper: PaperRef
    """Where in the paper its result appears."""
    claims: list[str]
    """The ``claims.yaml`` ids the report gives a verdict on."""
    pipeline: str = "standard"
    """The stage graph, a file of the pipelines folder (not a path)."""
    env: Literal[ENVS] = EnvKind.DISCRETE.value
    """discrete (tile moves) or continuous (accelerations, pybullet physics)."""
    navigator: Literal["paper", "authors"] | None = None
    """The named navigator of every planning method (a method's own ``navigator`` option
    wins): paper (delete at the first failure, a fresh map per task, z sampled per view) or
    authors (the authors' code); none: the env's defaults (the authors' counts, z as the CVAE
    config has it)."""
    groups: Annotated[list[Group], Field(min_length=1)]
    """Training mazes and the mazes their results are measured on."""
    noise: Annotated[list[Noise], Field(min_length=1)] = [Noise()]
    """The map-noise settings each evaluation runs under."""
    methods: Annotated[list[MethodEntry], Field(min_length=1)]
    """The methods compared."""
    components: dict[str, Component] = {}
    """Named configs of the learned parts: cvae, controller, her, map-planner."""
    cvae_data: CVAEData = CVAEData()
    """The CVAE's training data."""
    seeds: Annotated[list[Seed], Field(min_length=1)] = [0]
    """Training seeds (a statistic over seeds is over distinct trained models)."""
    evaluation: Evaluation = Evaluation()
    """The evaluation protocol."""
    execution: Execution = Execution()
    """How units run (threads, mid-run state writes); in no key."""
    tune: Tune | None = None
    """An Optuna search for ``roughnav tune``."""
    navigator_options: dict[str, Any] = {}
    """Navigator settings for every planning method over the named navigator's
    (max_failures, persist_deletions, landmark_z, retry_epsilon, wall_cost); a method's options
    win."""
    render: Annotated[dict[str, Any], Field(validate_default=True)] = {}
    """The simulator's look for every unit (``roughnav.sim.RenderSettings`` fields over their
    defaults, e.g. ``{wall_textures: per-face}``)."""
    maze_style: Literal["labmaze", "paper"] = "labmaze"
    """The style of the generated mazes a plain 'SIZE:SEEDS' names: labmaze's default rooms
    and corridors, or the paper's corridor mazes (``roughnav.maze.corridors``)."""
    profile: str = DEFAULT_PROFILE
    """The profile applied (set by roughnav, not written in a file)."""

    @model_validator(mode="before")
    @classmethod
    def _styled(cls, data: Any) -> Any:
        """Under ``maze_style: paper``, plain 'SIZE:SEEDS' references become 'paper:SIZE:SEEDS'
        (in groups, cvae_data and tune.objective), so every unit names its mazes fully."""
        if not isinstance(data, dict) or data.get("maze_style", "labmaze") == "labmaze":
            return data
        style = data["maze_style"]

        def qualify(refs: Any) -> Any:
            if not isinstance(refs, list):
                return refs
            return [
                f"{style}:{r}"
                if isinstance(r, str)
                and not r.startswith("file:")
                and r.partition(":")[0] not in STYLES
                else r
                for r in refs
            ]

        data = dict(data)
        if isinstance(data.get("groups"), list):
            data["groups"] = [
                {**g, **{k: qualify(g.get(k)) for k in ("train", "evaluate") if k in g}}
                if isinstance(g, dict)
                else g
                for g in data["groups"]
            ]
        data["cvae_data"] = dict(data.get("cvae_data") or {})
        for key in ("mazes", "held_out"):
            data["cvae_data"][key] = qualify(
                data["cvae_data"].get(key, CVAEData.model_fields[key].default)
            )
        tune = data.get("tune")
        if (
            isinstance(tune, dict)
            and isinstance(tune.get("objective"), dict)
            and "mazes" in tune["objective"]
        ):
            objective = tune["objective"]
            data["tune"] = {
                **tune,
                "objective": {**objective, "mazes": qualify(objective.get("mazes"))},
            }
        return data

    @property
    def report_title(self) -> str:
        """The title of the study's report: its title and the paper section."""
        return f"{self.title} ({self.paper.section})"

    def training_mazes(self) -> dict[str, int]:
        """The number of training mazes per group (0 for an untrained group)."""
        from roughnav.pipeline.registry import count_mazes

        return {g.name: count_mazes(g.train) for g in self.groups}

    @field_validator("name")
    @classmethod
    def _plain_name(cls, name: str) -> str:
        if not re.fullmatch(STUDY_NAME, name):
            raise ValueError(
                f"{name!r} is not a plain name: use up to 64 letters, digits, '_', '.' or '-', "
                "starting with a letter or digit (it names folders and the MLflow experiment)"
            )
        return name

    @field_validator("claims")
    @classmethod
    def _claims(cls, ids: list[str]) -> list[str]:
        known = claim_ids()
        for claim in ids:
            if claim not in known:
                raise ValueError(f"unknown claim id {claim!r}: use one of {', '.join(known)}")
        return ids

    @field_validator("methods")
    @classmethod
    def _method_options(cls, methods: list[MethodEntry], info: ValidationInfo) -> list[MethodEntry]:
        """Each method's options bound against what it takes, with their types, before any
        unit runs (a navigator setting against the study's env and named navigator)."""
        env, navigator = info.data.get("env", EnvKind.DISCRETE.value), info.data.get("navigator")
        for method in methods:
            check_method_options(
                method.registry_name, method.entry, method.options, method.name, env, navigator
            )
        return methods

    @field_validator("components")
    @classmethod
    def _components(cls, components: dict[str, Component]) -> dict[str, Component]:
        for name, component in components.items():
            if name not in COMPONENT_CONFIGS:
                allowed = ", ".join(COMPONENT_CONFIGS)
                raise ValueError(f"unknown component {name!r}: use one of {allowed}")
            check_component_changes(name, component.config, component.changes)
        return components

    @field_validator("render")
    @classmethod
    def _render(cls, changes: dict[str, Any]) -> dict[str, Any]:
        """Every RenderSettings field, resolved (so a unit's key names its whole world)."""
        import dataclasses
        import json

        from roughnav.sim import render_settings_from

        settings = render_settings_from(changes)  # ValueError names the key or value
        return json.loads(json.dumps(dataclasses.asdict(settings)))

    @field_validator("navigator_options")
    @classmethod
    def _navigator_options(cls, options: dict[str, Any]) -> dict[str, Any]:
        from roughnav.evaluation.methods import NAVIGATOR_SETTINGS, navigator_for

        allowed = set(NAVIGATOR_SETTINGS)
        unknown = sorted(set(options) - allowed)
        if unknown:
            raise ValueError(f"unknown key {unknown[0]!r}: use {', '.join(sorted(allowed))}")
        try:
            navigator_for(EnvKind.DISCRETE, dict(options))
        except RoughnavError as error:
            raise ValueError(str(error)) from None
        return options

    @model_validator(mode="after")
    def _consistent(self) -> Study:
        labels = [m.name for m in self.methods]
        if len(set(labels)) != len(labels):
            raise ValueError(f"methods: duplicate names in {labels}")
        names = [g.name for g in self.groups]
        if len(set(names)) != len(names):
            raise ValueError(f"groups: duplicate names in {names}")
        for method in self.methods:
            kind = method_kind(method.registry_name, method.entry)
            for component in kind.components:
                if component not in self.components:
                    raise ValueError(
                        f"method {method.name!r} needs components.{component} (a named config)"
                    )
            if kind.components and any(not g.train for g in self.groups):
                raise ValueError(f"method {method.name!r} is trained: every group needs 'train'")
        if self.tune is not None:
            self.tuned_method()  # raises with what is allowed
        return self

    def tuned_method(self) -> MethodEntry:
        """The method a tuning trial trains (``tune.method``, else the first trained one)."""
        trained = [m for m in self.methods if method_kind(m.registry_name, m.entry).components]
        wanted = self.tune.method if self.tune else None
        if wanted is None:
            if not trained:
                raise ValueError("tune: the study has no trained method to tune")
            method = trained[0]
        else:
            found = [m for m in trained if m.name == wanted]
            if not found:
                allowed = ", ".join(m.name for m in trained) or "none"
                raise ValueError(f"tune.method {wanted!r}: use a trained method ({allowed})")
            method = found[0]
        components = method_kind(method.registry_name, method.entry).components
        for key in self.tune.space if self.tune else {}:
            component = key.partition(".")[0]
            if component not in components or component == "cvae":
                allowed = ", ".join(c for c in components if c != "cvae")
                raise ValueError(
                    f"tune.space: {key!r}: method {method.name!r} trains {allowed}, not {component}"
                )
        return method


class StudyFile(Strict):
    """The file: a study's defaults plus its profiles."""

    study: dict[str, Any]
    """The study's defaults (the keys of a study, below)."""
    default_profile: str = DEFAULT_PROFILE
    """The profile a run takes without --profile."""
    profiles: dict[str, dict[str, Any]] = {}
    """Profiles, each deep-merged over the defaults (dicts merge; lists and values replace)."""

    @model_validator(mode="after")
    def _default_exists(self) -> StudyFile:
        if self.default_profile not in self.profiles:
            allowed = ", ".join(self.profiles) or "none defined"
            raise ValueError(
                f"default_profile {self.default_profile!r} is not in profiles ({allowed})"
            )
        return self
