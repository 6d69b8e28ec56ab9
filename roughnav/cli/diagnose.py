"""``roughnav diagnose``: why a study's navigation failed, from its tracked runs."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import typer

from roughnav.errors import RoughnavError

SERIES = ("group", "noise", "noise_kind")


def labelled(results: pd.DataFrame, edges: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Both tables with ``method`` extended by the group / noise columns that vary, so each
    series is diagnosed apart."""
    varying = [c for c in SERIES if c in results and results[c].nunique() > 1]
    if not varying:
        return results, edges

    def label(frame: pd.DataFrame) -> pd.DataFrame:
        frame = frame.copy()
        parts = [frame.method.astype(str)] + [
            f"{c}=" + frame[c].astype(str) for c in varying if c in frame
        ]
        frame["method"] = parts[0].str.cat(parts[1:], sep=" ")
        return frame

    return label(results), label(edges)


def diagnose(
    name: str = typer.Argument(
        ..., help="A study name or a path to a study file (its tracked MLflow runs are read)."
    ),
    profile: str | None = typer.Option(None, "--profile", help="Only runs of this profile."),
    method: list[str] | None = typer.Option(None, "--method", help="Only these methods."),
    group: list[str] | None = typer.Option(None, "--group", help="Only these groups."),
    seed: list[int] | None = typer.Option(None, "--seed", help="Only these training seeds."),
    workspace: Path | None = typer.Option(None, "--workspace", help="Default ./workspace."),
    out: Path | None = typer.Option(
        None,
        "--out",
        help="Output folder (default reports/NAME/diagnosis, reports/NAME/PROFILE/diagnosis with "
        "--profile).",
    ),
    as_json: bool = typer.Option(False, "--json", help="Print the headline numbers as JSON."),
    run_id: str | None = typer.Option(
        None, "--run", help="This invocation's parent run id (default: the newest that ended)."
    ),
) -> None:
    """Outcomes per distance, per-edge success and false deletions of a study's methods."""
    from roughnav.cli.study import _workspace, report_folder, tracked_name
    from roughnav.report.diagnosis import diagnosis_markdown, write_diagnosis
    from roughnav.report.failures import diagnose as run_diagnosis
    from roughnav.report.tracked import evaluate_runs, unit_tables
    from roughnav.tracking import tracking_uri

    name = tracked_name(name)
    uri = tracking_uri(_workspace(workspace).root)
    runs, parent, _ = evaluate_runs(uri, name, run_id, profile)
    tables, failures = unit_tables(uri, runs, ("results", "edges"))
    results, edges = tables["results"], tables["edges"]
    if results.empty:
        reasons = "; ".join(failures.reason.head(3)) if len(failures) else "no results"
        raise RoughnavError(
            f"study {name!r}: no diagnosable evaluate runs ({reasons}); runs before the edge "
            "table existed need `roughnav study run` again"
        )
    for column, flag, wanted in (
        ("method", "--method", method),
        ("group", "--group", group),
        ("train_seed", "--seed", seed),
    ):
        if wanted:
            known = sorted(results[column].unique())
            unknown = sorted(set(wanted) - set(known))
            if unknown:
                listed = ", ".join(str(v) for v in unknown)
                raise RoughnavError(
                    f"{flag} {listed}: not in the study's runs ({', '.join(map(str, known))})"
                )
            results = results[results[column].isin(wanted)]
            edges = edges[edges[column].isin(wanted)]
    results, edges = labelled(results, edges)
    found = run_diagnosis(results, edges)
    folder = out or report_folder(name, profile) / "diagnosis"
    files = write_diagnosis(found, folder, f"{name} (parent run {parent})")
    if as_json:
        payload = {"study": name, "parent_run_id": parent, **found.summary()}
        payload["files"] = [str(p) for p in files]
        typer.echo(json.dumps(payload))
        return
    typer.echo(diagnosis_markdown(found, name))
    if len(failures):
        typer.echo(f"{len(failures)} evaluate units left out: {failures.reason.iloc[0]}")
    for path in files:
        typer.echo(f"wrote {path}")
