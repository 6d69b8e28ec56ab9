"""``roughnav bench``: speed benchmarks."""

from __future__ import annotations

import json
from typing import Any

import typer
from rich.console import Console
from rich.table import Table

from roughnav.cli.parsing import device_option, parse_device

bench_app = typer.Typer(help="Benchmarks (ratios and absolute speeds).", no_args_is_help=True)


def print_result(title: str, result: dict, as_json: bool) -> None:
    """Print a benchmark result as JSON or as a rich table with its targets."""
    if as_json:
        typer.echo(json.dumps(result, sort_keys=True))
        return
    table = Table(title=title)
    table.add_column("key")
    table.add_column("value", justify="right")
    table.add_column("target")
    targets = result.get("targets", {})
    for key, value in result.items():
        if key == "targets":
            continue
        target = targets.get(key)
        mark = "" if target is None else f"{target['target']} {'ok' if target['met'] else 'MISSED'}"
        table.add_row(key, str(value), mark)
    Console().print(table)


@bench_app.command("sim")
def sim(
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
    quick: bool = typer.Option(False, "--quick", help="A shorter, noisier run."),
) -> None:
    """Rendering and env stepping speed: cached vs naive discrete env, continuous env."""
    from roughnav.bench.sim import bench_sim

    print_result("roughnav bench sim", bench_sim(quick=quick), as_json)


def _training_bench(
    title: str, run: Any, quick: bool, precision: str, size: int, device: str | None, as_json: bool
) -> None:
    """Check a training bench's flags, run it and print its result."""
    from roughnav.learned.precision import check_precision
    from roughnav.maze import check_size

    check_precision(precision)
    check_size(size)
    result = run(quick=quick, precision=precision, size=size, device=parse_device(device))
    print_result(title, result, as_json)


PRECISION_HELP = "auto | float32 | bfloat16 (auto: bf16 only if native)."


@bench_app.command("train")
def train(
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
    quick: bool = typer.Option(False, "--quick", help="Fewer updates; CVAE epoch extrapolated."),
    precision: str = typer.Option("auto", "--precision", help=PRECISION_HELP),
    size: int = typer.Option(13, "--size", help="Maze size."),
    device: str | None = device_option(),
) -> None:
    """Controller updates/s (quick and paper configs) and replay bytes against SB3 DQN + HER,
    both on the device; on a GPU our updates on the CPU too."""
    from roughnav.bench.train import bench_train

    _training_bench("roughnav bench train", bench_train, quick, precision, size, device, as_json)


@bench_app.command("compile")
def compile_(
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
    quick: bool = typer.Option(False, "--quick", help="A few steps a row (a smoke check)."),
    precision: str = typer.Option("auto", "--precision", help=PRECISION_HELP),
    size: int = typer.Option(13, "--size", help="Maze size of the controller's batches."),
    device: str | None = device_option(),
) -> None:
    """torch.compile against eager: the controller's update and the CVAE's step, speed-up,
    compile time and whether compiled runs repeat their bits."""
    from roughnav.bench.compile import bench_compile

    _training_bench(
        "roughnav bench compile", bench_compile, quick, precision, size, device, as_json
    )


@bench_app.command("huge-pages")
def huge_pages(
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
    quick: bool = typer.Option(False, "--quick", help="A few updates a round (a smoke check)."),
    precision: str = typer.Option("auto", "--precision", help=PRECISION_HELP),
    size: int = typer.Option(13, "--size", help="Maze size."),
    config: str = typer.Option(
        "quick", "--config", help="The controller config: quick | paper | continuous."
    ),
) -> None:
    """Our update with large tensors on transparent huge pages against the same update
    without (two processes, alternating rounds): speed-up and whether the bits agree."""
    from roughnav.bench.huge_pages import bench_huge_pages
    from roughnav.errors import RoughnavError
    from roughnav.learned.precision import check_precision
    from roughnav.maze import check_size

    check_precision(precision)
    check_size(size)
    if config not in ("quick", "paper", "continuous"):
        raise RoughnavError(f"--config {config!r}: use quick, paper or continuous")
    result = bench_huge_pages(quick=quick, precision=precision, size=size, config=config)
    print_result("roughnav bench huge-pages", result, as_json)


@bench_app.command("bits")
def bits(as_json: bool = typer.Option(False, "--json", help="Print one JSON object.")) -> None:
    """Parameter digests of short seeded HER and controller trainings, with the kernel ISA."""
    from roughnav.bench.bits import bench_bits

    print_result("roughnav bench bits", bench_bits(), as_json)
