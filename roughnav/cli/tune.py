"""``roughnav tune``: the Optuna search of a study's ``tune:`` section."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import typer

from roughnav.cli.parsing import threads_option
from roughnav.errors import RoughnavError


def trial_line(row: dict[str, Any]) -> str:
    """'trial 3 COMPLETE controller.relabel_proportion=0.5: 0.84'."""
    params = ", ".join(f"{k}={v}" for k, v in row["params"].items())
    value = "" if row.get("value") is None else f": {row['value']:.3f}"
    return f"trial {row['number']} {row['state']} {params}{value}"


def tune(
    name: str = typer.Argument(..., help="A study name or a path to a study file."),
    profile: str | None = typer.Option(None, "--profile", help="smoke | quick | paper."),
    storage: str | None = typer.Option(
        None,
        "--storage",
        help="Optuna storage: an RDB URL (sqlite:///..., postgresql://...) or journal:PATH "
        "(default: a journal file in the workspace).",
    ),
    n_trials: int | None = typer.Option(
        None, "--n-trials", help="Finished trials to reach (default: tune.n_trials)."
    ),
    executor: str = typer.Option("local", "--executor", help="local | dask."),
    workers: int = typer.Option(1, "--workers", help="Local worker processes."),
    threads: int | None = threads_option(),
    address: str | None = typer.Option(None, "--address", help="Dask scheduler tcp://HOST:PORT."),
    workspace: Path | None = typer.Option(
        None, "--workspace", help="Caches, the MLflow store, the journal (default ./workspace)."
    ),
    out: Path | None = typer.Option(
        None, "--out", help="Where the tuning report goes (default reports/NAME)."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object at the end."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="Plain lines, no bars."),
) -> None:
    """Tune a study's component fields with Optuna: multi-seed trials as cached units."""
    from roughnav.cli.display import make_display
    from roughnav.cli.study import _load, _workspace, plan_line, sigterm_interrupts, with_threads
    from roughnav.pipeline.tuning import tune_study
    from roughnav.report.tuning import write_tuning_report

    if n_trials is not None and n_trials < 1:
        raise RoughnavError(f"--n-trials {n_trials}: use 1 or more")
    _, study, pipeline = _load(name, profile)
    study = with_threads(study, threads)
    if study.tune is None:
        raise RoughnavError(f"study {study.name!r} has no 'tune:' section to tune")
    ws = _workspace(workspace)
    # The search's plan, said as its first unit starts (an error before then stays one line).
    total = plan_line(study, pipeline, ws, workers, search=True)
    with (
        make_display(f"tune {study.name} ({study.profile})", quiet) as display,
        sigterm_interrupts(),
    ):

        def on_event(kind: str, *rest: Any) -> None:
            nonlocal total
            if kind == "started" and total:
                display.message(total)
                total = None
            display(kind, *rest)

        result = tune_study(
            study,
            pipeline,
            ws,
            storage,
            executor,
            workers,
            address,
            n_trials,
            on_event=on_event,
            on_trial=lambda row: display.message(trial_line(row)),
        )
    files, verdicts = write_tuning_report(result, study, out or Path("reports") / study.name)
    if as_json:
        payload = {
            "study": result.study_name,
            "storage": result.storage,
            "best": result.best,
            "trials": result.trials,
            "retried": result.retried,
            "verdicts": [v.to_dict() for v in verdicts],
            "parent_run_id": result.parent_run_id,
            "files": {k: str(v) for k, v in files.items()},
        }
        typer.echo(json.dumps(payload))
        return
    for row in result.trials:
        typer.echo(trial_line(row))
    if result.best:
        typer.echo(
            f"best: trial {result.best['number']} {result.best['params']}: "
            f"{result.best['value']:.3f}"
        )
    for path in files.values():
        typer.echo(f"wrote {path}")
    for verdict in verdicts:
        typer.echo(f"{verdict.claim}: {verdict.status}")
