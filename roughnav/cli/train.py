"""``roughnav train``: the CVAE generator and the controller, with progress bars."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from roughnav.cli.parsing import device_option, parse_device
from roughnav.env_kind import ENVS, EnvKind, check_env
from roughnav.errors import RoughnavError
from roughnav.learned.device import using_device
from roughnav.learned.precision import check_precision

#: The --mazes flag of every training command.
MAZES_HELP = "Training mazes: SIZE:SEEDS (labmaze), paper:SIZE:SEEDS or file:PATH."

PRECISION_DEFAULT = "auto"
PRECISION_HELP = "auto | float32 | bfloat16 (auto: bf16 only where the CPU runs it natively)."

train_app = typer.Typer(help="Train the learned components.", no_args_is_help=True)


def _progress() -> Progress:
    """Progress bars on stderr, so that --json output stays clean on stdout."""
    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total}"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=Console(stderr=True),
    )


@train_app.command("cvae")
def cvae(
    config: str = typer.Option("default", "--config", help="default | paper | authors."),
    epochs: int | None = typer.Option(None, "--epochs", help="Override the config's epochs."),
    views: int = typer.Option(22_000, "--views", help="Training views to collect."),
    seed: int = typer.Option(0, "--seed", help="Training seed."),
    out: Path = typer.Option(Path("runs/cvae"), "--out", help="Output folder."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
    device: str | None = device_option(),
) -> None:
    """Collect random-policy views, train the CVAE and report its quality."""
    device = parse_device(device)
    from dataclasses import replace

    from roughnav.learned.cvae import CVAE_CONFIGS, load_cvae
    from roughnav.learned.entry import HELD_OUT_MAZES, run_cvae_training
    from roughnav.maze import generate_maze
    from roughnav.report.cvae_figures import generation_figure

    if config not in CVAE_CONFIGS:
        raise RoughnavError(f"unknown CVAE config {config!r}: use one of {', '.join(CVAE_CONFIGS)}")
    cfg = replace(CVAE_CONFIGS[config], seed=seed)
    if epochs is not None:
        cfg = replace(cfg, epochs=epochs)
    with _progress() as bar, using_device(device):
        task = bar.add_task(f"cvae ({config})", total=None)
        summary = run_cvae_training(
            cfg, out, n_views=views, progress=lambda n, t: bar.update(task, completed=n, total=t)
        )
    maze = generate_maze(*HELD_OUT_MAZES[0])
    cells = [tuple(int(v) for v in c) for c in maze.free_cells[:: len(maze.free_cells) // 5]][:5]
    generator = load_cvae(summary["checkpoint"]).generator()
    summary["figure"] = str(
        generation_figure(maze, cells, generator.panorama, out / "cvae-generation.png")
    )
    if as_json:
        typer.echo(json.dumps({k: v for k, v in summary.items() if k != "history"}))
        return
    for key, value in summary["metrics"].items():
        typer.echo(f"{key}: {value:.4f}")
    typer.echo(f"wrote {summary['checkpoint']}\nwrote {summary['figure']}")


@train_app.command("controller")
def controller(
    mazes: list[str] = typer.Option(["13:0"], "--mazes", help=MAZES_HELP),
    config: str | None = typer.Option(
        None,
        "--config",
        help="quick | paper | authors | continuous (default: quick, or "
        "continuous with --env continuous).",
    ),
    env: str = typer.Option(EnvKind.DISCRETE.value, "--env", help=" | ".join(ENVS) + "."),
    cvae_checkpoint: Path | None = typer.Option(None, "--cvae", help="CVAE for relabelling."),
    relabel: float | None = typer.Option(None, "--relabel", help="Relabel proportion p."),
    pred: bool = typer.Option(False, "--pred", help="Train the reach head (our-pred)."),
    steps: int | None = typer.Option(None, "--steps", help="Override total env steps."),
    seed: int = typer.Option(0, "--seed", help="Training seed."),
    precision: str = typer.Option(PRECISION_DEFAULT, "--precision", help=PRECISION_HELP),
    out: Path = typer.Option(Path("runs/controller"), "--out", help="Output folder."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
    device: str | None = device_option(),
) -> None:
    """Train the goal-conditioned double DQN on local tasks in the training mazes."""
    device = parse_device(device)
    from roughnav.learned.controller import CONTROLLER_CONFIGS, with_changes
    from roughnav.learned.entry import run_controller_training
    from roughnav.roughmap import check_proportion

    check_env(env)
    specs = training_mazes(mazes)
    config = config or ("continuous" if env == EnvKind.CONTINUOUS else "quick")
    if config not in CONTROLLER_CONFIGS:
        allowed = ", ".join(CONTROLLER_CONFIGS)
        raise RoughnavError(f"unknown controller config {config!r}: use one of {allowed}")
    cfg = with_changes(
        CONTROLLER_CONFIGS[config], pred=pred, seed=seed, precision=check_precision(precision)
    )
    if relabel is not None:
        cfg = with_changes(cfg, relabel_proportion=check_proportion(relabel))
    if cvae_checkpoint is None and relabel is None and cfg.relabel_proportion > 0:
        typer.echo(
            f"roughnav: config {config!r} relabels with p = {cfg.relabel_proportion:g}, but "
            "without --cvae there are no generated goals: training with p = 0 (true goals only)",
            err=True,
        )
        cfg = with_changes(cfg, relabel_proportion=0.0)
    if cfg.relabel_proportion > 0 and cvae_checkpoint is None:
        raise RoughnavError("--relabel > 0 needs --cvae CHECKPOINT for the generated goals")
    if steps is not None:
        cfg = with_changes(cfg, total_steps=steps)
    with _progress() as bar, using_device(device):
        task = bar.add_task(f"controller ({config})", total=cfg.total_steps)
        summary = run_controller_training(
            cfg,
            specs,
            out,
            cvae_checkpoint,
            progress=lambda n, t, row: bar.update(task, completed=n),
            name="controller-pred" if pred else "controller",
            env=env,
        )
    if as_json:
        typer.echo(json.dumps({k: v for k, v in summary.items() if k != "history"}))
        return
    typer.echo(runtime_line(summary["runtime"]))
    for row in summary["history"]:
        generated = row.get("eval/one_step_success")
        text = f"step {int(row['step'])}: "
        if generated is not None:
            text += f"one-step success {generated:.2f} (generated goals), "
        text += f"{row['eval/one_step_success_true_goal']:.2f} (true goals)"
        live = row["train/encoder_live_channels"]
        typer.echo(f"{text}, loss {row['train/loss']:.3f}, encoder channels alive {live:.2f}")
    typer.echo(f"wrote {summary['checkpoint']}")


def training_mazes(refs: list[str]) -> list:
    """The mazes of the --mazes references (a one-line error naming a bad one)."""
    from roughnav.pipeline.registry import resolve_mazes

    return resolve_mazes(refs)


def runtime_line(runtime: dict[str, str]) -> str:
    """What a training ran at and on: precision, device (and GPU), CPU."""
    where = runtime.get("device", "cpu")
    if "device_name" in runtime:
        where += f" ({runtime['device_name']})"
    return f"precision {runtime['precision']} on {where}, CPU {runtime['cpu_model']}"


def _baseline_config(configs: dict, kind: str, config: str | None, env: str, seed: int):
    from dataclasses import replace

    check_env(env)
    config = config or ("continuous-quick" if env == EnvKind.CONTINUOUS else "quick")
    if config not in configs:
        raise RoughnavError(f"unknown {kind} config {config!r}: use one of {', '.join(configs)}")
    cfg = configs[config]
    if cfg.env != env:
        raise RoughnavError(f"{kind} config {config!r} is for the {cfg.env} env, not {env}")
    return config, replace(cfg, seed=seed)


def _run_baseline(
    run, cfg, config: str, kind: str, mazes: list[str], out: Path, as_json: bool, device: str | None
):
    specs = training_mazes(mazes)
    with _progress() as bar, using_device(device):
        task = bar.add_task(f"{kind} ({config})", total=cfg.total_steps)
        summary = run(cfg, specs, out, progress=lambda n, t, row: bar.update(task, completed=n))
    if as_json:
        typer.echo(json.dumps({k: v for k, v in summary.items() if k != "history"}))
        return
    typer.echo(runtime_line(summary["runtime"]))
    for row in summary["history"]:
        typer.echo(
            f"step {int(row['step'])}: success_rate {row['success_rate']:.2f}, "
            f"epsilon {row['epsilon']:.2f}, loss {row['loss']:.4f}"
        )
    typer.echo(f"wrote {summary['checkpoint']}")


@train_app.command("her")
def her(
    mazes: list[str] = typer.Option(["13:0"], "--mazes", help=MAZES_HELP),
    config: str | None = typer.Option(
        None, "--config", help="smoke | quick | continuous-quick | paper."
    ),
    env: str = typer.Option(EnvKind.DISCRETE.value, "--env", help=" | ".join(ENVS) + "."),
    relabel: float | None = typer.Option(None, "--relabel", help="HER relabel ratio p in [0, 1)."),
    steps: int | None = typer.Option(None, "--steps", help="Override total env steps."),
    seed: int = typer.Option(0, "--seed", help="Training seed."),
    precision: str = typer.Option(PRECISION_DEFAULT, "--precision", help=PRECISION_HELP),
    out: Path = typer.Option(Path("runs/her"), "--out", help="Output folder."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
    device: str | None = device_option(),
) -> None:
    """Train the HER baseline (SB3 DQN + HerReplayBuffer) on panoramas."""
    device = parse_device(device)
    from dataclasses import replace

    from roughnav.baselines.entry import run_her_training
    from roughnav.baselines.her import HER_CONFIGS

    name, cfg = _baseline_config(HER_CONFIGS, "HER", config, env, seed)
    cfg = replace(cfg, precision=check_precision(precision))
    if relabel is not None:
        cfg = replace(cfg, relabel_ratio=relabel)
    if steps is not None:
        cfg = replace(cfg, total_steps=steps)
    _run_baseline(run_her_training, cfg, name, "her", mazes, out, as_json, device)


@train_app.command("map-planner")
def map_planner(
    mazes: list[str] = typer.Option(["13:0"], "--mazes", help=MAZES_HELP),
    config: str | None = typer.Option(
        None, "--config", help="smoke | quick | continuous-quick | paper."
    ),
    env: str = typer.Option(EnvKind.DISCRETE.value, "--env", help=" | ".join(ENVS) + "."),
    steps: int | None = typer.Option(None, "--steps", help="Override total env steps."),
    seed: int = typer.Option(0, "--seed", help="Training seed."),
    out: Path = typer.Option(Path("runs/map-planner"), "--out", help="Output folder."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
    device: str | None = device_option(),
) -> None:
    """Train Map Planner's UVFA with HER on true states."""
    device = parse_device(device)
    from dataclasses import replace

    from roughnav.baselines.entry import run_map_planner_training
    from roughnav.baselines.mapplanner import MAP_PLANNER_CONFIGS

    name, cfg = _baseline_config(MAP_PLANNER_CONFIGS, "map-planner", config, env, seed)
    if steps is not None:
        cfg = replace(cfg, total_steps=steps)
    _run_baseline(run_map_planner_training, cfg, name, "map-planner", mazes, out, as_json, device)
