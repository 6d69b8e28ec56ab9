"""``roughnav navigate`` and ``roughnav evaluate``: the planner and the evaluation protocol."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import typer
from rich.console import Console
from rich.table import Table

from roughnav.cli.parsing import parse_cell, parse_int_list
from roughnav.env_kind import ENVS, EnvKind, check_env
from roughnav.errors import RoughnavError
from roughnav.maze.specs import parse_generated_ref


def _navigator_config(
    planner: str, reach_signal: str, steps_per_landmark: int, budget: int, wall_cost: float | None
):
    from roughnav.evaluation.methods import navigator_for

    options = {
        "planner": planner,
        "reach_signal": reach_signal,
        "steps_per_landmark": steps_per_landmark,
        "budget": budget,
    }
    if wall_cost is not None:
        options["wall_cost"] = wall_cost
    return navigator_for(EnvKind.DISCRETE, options)


def navigate(
    size: int = typer.Argument(..., help="Odd maze size 5..21."),
    seed: int = typer.Argument(..., help="labmaze seed."),
    start: str = typer.Option(..., "--start", help="ROW,COL of the start."),
    goal: str = typer.Option(..., "--goal", help="ROW,COL of the goal."),
    planner: str = typer.Option("dynamic", "--planner", help="dynamic | open-loop | none."),
    controller: str = typer.Option("scripted", "--controller", help="scripted | random."),
    reach_signal: str = typer.Option("oracle", "--reach-signal", help="oracle | pred."),
    fail_edges: float = typer.Option(
        0.0, "--fail-edges", help="Fraction of directed edges the scripted controller fails on."
    ),
    noise: float = typer.Option(0.0, "--noise", help="Map-noise proportion q."),
    noise_kind: str = typer.Option(
        "flip",
        "--noise-kind",
        help="Map-noise kind: flip, mixed, wall-to-corridor, corridor-to-wall, or a plug-in.",
    ),
    run_seed: int = typer.Option(0, "--seed", help="Seed of failing edges, noise, randomness."),
    budget: int = typer.Option(100, "--budget", help="Env steps."),
    wall_cost: float | None = typer.Option(
        None, "--wall-cost", help="Try believed walls at this cost (beyond the paper)."
    ),
    out: Path | None = typer.Option(None, "--out", help="Rollout figure (PNG)."),
    topomap_out: Path | None = typer.Option(None, "--topomap-out", help="Topological map PNG."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Run one navigation episode with scripted instruments and draw its rollout."""
    from roughnav.envs import DiscreteMazeEnv
    from roughnav.evaluation import EvaluationConfig, rough_map_for
    from roughnav.maze import generate_maze
    from roughnav.planning import (
        GroundTruthGenerator,
        RandomController,
        ScriptedController,
        TopologicalMap,
        run_lockstep,
        sample_failing_edges,
    )
    from roughnav.planning import navigate as navigate_episode
    from roughnav.report.planning_figures import rollout_figure, topomap_figure
    from roughnav.roughmap import check_proportion, parse_noise_kind

    maze = generate_maze(size, seed)
    start_cell = maze.require_free(parse_cell(start, "--start"), "--start")
    goal_cell = maze.require_free(parse_cell(goal, "--goal"), "--goal")
    config = _navigator_config(planner, reach_signal, 1, budget, wall_cost)
    check_proportion(fail_edges)
    eval_config = EvaluationConfig(
        noise=check_proportion(noise), noise_kind=parse_noise_kind(noise_kind), noise_seed=run_seed
    )
    env = DiscreteMazeEnv(maze=maze, max_steps=budget)
    if controller == "scripted":
        failing = sample_failing_edges(maze, fail_edges, run_seed)
        agent = ScriptedController(maze, env.panoramas, failing, seed=run_seed)
    elif controller == "random":
        if fail_edges:
            raise RoughnavError("--fail-edges applies to --controller scripted only")
        agent = RandomController(seed=run_seed)
    else:
        raise RoughnavError(f"unknown controller {controller!r}: use scripted or random")
    roughmap = rough_map_for(maze, eval_config)
    topomap = TopologicalMap(roughmap, config.max_failures, config.wall_cost)
    generator = GroundTruthGenerator(maze, env.panoramas)
    episode = navigate_episode(env, topomap, generator, config, start_cell, goal_cell)
    record = run_lockstep([episode], agent)[0]
    written = []
    if out is not None:
        written.append(str(rollout_figure(maze, roughmap, record, out)))
    if topomap_out is not None:
        written.append(str(topomap_figure(maze, roughmap, topomap.export(), topomap_out)))
    summary = {
        "maze": maze.name,
        "distance": maze.distance(start_cell, goal_cell),
        "success": record.success,
        "outcome": record.outcome,
        "steps": record.steps,
        "replans": record.replans,
        "deleted_edges": record.deleted_edges,
        "failed_landmarks": [list(c) for c in record.failed_landmarks],
        "trajectory": [list(c) for c in record.trajectory],
        "figures": written,
    }
    if as_json:
        typer.echo(json.dumps(summary))
        return
    typer.echo(
        f"{maze.name} {start_cell} -> {goal_cell} (distance {summary['distance']}): "
        f"{'success' if record.success else 'failure'} ({record.outcome}) in {record.steps} "
        f"steps, {record.replans} replans, {record.deleted_edges} edges deleted"
    )
    for path in written:
        typer.echo(f"wrote {path}")


def evaluate(
    method: str = typer.Option(
        ...,
        "--method",
        help="random | scripted | our-oracle | our-pred | her | map-planner, or a declared "
        "plug-in module:object.",
    ),
    mazes: list[str] = typer.Option(
        ..., "--mazes", help="SIZE:SEEDS (e.g. 15:0-4) or file:PATH (a glob too); repeatable."
    ),
    distances: str = typer.Option("1,5,10,15,20,25,30,35,40,45,50", "--distances"),
    tasks: int = typer.Option(50, "--tasks", help="Start-goal pairs per distance and maze."),
    task_seed: int = typer.Option(0, "--seed", help="Seed of the task sets."),
    train_seeds: str = typer.Option("0", "--train-seeds", help="Training seeds, e.g. 0,1,2."),
    planner: str | None = typer.Option(None, "--planner", help="dynamic | open-loop | none."),
    reach_signal: str = typer.Option("oracle", "--reach-signal", help="oracle | pred."),
    fail_edges: float | None = typer.Option(None, "--fail-edges", help="scripted: fail fraction."),
    noise: float = typer.Option(0.0, "--noise", help="Map-noise proportion q."),
    noise_kind: str = typer.Option(
        "flip",
        "--noise-kind",
        help="Map-noise kind: flip, mixed, wall-to-corridor, corridor-to-wall, or a plug-in.",
    ),
    env: str = typer.Option(EnvKind.DISCRETE.value, "--env", help=" | ".join(ENVS) + "."),
    budget: int = typer.Option(100, "--budget", help="Env steps per episode."),
    controller: list[Path] | None = typer.Option(
        None, "--controller", help="our-*: controller .pt, one per training seed (repeatable)."
    ),
    cvae: Path | None = typer.Option(None, "--cvae", help="our-*: CVAE checkpoint."),
    checkpoint: list[Path] | None = typer.Option(
        None,
        "--checkpoint",
        help="her | map-planner: a trained checkpoint, one per training seed (repeatable).",
    ),
    train_config: str | None = typer.Option(
        None, "--train-config", help="her | map-planner: train first with this named config."
    ),
    train_mazes: list[str] | None = typer.Option(
        None, "--train-mazes", help="Mazes to train in (default: the first evaluation maze)."
    ),
    train_out: Path | None = typer.Option(
        None, "--train-out", help="Folder for the trained checkpoint (default runs/METHOD)."
    ),
    epsilon: float = typer.Option(0.0, "--epsilon", help="her: epsilon-greedy evaluation."),
    navigator: str | None = typer.Option(
        None, "--navigator", help="scripted | our-*: a named navigator, paper | authors."
    ),
    wall_cost: float | None = typer.Option(
        None,
        "--wall-cost",
        help="scripted | our-*: try believed walls at this cost (beyond the paper).",
    ),
    max_failures: int | None = typer.Option(
        None, "--max-failures", help="scripted | our-*: failures an edge survives (0: paper)."
    ),
    keep_map: bool | None = typer.Option(
        None,
        "--keep-map/--fresh-map",
        help="scripted | our-*: keep deletions across a block (authors) or rebuild per task.",
    ),
    retry_epsilon: float | None = typer.Option(
        None, "--retry-epsilon", help="scripted | our-*: random actions on an edge's retries."
    ),
    noise_seed: int = typer.Option(0, "--noise-seed", help="Seed of the map noise."),
    landmarks: str | None = typer.Option(
        None,
        "--landmarks",
        help="our-*: cvae (the method) | retrieval (beyond the paper) | truth (an instrument).",
    ),
    landmark_z: str | None = typer.Option(
        None,
        "--landmark-z",
        help="our-* with CVAE landmarks: checkpoint | zero | sample | zero-first.",
    ),
    retrieval_radius: int | None = typer.Option(
        None, "--retrieval-radius", help="--landmarks retrieval: window half-size (1: 3x3)."
    ),
    retrieval_temperature: float | None = typer.Option(
        None, "--retrieval-temperature", help="--landmarks retrieval: draw temperature (0)."
    ),
    out: Path | None = typer.Option(None, "--out", help="Results table (.parquet or .csv)."),
    figures: Path | None = typer.Option(None, "--figures", help="Folder for figures."),
    diagnose_out: Path | None = typer.Option(
        None, "--diagnose", help="Write the failure diagnosis (tables, figures) into this folder."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Evaluate a method on the paper's task sets; print success per distance."""
    from roughnav.evaluation import REGISTRY, EvaluationConfig, success_by_distance, write_table
    from roughnav.evaluation import evaluate as run_evaluation
    from roughnav.pipeline.registry import build_method, resolve_mazes
    from roughnav.roughmap import check_proportion, parse_noise_kind

    check_env(env)
    refs = [spec if spec.startswith("file:") else _labmaze_ref(spec) for spec in mazes]
    maze_list = resolve_mazes(refs)
    seeds = parse_int_list(train_seeds, "--train-seeds")
    options: dict = {}
    checkpoints: dict = {}
    spec = REGISTRY.get(method)  # None for a declared plug-in (module:object)
    _check_applies(method, spec, planner=planner, fail_edges=fail_edges, epsilon=epsilon)
    if spec is not None and spec.planner:
        options.update(planner=planner or "dynamic", reach_signal=reach_signal)
    if fail_edges is not None or _takes(spec, "fail_edges"):
        options["fail_edges"] = check_proportion(fail_edges or 0.0)
    if spec is not None and "controller" in spec.trains:
        checkpoints["controller"] = _per_seed(controller, seeds, "--controller", method)
        options.update(_landmark_options(landmarks, retrieval_radius, retrieval_temperature))
        if cvae is not None:
            checkpoints["cvae"] = str(cvae)
    if spec is not None and spec.checkpoint is not None:  # a baseline: trained or given
        if bool(checkpoint) == (train_config is not None):
            raise RoughnavError(f"--method {method} needs --checkpoint or --train-config (one)")
        if not checkpoint:
            default_train = mazes[0] if mazes[0].startswith("file:") else None
            checkpoint = [
                Path(
                    _train_baseline(
                        method,
                        train_config,
                        env,
                        train_mazes or [default_train or _first_labmaze(refs[0])],
                        (train_out or Path("runs") / method)
                        / (f"seed{seed}" if len(seeds) > 1 else ""),
                        seed,
                    )
                )
                for seed in seeds
            ]
        checkpoints[spec.checkpoint] = _per_seed(checkpoint, seeds, "--checkpoint", method)
    if _takes(spec, "epsilon"):
        options["epsilon"] = check_proportion(epsilon)
    planning = " or ".join(n for n, s in REGISTRY.items() if s.planner)
    landmarking = " or ".join(n for n, s in REGISTRY.items() if s.landmarks)
    if landmarks is not None and not (spec is not None and spec.landmarks):
        raise RoughnavError(f"--landmarks applies to --method {landmarking}")
    for flag, key, value in (
        ("--wall-cost", "wall_cost", wall_cost),
        ("--max-failures", "max_failures", max_failures),
        ("--keep-map/--fresh-map", "persist_deletions", keep_map),
        ("--retry-epsilon", "retry_epsilon", retry_epsilon),
    ):
        if value is not None:
            if not (spec is not None and spec.planner):
                raise RoughnavError(f"{flag} applies to --method {planning}")
            options[key] = value
    if landmark_z is not None:
        if not (spec is not None and spec.landmarks):
            raise RoughnavError(f"--landmark-z applies to --method {landmarking}")
        options["landmark_z"] = landmark_z
    config = EvaluationConfig(
        distances=parse_int_list(distances, "--distances"),
        n_tasks=tasks,
        task_seed=task_seed,
        budget=budget,
        noise=check_proportion(noise),
        noise_kind=parse_noise_kind(noise_kind),
        noise_seed=noise_seed,
        env=env,
    )
    if navigator is not None and not (spec is not None and spec.planner):
        raise RoughnavError(f"--navigator applies to --method {planning}")
    entry = method if ":" in method else None  # a declared plug-in, as a study's entry:
    label = method.rpartition(":")[2] if entry else method
    built = build_method(label, entry, label, options, env, checkpoints, navigator=navigator)
    result = run_evaluation(built, maze_list, config, seeds)
    if diagnose_out is not None:
        from roughnav.report.diagnosis import write_diagnosis
        from roughnav.report.failures import diagnose

        found = diagnose(result.results, result.edges)
        title = f"{method} on {', '.join(mazes)}"
        written_diagnosis = [str(p) for p in write_diagnosis(found, diagnose_out, title)]
    else:
        written_diagnosis = []
    pooled = success_by_distance(result.results, result.missing, by=("method",))
    written = []
    if out is not None:
        written.append(str(write_table(result.results, out)))
    if figures is not None:
        written.extend(_block_figures(result, figures))
    written.extend(written_diagnosis)
    missing = sorted(
        {(m, int(d)) for m, d in zip(result.missing.maze, result.missing.distance, strict=True)}
    )
    if as_json:
        payload = {
            "method": method,
            "mazes": [m.name for m in maze_list],
            "episodes": int(len(result.results)),
            "success_by_distance": {
                str(int(r.distance)): (None if r.missing else round(float(r["mean"]), 4))
                for _, r in pooled.iterrows()
            },
            "stderr_by_distance": {
                str(int(r.distance)): (None if r.missing else round(float(r.stderr), 4))
                for _, r in pooled.iterrows()
            },
            "missing": [[m, d] for m, d in missing],
            "files": written,
        }
        typer.echo(json.dumps(payload))
        return
    table = Table(title=f"{method}: success per distance over {len(maze_list)} mazes")
    for column in ("distance", "success", "stderr (seeds)", "episodes"):
        table.add_column(column, justify="right")
    for _, r in pooled.iterrows():
        if r.missing:
            table.add_row(str(int(r.distance)), "missing", "", "0")
        else:
            # The standard error is over training seeds; one seed has none to show.
            stderr = f"{r.stderr:.3f}" if r.seeds > 1 else "-"
            table.add_row(str(int(r.distance)), f"{r['mean']:.3f}", stderr, str(int(r.episodes)))
    Console().print(table)
    if missing:
        typer.echo(f"{len(missing)} (maze, distance) pairs missing: the mazes lack those distances")
    for path in written:
        typer.echo(f"wrote {path}")


def _takes(spec: Any, option: str) -> bool:
    """Whether a registry method's builder takes an option (by its signature)."""
    import inspect

    if spec is None:
        return False
    try:
        return option in inspect.signature(spec.build).parameters
    except (TypeError, ValueError):
        return False


def _check_applies(method: str, spec: Any, **flags: Any) -> None:
    """A one-line error for a method-specific flag given to a method that does not take it:
    --planner (planning methods), --fail-edges and --epsilon (the methods whose builders take
    them), read from the method registry."""
    from roughnav.evaluation import REGISTRY

    takers = {
        "planner": [n for n, s in REGISTRY.items() if s.planner],
        "fail_edges": [n for n, s in REGISTRY.items() if _takes(s, "fail_edges")],
        "epsilon": [n for n, s in REGISTRY.items() if _takes(s, "epsilon")],
    }
    for option, value in flags.items():
        if value and method not in takers[option]:
            flag = "--" + option.replace("_", "-")
            raise RoughnavError(f"{flag} applies to --method {' or '.join(takers[option])} only")


def _landmark_options(
    landmarks: str | None, retrieval_radius: int | None, retrieval_temperature: float | None
) -> dict:
    """our-* method options from --landmarks and the --retrieval-* flags (checked)."""
    options: dict = {}
    if landmarks is not None:
        options["landmarks"] = landmarks
    for key, value in (
        ("retrieval_radius", retrieval_radius),
        ("retrieval_temperature", retrieval_temperature),
    ):
        if value is not None:
            if landmarks != "retrieval":
                flag = "--" + key.replace("_", "-")
                raise RoughnavError(f"{flag} applies to --landmarks retrieval only")
            options[key] = value
    return options


PROBE_COLUMNS = {
    "edges": "edges",
    "step": "step",
    "reach_at_goal": "reached@goal",
    "reach_at_source": "reached@src",
    "edge": "edge",
    "wrong_patch": "wrong patch",
    "edge_exact_patch": "edge exact",
    "edge_wrong_patch": "edge wrong",
    "goal_dependent": "goal-dep.",
}
"""``roughnav probe``'s summary keys and their short table headers."""


def probe(
    method: str = typer.Option(..., "--method", help="our-oracle | our-pred | scripted."),
    mazes: list[str] = typer.Option(
        ..., "--mazes", help="SIZE:SEEDS (e.g. 13:0) or file:PATH (a glob too); repeatable."
    ),
    controller: Path | None = typer.Option(None, "--controller", help="our-*: controller .pt."),
    cvae: Path | None = typer.Option(None, "--cvae", help="our-* with --landmarks cvae: CVAE."),
    landmarks: str | None = typer.Option(
        None,
        "--landmarks",
        help="our-*: cvae (the method) | retrieval (beyond the paper) | truth (an instrument).",
    ),
    retrieval_radius: int | None = typer.Option(
        None, "--retrieval-radius", help="--landmarks retrieval: window half-size (1: 3x3)."
    ),
    retrieval_temperature: float | None = typer.Option(
        None, "--retrieval-temperature", help="--landmarks retrieval: draw temperature (0)."
    ),
    fail_edges: float | None = typer.Option(None, "--fail-edges", help="scripted: fail fraction."),
    navigator: str | None = typer.Option(
        None,
        "--navigator",
        help="A named navigator, paper | authors: its landmark z (sampled) and reach threshold.",
    ),
    noise: float = typer.Option(0.0, "--noise", help="Map-noise proportion q."),
    noise_kind: str = typer.Option(
        "flip",
        "--noise-kind",
        help="Map-noise kind: flip, mixed, wall-to-corridor, corridor-to-wall, or a plug-in.",
    ),
    noise_seed: int = typer.Option(0, "--noise-seed", help="Seed of the map noise."),
    seed: int = typer.Option(0, "--seed", help="Seed of the landmark draws."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Probe a controller's one-step calls on every edge with a method's landmarks."""
    from roughnav.evaluation import EvaluationConfig, rough_map_for
    from roughnav.evaluation.probe import probe_landmarks
    from roughnav.pipeline.registry import build_method, resolve_mazes
    from roughnav.roughmap import check_proportion, parse_noise_kind
    from roughnav.sim import default_cache

    options: dict = {}
    checkpoints: dict = {}
    if method in ("our-oracle", "our-pred"):
        if controller is None:
            raise RoughnavError(f"--method {method} needs --controller CHECKPOINT")
        if fail_edges is not None:
            raise RoughnavError("--fail-edges applies to --method scripted only")
        options.update(_landmark_options(landmarks, retrieval_radius, retrieval_temperature))
        checkpoints["controller"] = str(controller)
        if cvae is not None:
            checkpoints["cvae"] = str(cvae)
    elif method == "scripted":
        if controller is not None or cvae is not None or landmarks is not None:
            raise RoughnavError("--controller, --cvae and --landmarks apply to --method our-*")
        options["fail_edges"] = check_proportion(fail_edges or 0.0)
    else:
        raise RoughnavError(f"unknown --method {method!r}: use our-oracle, our-pred or scripted")
    config = EvaluationConfig(
        noise=check_proportion(noise),
        noise_kind=parse_noise_kind(noise_kind),
        noise_seed=noise_seed,
    )
    refs = [spec if spec.startswith("file:") else _labmaze_ref(spec) for spec in mazes]
    built = build_method(
        method, None, method, options, EnvKind.DISCRETE.value, checkpoints, navigator
    )
    rows = []
    for maze in resolve_mazes(refs):
        panoramas = default_cache().get(maze)
        roughmap = rough_map_for(maze, config)
        setup = built.setup(maze, roughmap, panoramas, 0)
        threshold = setup.navigator.reach_threshold
        found = probe_landmarks(
            setup.controller, setup.generator, maze, roughmap, panoramas, seed, threshold
        )
        rows.append({"maze": maze.name, **found.summary()})
    if as_json:
        typer.echo(json.dumps({"method": method, "mazes": rows}))
        return
    columns = [k for k in PROBE_COLUMNS if k in rows[0]]
    table = Table(title=f"{method}: one-step calls on every directed edge")
    table.add_column("maze")
    for column in columns:
        table.add_column(PROBE_COLUMNS[column], justify="right")
    for row in rows:
        cells = [
            f"{row[k]:.0f}" if k == "edges" else f"{row.get(k, float('nan')):.3f}" for k in columns
        ]
        table.add_row(row["maze"], *cells)
    Console().print(table)


def _labmaze_ref(spec: str) -> str:
    """The spec itself, checked with the --mazes wording of its errors ('SIZE:SEEDS', or
    'STYLE:SIZE:SEEDS' for a maze style such as paper:13:0-4)."""
    parse_generated_ref(spec, "--mazes")
    return spec


def _first_labmaze(ref: str) -> str:
    style, size, seeds = parse_generated_ref(ref, "--mazes")
    return f"{size}:{seeds[0]}" if style == "labmaze" else f"{style}:{size}:{seeds[0]}"


def _per_seed(paths: list[Path] | None, seeds: tuple[int, ...], flag: str, method: str):
    """One checkpoint per training seed: a path for one seed, {seed: path} for several."""
    if not paths:
        raise RoughnavError(f"--method {method} needs {flag} CHECKPOINT")
    if len(paths) != len(seeds):
        raise RoughnavError(
            f"--train-seeds {','.join(map(str, seeds))} needs one {flag} per seed, got "
            f"{len(paths)}: statistics over seeds need distinct trained models"
        )
    if len(seeds) == 1:
        return str(paths[0])
    return {seed: str(path) for seed, path in zip(seeds, paths, strict=True)}


def _train_baseline(
    method: str, config: str, env: str, mazes: list[str], out: Path, seed: int
) -> str:
    """Train a baseline with a named config (progress on stderr); its checkpoint path."""
    from roughnav.baselines.entry import BASELINE_TRAINING
    from roughnav.cli.train import _baseline_config, _progress
    from roughnav.pipeline.registry import COMPONENT_CONFIGS, resolve_mazes

    configs, run = COMPONENT_CONFIGS[method], BASELINE_TRAINING[method]

    name, cfg = _baseline_config(configs, method, config, env, seed)
    specs = resolve_mazes([m if m.startswith("file:") else _labmaze_ref(m) for m in mazes])
    with _progress() as bar:
        task = bar.add_task(f"train {method} ({name})", total=cfg.total_steps)
        summary = run(cfg, specs, out, progress=lambda n, t, row: bar.update(task, completed=n))
    return summary["checkpoint"]


def _block_figures(result, folder: Path) -> list[str]:
    """Per maze: the topological map of its longest-distance block and one of its rollouts."""
    from roughnav.report.planning_figures import rollout_figure, topomap_figure

    written = []
    longest: dict[tuple[str, int], object] = {}
    for block in result.blocks:
        key = (block.maze.name, block.train_seed)
        if key not in longest or block.distance > longest[key].distance:
            longest[key] = block
    for (name, seed), block in sorted(longest.items()):
        stem = f"{name}-seed{seed}-d{block.distance}"
        written.append(
            str(
                topomap_figure(
                    block.maze, block.roughmap, block.topomap, folder / f"{stem}-topomap.png"
                )
            )
        )
        # The most eventful episode: most replans, successes first.
        record = max(block.records, key=lambda r: (r.replans > 0, r.success, r.replans))
        written.append(
            str(rollout_figure(block.maze, block.roughmap, record, folder / f"{stem}-rollout.png"))
        )
    return written
