"""``roughnav study list|show|plan|run|status|verify|adopt`` and ``roughnav report``."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import typer
from rich.console import Console
from rich.table import Table

import roughnav
from roughnav.cli.parsing import device_option, parse_device, threads_option
from roughnav.errors import RoughnavError

study_app = typer.Typer(help="Declarative studies of the paper.", no_args_is_help=True)
PROJECT = Path(roughnav.__file__).resolve().parents[1]

PROFILE_HELP = "smoke | quick | paper | improved (where the study has one)."
#: --method and --seed of the commands that look at a narrowed run's units.
NARROW_METHOD = typer.Option(
    None, "--method", help="Only the units of these methods (repeatable), as run takes."
)
NARROW_SEED = typer.Option(
    None, "--seed", help="Only the units of these training seeds (repeatable), as run takes."
)


def _shipped(folder: str) -> Path:
    """A checkout's top-level folder, else the copy an installed wheel carries."""
    checkout = PROJECT / folder
    return checkout if checkout.is_dir() else Path(roughnav.__file__).resolve().parent / folder


def studies_dir() -> Path:
    """$ROUGHNAV_STUDIES, else the checkout's studies/ folder (an installed wheel's copy)."""
    return Path(os.environ.get("ROUGHNAV_STUDIES", _shipped("studies")))


def pipelines_dir() -> Path:
    """$ROUGHNAV_PIPELINES, else the checkout's pipelines/ folder (an installed wheel's copy)."""
    return Path(os.environ.get("ROUGHNAV_PIPELINES", _shipped("pipelines")))


def _load(name: str, profile: str | None):
    from roughnav.pipeline import load_pipeline, resolve_paths, resolve_study

    path = resolve_paths(name, studies_dir())
    study = resolve_study(path, profile)
    pipeline_path = pipelines_dir() / f"{study.pipeline}.yaml"
    if not pipeline_path.is_file():
        known = sorted(p.stem for p in pipelines_dir().glob("*.yaml"))
        raise RoughnavError(f"{path}: pipeline {study.pipeline!r}: use one of {', '.join(known)}")
    return path, study, load_pipeline(pipeline_path)


def report_folder(name: str, profile: str | None) -> Path:
    """Where a study's report goes by default: reports/NAME/PROFILE (reports/NAME when the
    profile is not known)."""
    folder = Path("reports") / name
    return folder / profile if profile else folder


def tracked_name(name: str) -> str:
    """The name a study's runs are tracked under: NAME as given, or the name in FILE.yaml."""
    if not name.endswith((".yaml", ".yml")):
        return name
    from roughnav.pipeline import load_study_file

    if not Path(name).is_file():
        raise RoughnavError(f"study file {name} does not exist")
    return str(load_study_file(Path(name)).study.get("name", Path(name).stem))


def _workspace(workspace: Path | None):
    from roughnav.pipeline import Workspace

    return Workspace(workspace)


@study_app.command("list")
def list_studies() -> None:
    """Every study file with its paper reference and profiles."""
    from roughnav.pipeline import load_study_file

    table = Table(title=f"studies in {studies_dir()}")
    for column in ("study", "reproduces", "claims", "profiles"):
        table.add_column(column)
    for path in sorted(studies_dir().glob("*.yaml")):
        file = load_study_file(path)
        paper = file.study.get("paper", {})
        where = " ".join(f"{k} {paper[k]}" for k in ("section", "figure", "table") if paper.get(k))
        claims = ", ".join(file.study.get("claims", []))
        table.add_row(path.stem, where, claims, ", ".join(file.profiles))
    Console().print(table)


@study_app.command("show")
def show(
    name: str = typer.Argument(..., help="A study name or a path to a study file."),
    profile: str | None = typer.Option(None, "--profile", help=PROFILE_HELP),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """The resolved config of a study and its unit count per stage."""
    from roughnav.pipeline import expand, unit_counts

    path, study, pipeline = _load(name, profile)
    units = expand(study, pipeline)
    counts = unit_counts(units)
    if as_json:
        payload = {"file": str(path), "study": study.model_dump(mode="json"), "units": counts}
        typer.echo(json.dumps(payload))
        return
    typer.echo(f"# {path} (profile {study.profile})")
    import yaml

    typer.echo(yaml.safe_dump(study.model_dump(mode="json"), sort_keys=False).rstrip())
    typer.echo("units: " + ", ".join(f"{k} {v}" for k, v in counts.items()))


@study_app.command("run")
def run(
    name: str = typer.Argument(..., help="A study name or a path to a study file."),
    profile: str | None = typer.Option(None, "--profile", help=PROFILE_HELP),
    executor: str = typer.Option("local", "--executor", help="local | dask."),
    workers: int = typer.Option(1, "--workers", help="Local worker processes."),
    threads: int | None = threads_option(),
    address: str | None = typer.Option(None, "--address", help="Dask scheduler tcp://HOST:PORT."),
    force: list[str] | None = typer.Option(
        None, "--force", help="Recompute a stage (and the stages after it); repeatable."
    ),
    workspace: Path | None = typer.Option(
        None, "--workspace", help="Caches and the MLflow store (default ./workspace)."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object at the end."),
    quiet: bool = typer.Option(
        False, "--quiet", "-q", help="Plain lines, one per finished unit, no bars."
    ),
    method: list[str] | None = typer.Option(
        None, "--method", help="Run only these of the study's methods (repeatable)."
    ),
    seed: list[int] | None = typer.Option(
        None, "--seed", help="Run only these of the study's training seeds (repeatable)."
    ),
    device: str | None = device_option(),
    eval_device: str | None = device_option(evaluation=True),
) -> None:
    """Run a study: cached units are reused, the rest run on the executor and are tracked."""
    from roughnav.learned.device import using_device

    devices = parse_device(device), parse_device(eval_device, "--eval-device")
    with using_device(*devices):
        _run(
            name,
            profile,
            executor,
            workers,
            threads,
            address,
            force,
            workspace,
            as_json,
            quiet,
            method,
            seed,
        )


def _run(
    name: str,
    profile: str | None,
    executor: str,
    workers: int,
    threads: int | None,
    address: str | None,
    force: list[str] | None,
    workspace: Path | None,
    as_json: bool,
    quiet: bool,
    method: list[str] | None,
    seed: list[int] | None,
) -> None:
    from roughnav.cli.display import make_display
    from roughnav.pipeline import run_study
    from roughnav.pipeline.runner import THREADLESS_STAGES, oversubscription_warning

    path, study, pipeline = _load(name, profile)
    study = with_threads(narrowed(study, method, seed), threads)
    ws = _workspace(workspace)
    _warn_stranded(name, study, pipeline, ws)
    # Said as the first unit starts: after the workspace and tracking store were found usable
    # (an error before then stays one line).
    total = plan_line(study, pipeline, ws, workers)
    # Said once a unit that runs torch starts computing: a run whose units are all cached (or
    # whose only computed unit is the report) needs no threads.
    hint = oversubscription_warning(study, workers, ws) if executor == "local" else None
    with make_display(f"{study.name} ({study.profile})", quiet) as display:

        def on_event(kind: str, unit: Any, *rest: Any) -> None:
            nonlocal hint, total
            if kind == "started" and total:
                display.message(total)
                total = None
            if kind == "started" and hint and unit.stage not in THREADLESS_STAGES:
                display.message(f"roughnav: warning: {hint}")
                hint = None
            display(kind, unit, *rest)

        with sigterm_interrupts():
            summary = run_study(
                study,
                pipeline,
                ws,
                executor,
                workers,
                address,
                tuple(force or ()),
                on_event=on_event,
                narrowed=narrowing(method, seed),
            )
    counts = {s: summary.count(s) for s in ("computed", "cached", "failed", "blocked")}
    if as_json:
        typer.echo(
            json.dumps(
                {
                    "study": study.name,
                    "profile": study.profile,
                    "units": counts,
                    "failed": summary.errors,
                    "parent_run_id": summary.parent_run_id,
                    "reused_invocation": summary.reused_invocation,
                    "seconds": round(summary.seconds, 1),
                    "workspace": str(ws.root),
                }
            )
        )
    else:
        typer.echo(
            f"{study.name} ({study.profile}): "
            + ", ".join(f"{v} {k}" for k, v in counts.items())
            + f" in {summary.seconds:.0f} s; workspace {ws.root}"
        )
        if summary.reused_invocation:
            typer.echo(
                f"every unit was stored and tracked already: invocation "
                f"{summary.parent_run_id[:12]} is current (no new MLflow runs; --force report "
                "records a new one)"
            )
        for unit, error in summary.errors.items():
            last = error.strip().splitlines()[-1] if error else ""
            typer.echo(f"{summary.statuses[unit]}: {unit}: {last}")
    if summary.untracked:
        first = next(iter(summary.untracked.items()))
        typer.echo(
            f"roughnav: warning: {len(summary.untracked)} stored unit(s) could not be logged to "
            f"MLflow (first: {first[0]}: {first[1]}); they stay stored, and a rerun once the "
            "tracking store is back logs them",
            err=True,
        )
    if summary.failed or counts["blocked"] or summary.untracked:
        raise typer.Exit(1)


def plan_line(study: Any, pipeline: Any, ws: Any, workers: int, search: bool = False) -> str | None:
    """The plan's total (of the study's ``tune:`` search with ``search``, a trial at a
    time), where this machine kind has a calibration of every kind of unit still to compute
    (``roughnav study plan`` makes one); else None."""
    from roughnav.pipeline import plan as costs
    from roughnav.progress import format_seconds

    threads = costs.default_threads(study, workers)
    lines = costs.load_calibration(threads)
    if not lines:
        return None
    if search:
        summary = costs.search_summary(costs.plan_search(study, pipeline, ws, lines), [workers])
    else:
        summary = costs.plan_summary(costs.plan_units(study, pipeline, ws, lines), [workers])
    if summary["uncalibrated"] or not summary["to_compute"]:
        return None
    return (
        f"plan: {summary['to_compute']} units to compute, about "
        f"{format_seconds(summary['seconds'])} of unit time, "
        f"{format_seconds(summary['wall_seconds'][str(workers)])} at {workers} worker(s)"
        + (f", {summary['n_trials']} trials one at a time" if search else "")
    )


@contextlib.contextmanager
def sigterm_interrupts() -> Iterator[None]:
    """SIGTERM (a cluster's wall time, ``kill``) stops a study run as Ctrl-C does: the units
    in flight are interrupted, the invocation is recorded as such, and a rerun resumes."""

    def interrupt(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    try:
        previous = signal.signal(signal.SIGTERM, interrupt)
    except ValueError:  # not the main thread (a test's runner): leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def with_threads(study: Any, threads: int | None) -> Any:
    """The study with its torch threads per unit set by --threads, where given."""
    if threads is None:
        return study
    execution = study.execution.model_copy(update={"threads": threads})
    return study.model_copy(update={"execution": execution})


def narrowing(methods: list[str] | None, seeds: list[int] | None) -> str | None:
    """What --method and --seed keep, in words ('methods random, her; seeds 0'), or None."""
    parts = []
    if methods:
        parts.append(f"methods {', '.join(methods)}")
    if seeds:
        parts.append(f"seeds {', '.join(map(str, seeds))}")
    return "; ".join(parts) or None


def narrowed(study: Any, methods: list[str] | None, seeds: list[int] | None) -> Any:
    """The study restricted by --method and --seed, where given."""
    if methods:
        study = only_methods(study, methods)
    if seeds:
        study = only_seeds(study, seeds)
    return study


def only_methods(study: Any, names: list[str]) -> Any:
    """The study restricted to the named methods (a one-line error for an unknown name)."""
    known = [m.name for m in study.methods]
    unknown = [n for n in names if n not in known]
    if unknown:
        raise RoughnavError(
            f"--method {unknown[0]!r} is not a method of {study.name} (use {', '.join(known)})"
        )
    return study.model_copy(update={"methods": [m for m in study.methods if m.name in names]})


def only_seeds(study: Any, seeds: list[int]) -> Any:
    """The study restricted to some of its training seeds (a one-line error otherwise)."""
    unknown = [s for s in seeds if s not in study.seeds]
    if unknown:
        allowed = ", ".join(map(str, study.seeds))
        raise RoughnavError(f"--seed {unknown[0]} is not a seed of {study.name} (use {allowed})")
    return study.model_copy(update={"seeds": [s for s in study.seeds if s in seeds]})


@study_app.command("plan")
def plan(
    name: str = typer.Argument(..., help="A study name or a path to a study file."),
    profile: str | None = typer.Option(None, "--profile", help=PROFILE_HELP),
    workers: list[int] | None = typer.Option(
        None, "--workers", min=1, help="Wall time at this many workers (repeatable; default 1)."
    ),
    threads: int | None = typer.Option(
        None, "--threads", min=1, help="torch threads per unit, as `study run` takes them."
    ),
    workspace: Path | None = typer.Option(None, "--workspace", help="Default ./workspace."),
    recalibrate: bool = typer.Option(
        False, "--recalibrate", help="Time the smoke profile again, even where it is stored."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
    method: list[str] | None = NARROW_METHOD,
    seed: list[int] | None = NARROW_SEED,
    device: str | None = device_option(),
    eval_device: str | None = device_option(evaluation=True),
    search: bool = typer.Option(
        False,
        "--tune",
        help="Plan the study's `roughnav tune` search instead: its trials, one at a time.",
    ),
) -> None:
    """Every unit still to compute with its estimated time on this machine, the total, and
    the wall time at a number of workers; cached units are marked."""
    from roughnav.learned.device import using_device

    devices = parse_device(device), parse_device(eval_device, "--eval-device")
    options = (workers, threads, workspace, recalibrate, as_json, method, seed, search)
    with using_device(*devices):
        _plan(name, profile, *options)


def _plan(
    name: str,
    profile: str | None,
    workers: list[int] | None,
    threads: int | None,
    workspace: Path | None,
    recalibrate: bool,
    as_json: bool,
    method: list[str] | None,
    seed: list[int] | None,
    search: bool = False,
) -> None:
    from roughnav.pipeline import plan as costs

    _, study, pipeline = _load(name, profile)
    study = narrowed(study, method, seed)
    if search and study.tune is None:
        raise RoughnavError(f"--tune: study {study.name!r} has no 'tune:' section to plan")
    counts = sorted(set(workers or [1]))
    ws = _workspace(workspace)
    # A run at n workers gives each unit its share of the cores (as `study run` does), so
    # each worker count is timed with the calibration at its own thread count.
    threads_at = {n: threads or costs.default_threads(study, n) for n in counts}
    if search:
        found = costs.plan_search(study, pipeline, ws, {})
        needed = {u.work.kind for t in found for u in t.units if u.status == "to compute"}
    else:
        needed = costs.needed_kinds(study, pipeline, ws)
    calibrations = {}
    for count in sorted(set(threads_at.values()), reverse=True):
        lines = costs.load_calibration(count)
        if recalibrate or needed - set(lines):
            _, smoke, _ = _load(name, "smoke")
            typer.echo(
                f"roughnav: calibrating on this machine ({count} thread(s) a unit): the "
                f"{study.name} study's smoke profile, twice; kept for the next plan",
                err=True,
            )
            lines = {**lines, **costs.calibrate(smoke, pipeline, count)}
        calibrations[count] = lines
    # One plan per thread count (worker counts that share it share the plan).
    threads_used = threads_at[counts[0]]
    trials: list[Any] = []
    if search:
        searches = {
            t: costs.plan_search(study, pipeline, ws, calibrations[t]) for t in calibrations
        }
        trials = searches[threads_used]
        planned = [u for t in trials for u in t.units]
        summary = costs.search_summary(trials, counts[:1])
        for n in counts[1:]:
            wall = costs.search_summary(searches[threads_at[n]], [n])["wall_seconds"]
            summary["wall_seconds"].update(wall)
    else:
        plans = {t: costs.plan_units(study, pipeline, ws, calibrations[t]) for t in calibrations}
        planned = plans[threads_used]
        summary = costs.plan_summary(planned, counts[:1])
        for n in counts[1:]:
            summary["wall_seconds"][str(n)] = costs.wall_time(plans[threads_at[n]], n)
    trial_of = [i for i, t in enumerate(trials) for _ in t.units]
    if as_json:
        rows = [
            {
                "unit": u.name,
                "stage": u.stage,
                "kind": u.work.kind,
                "amount": u.work.amount,
                "measure": u.work.measure,
                "status": u.status,
                "seconds": u.seconds,
                **({"trial": trial_of[i]} if search else {}),
            }
            for i, u in enumerate(planned)
        ]
        threads_by = {str(n): t for n, t in threads_at.items()}
        payload = {"units": rows, "threads": threads_used, "threads_at": threads_by, **summary}
        if search:
            payload["trials"] = [{"trial": i, "params": t.params} for i, t in enumerate(trials)]
        typer.echo(json.dumps(payload))
        return
    from roughnav.progress import format_seconds

    what = "search" if search else "plan"
    title = f"{study.name} ({study.profile}) {what}: {threads_used} thread(s) a unit"
    table = Table(title=title)
    for column in (("trial",) if search else ()) + ("unit", "work", "estimate", ""):
        table.add_column(column, justify="right" if column == "estimate" else "left")
    for i, u in enumerate(planned):
        estimate = "?" if u.seconds is None else format_seconds(u.seconds)
        amount = f"{u.work.amount:,.0f} {u.work.measure}"
        cells = [u.name, amount, "" if u.status != "to compute" else estimate, u.status]
        if search:
            first = i == 0 or trial_of[i] != trial_of[i - 1]
            cells.insert(0, _trial_label(trial_of[i], trials[trial_of[i]].params) if first else "")
        table.add_row(*cells)
    Console(width=200).print(table)
    if search:
        typer.echo(
            f"the search: {summary['n_trials']} trials, one at a time in a `roughnav tune` "
            "process (several processes side by side divide its wall time)"
        )
    walls = ", ".join(
        f"{format_seconds(v)} at {n} worker{'s' if n != '1' else ''}"
        + (
            ""
            if threads_at[int(n)] == threads_used
            else f" ({threads_at[int(n)]} thread(s) a unit)"
        )
        for n, v in summary["wall_seconds"].items()
    )
    typer.echo(
        f"to compute: {summary['to_compute']} units ({summary['cached']} cached), about "
        f"{format_seconds(summary['seconds'])} of unit time; wall time {walls}"
    )
    if summary["uncalibrated"]:
        typer.echo(f"not calibrated (counted as 0): {', '.join(summary['uncalibrated'])}")


def _trial_label(number: int, params: dict[str, Any]) -> str:
    """'2: relabel_proportion=0.5' (each field without its component)."""
    values = ", ".join(f"{key.rpartition('.')[2]}={value}" for key, value in params.items())
    return f"{number}: {values}"


@study_app.command("verify")
def verify(
    workspace: Path | None = typer.Option(None, "--workspace", help="Default ./workspace."),
    repair: bool = typer.Option(
        False, "--repair", help="Set each broken unit aside, so the next run computes it again."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Digest every stored unit's files against its manifest; exit 1 if any is broken."""
    ws = _workspace(workspace)
    if not (ws.root / "units").is_dir():
        raise RoughnavError(f"--workspace {ws.root}: no units/ folder there (not a workspace)")
    checked, broken = ws.verify(repair=repair)
    if as_json:
        rows = [{"folder": str(f), "problem": p} for f, p in broken]
        typer.echo(json.dumps({"workspace": str(ws.root), "checked": checked, "broken": rows}))
    else:
        for folder, problem in broken:
            typer.echo(f"broken: {folder.relative_to(ws.root)}: {problem}")
        verdict = f"{len(broken)} broken" if broken else "all whole"
        done = "; set aside, the next run recomputes them" if broken and repair else ""
        typer.echo(f"{ws.root}: {checked} units verified, {verdict}{done}")
    if broken:
        raise typer.Exit(1)


@study_app.command("status")
def status(
    name: str = typer.Argument(..., help="A study name or a path to a study file."),
    profile: str | None = typer.Option(None, "--profile", help=PROFILE_HELP),
    workspace: Path | None = typer.Option(None, "--workspace", help="Default ./workspace."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
    method: list[str] | None = NARROW_METHOD,
    seed: list[int] | None = NARROW_SEED,
) -> None:
    """Done (computed by the latest run), cached, pending and failed units."""
    from roughnav.pipeline import unit_status

    _, study, pipeline = _load(name, profile)
    study = narrowed(study, method, seed)
    groups = unit_status(study, pipeline, _workspace(workspace))
    if as_json:
        typer.echo(json.dumps(groups))
        return
    kinds = ("done", "cached", "failed", "running", "pending")
    typer.echo(
        f"{study.name} ({study.profile}): " + ", ".join(f"{len(groups[k])} {k}" for k in kinds)
    )
    for kind in ("failed", "running", "pending"):
        for unit in groups[kind]:
            info = groups["units"][unit]
            typer.echo(f"{kind}: {unit}" + (f": {info['error']}" if "error" in info else ""))
            if "running" in info:
                typer.echo("    " + _running_line(info))
            if "resume" in info:
                when = time.strftime("%Y-%m-%d %H:%M", time.localtime(info["resume"]["saved"]))
                then = "its run rewrites it" if "running" in info else "the next run takes it up"
                typer.echo(f"    mid-run state saved {when}: {then}")
            if "stranded" in info:
                left = info["stranded"]
                when = time.strftime("%Y-%m-%d %H:%M", time.localtime(left["saved"]))
                code = " ".join(f"--code {c}" for c in left["code"])
                typer.echo(
                    f"    a killed run's mid-run state (saved {when}) waits under an older key"
                    f" ({'; '.join(left['reasons'][:3])})"
                    + (f": `roughnav study adopt {name} {code}` hands it on" if code else "")
                )
            for reason in info.get("why", []):
                typer.echo(f"    {reason}")


def _running_line(info: dict[str, Any]) -> str:
    """'pid 123 on host since 07:30: 300/600 steps, 0.7/s, ETA 7 min' for a running unit."""
    from roughnav.progress import describe

    holder = info["running"]
    since = holder.get("since")
    text = f"pid {holder.get('pid', '?')} on {holder.get('host', '?')}"
    if since:
        text += " since " + time.strftime("%Y-%m-%d %H:%M", time.localtime(since))
    progress = info.get("progress")
    return text + (f": {describe(progress)}" if progress else "")


def _warn_stranded(name: str, study: Any, pipeline: Any, ws: Any) -> None:
    """Say, before a run starts them over, which units' mid-run states wait under older keys."""
    from roughnav.pipeline import expand
    from roughnav.pipeline.adopt import stranded_states

    for item in stranded_states(ws, expand(study, pipeline)):
        when = time.strftime("%Y-%m-%d %H:%M", time.localtime(item.saved))
        code = " ".join(f"--code {c}" for c in item.code())
        hint = (
            f"; if that edit changes no number, stop this run and `roughnav study adopt {name} "
            f"{code}` hands it on"
            if code
            else ""
        )
        typer.echo(
            f"roughnav: warning: {item.unit}: a killed run's mid-run state (saved {when}) waits "
            f"under an older key ({'; '.join(item.reasons[:3])}): this run starts it over{hint}",
            err=True,
        )


@study_app.command("adopt")
def adopt(
    name: str = typer.Argument(..., help="A study name or a path to a study file."),
    code: list[str] = typer.Option(
        ...,
        "--code",
        help="A subpackage (learned) or stage module whose edit changes no number (repeatable).",
    ),
    profile: str | None = typer.Option(None, "--profile", help=PROFILE_HELP),
    workspace: Path | None = typer.Option(None, "--workspace", help="Default ./workspace."),
    method: list[str] | None = NARROW_METHOD,
    seed: list[int] | None = NARROW_SEED,
    dry_run: bool = typer.Option(
        False, "--dry-run", help="Say what would be adopted; store nothing."
    ),
) -> None:
    """Keep finished units across an edit of --code that you know changes no number."""
    from roughnav.pipeline.adopt import adopt as adopt_units
    from roughnav.pipeline.adopt import code_names

    _, study, pipeline = _load(name, profile)
    study = narrowed(study, method, seed)
    accepted = code_names(tuple(code))
    done = adopt_units(study, pipeline, _workspace(workspace), accepted, dry_run=dry_run)
    verb = "would adopt" if dry_run else "adopted"
    for item in done:
        if item.adopted:
            typer.echo(f"{verb} {item.unit} (from {item.old_key[:16]}: {'; '.join(item.reasons)})")
        elif item.resumed:
            moved = "would hand on" if dry_run else "handed on"
            reasons = "; ".join(item.reasons)
            typer.echo(
                f"{moved} the mid-run state of {item.unit} (from {item.old_key[:16]}: {reasons})"
            )
        else:
            typer.echo(f"pending {item.unit}: {'; '.join(item.reasons)}")
    n = sum(item.adopted for item in done)
    typer.echo(f"{study.name} ({study.profile}): {n} {verb}, {len(done) - n} left pending")


def report(
    name: str | None = typer.Argument(
        None, help="A study name or a path to a study file (or --all, or --from)."
    ),
    out: Path | None = typer.Option(
        None, "--out", help="Output folder (default reports/NAME/PROFILE)."
    ),
    profile: str | None = typer.Option(None, "--profile", help="Only runs of this profile."),
    workspace: Path | None = typer.Option(None, "--workspace", help="Default ./workspace."),
    as_json: bool = typer.Option(False, "--json", help="Print the verdicts as one JSON object."),
    every: bool = typer.Option(
        False, "--all", help="Every report: each tracked study and profile, or every export."
    ),
    run_id: str | None = typer.Option(
        None, "--run", help="This invocation's parent run id (default: the newest that ended)."
    ),
    source: Path | None = typer.Option(
        None,
        "--from",
        help="Rebuild from an export: a report folder with data/ (with --all: every one under it).",
    ),
    readme: Path | None = typer.Option(
        None, "--readme", help="With --all: write the results table into this Markdown file."
    ),
) -> None:
    """The figure, tables and claim verdicts of a study, from its tracked runs or an export."""
    from roughnav.report.build import build_report, report_from_export
    from roughnav.tracking import tracking_uri

    if readme is not None and not every:
        raise RoughnavError("roughnav report: --readme goes with --all")
    if every:
        if name is not None or run_id is not None:
            raise RoughnavError("roughnav report --all: give no NAME and no --run")
        if source is not None:
            _rebuild_all(source, out, readme, as_json)
        else:
            _report_all(_workspace(workspace), out or Path("reports"), profile, readme, as_json)
        return
    if source is not None:
        if name is not None or run_id is not None or profile is not None:
            raise RoughnavError("roughnav report --from DIR: give no NAME, --run or --profile")
        result = report_from_export(source, out)
        _print_report(result, as_json)
        return
    if name is None:
        raise RoughnavError("roughnav report: give a study NAME, --from DIR or --all")
    ws = _workspace(workspace)
    tracked = tracked_name(name)
    uri = tracking_uri(ws.root)
    try:
        described = _described(name, profile)
    except RoughnavError as error:  # the records are in MLflow; the file gives title and claims
        typer.echo(f"roughnav: note: {error}; the report is titled {tracked!r}", err=True)
        described = {"title": tracked}
    result = build_report(
        uri,
        tracked,
        out or report_folder(tracked, profile or _tracked_profile(uri, tracked, run_id)),
        parent_run_id=run_id,
        profile=profile,
        export=True,
        **described,
    )
    _print_report(result, as_json)


def _tracked_profile(uri: str, study: str, run_id: str | None) -> str | None:
    """The profile of the invocation a report reads (the newest that ended, or --run's)."""
    from roughnav.tracking import _client, latest_parent_run, require_store

    require_store(uri)
    if run_id is not None:
        try:
            return _client(uri).get_run(run_id).data.tags.get("profile")
        except Exception:  # noqa: BLE001 - the report names a bad --run in one line
            return None
    parent = latest_parent_run(uri, study)
    return parent.data.tags.get("profile") if parent is not None else None


def _print_report(result: dict[str, Any], as_json: bool) -> None:
    """Say what a report wrote and its verdicts; exit 1 when it lacks units."""
    missing = result["failures"]
    if as_json:
        payload = {
            "study": result["study"],
            "parent_run_id": result["parent_run_id"],
            "verdicts": [v.to_dict() for v in result["verdicts"]],
            "missing_units": missing.to_dict(orient="records"),
            "files": {k: str(result[k]) for k in ("figure", "csv", "markdown", "html")},
            "written": [str(p) for p in result["written"]],
        }
        typer.echo(json.dumps(payload))
    else:
        for path in result["written"]:
            typer.echo(f"wrote {path}")
        for verdict in result["verdicts"]:
            typer.echo(f"{verdict.claim}: {verdict.status}")
    if len(missing):  # an incomplete report is written, and said to be incomplete
        first = missing.iloc[0]
        typer.echo(
            f"roughnav: report incomplete: {len(missing)} evaluate unit(s) have no results "
            f"(first: {first.unit}: {first.reason}); the report lists them under 'Missing units'",
            err=True,
        )
        raise typer.Exit(1)


def _described(name: str, profile: str | None) -> dict[str, Any]:
    """What the study file tells a report: title, claims, paper table, training mazes."""
    _, study, _ = _load(name, profile)
    return {
        "title": study.report_title,
        "claims": list(study.claims),
        "table_name": study.paper.table,
        "training": study.training_mazes(),
    }


def _report_all(ws, out: Path, profile: str | None, readme: Path | None, as_json: bool) -> None:
    """Build every tracked study's report (each profile) under out/NAME/PROFILE, with its
    export, and the index."""
    from roughnav.report.build import build_report
    from roughnav.report.index import index_row
    from roughnav.tracking import study_names, study_profiles, tracking_uri

    uri = tracking_uri(ws.root)
    rows = []
    for study_name in study_names(uri):
        for ran in study_profiles(uri, study_name):
            if profile is not None and ran != profile:
                continue
            try:
                described = _described(study_name, ran)
            except RoughnavError:  # a study file no longer on disk: its records still report
                described = {"title": study_name}
            folder = out / study_name / ran
            try:
                result = build_report(
                    uri, study_name, folder, profile=ran, export=True, **described
                )
            except RoughnavError as error:
                typer.echo(f"roughnav: {study_name} ({ran}): {error}", err=True)
                continue
            rows.append(index_row(result, folder, out))
    _finish_index(out, rows, readme, as_json)


def _rebuild_all(source: Path, out: Path | None, readme: Path | None, as_json: bool) -> None:
    """Rebuild every report under source from its export (into out, same layout), and the
    index."""
    from roughnav.report.build import report_from_export
    from roughnav.report.data import find_exports
    from roughnav.report.index import index_row

    if not source.is_dir():
        raise RoughnavError(f"--from {source}: no such folder")
    root = out or source
    rows = []
    for folder in find_exports(source):
        target = root / folder.relative_to(source)
        result = report_from_export(folder, target)
        rows.append(index_row(result, target, root))
    if not rows:
        raise RoughnavError(f"--from {source}: no report exports (STUDY/PROFILE/data/export.json)")
    _finish_index(root, rows, readme, as_json)


def _finish_index(root: Path, rows: list[dict[str, Any]], readme: Path | None, as_json: bool):
    """Write the reports' index and, when asked, the results table into a Markdown file."""
    from roughnav.report.index import (
        BLOCK_END,
        BLOCK_START,
        results_markdown,
        update_block,
        write_index,
    )

    written = write_index(root, rows)
    if readme is not None:
        rows = sorted(rows, key=lambda r: (r["study"], r["profile"]))
        block = results_markdown(
            [{**r, "markdown": _relative(root / r["markdown"], readme.parent)} for r in rows]
        )
        if not update_block(readme, block):
            raise RoughnavError(f"--readme {readme}: no {BLOCK_START} ... {BLOCK_END} markers")
        written.append(readme)
    if as_json:
        typer.echo(json.dumps({"index": [str(p) for p in written], "reports": rows}))
    else:
        for path in written:
            typer.echo(f"wrote {path}")
        typer.echo(f"{len(rows)} reports")


def _relative(path: Path, start: Path) -> str:
    """path relative to start, as a link."""
    return Path(os.path.relpath(path, start)).as_posix()
