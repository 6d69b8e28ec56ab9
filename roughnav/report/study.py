"""A study's report from MLflow records alone: success vs distance, as a figure and tables.

The results tables are downloaded from the evaluate runs nested under a study invocation's
parent run (the newest one unless given), concatenated in pandas and summarised: a line per
method (and map-noise setting), a mean +- standard-error band over training seeds, a panel
per maze size. The figure and a CSV and Markdown table are written and logged back to MLflow.
"""

from __future__ import annotations

import base64
import json
import tempfile
from pathlib import Path
from typing import Any

import pandas as pd

from roughnav.errors import RoughnavError
from roughnav.evaluation import read_table, success_by_distance
from roughnav.report.artefacts import markdown_frame, panels_figure, wide_cells
from roughnav.report.html import render_report, table_html
from roughnav.report.intervals import (
    basis_phrase,
    format_interval,
    short_distance_summary,
    success_intervals,
)
from roughnav.storage import atomic_write_text

SERIES = ("method", "noise", "noise_kind", "group")
#: Profiles whose methods go beyond the paper: their reports say so at the top.
BEYOND_PAPER = {"improved"}
BEYOND_PAPER_NOTE = (
    "Beyond the paper: the {profile} profile adds roughnav's levers (map-noise augmented "
    "CVAE, noisy relabel pool, goals 1..3 tiles away with hindsight, five training mazes, a "
    "longer schedule, landmarks retrieved from other mazes' real views instead of decoded); "
    "its numbers are not the paper's method."
)


def results_from_mlflow(
    uri: str, study: str, parent_run_id: str | None = None, profile: str | None = None
) -> tuple[pd.DataFrame, pd.DataFrame, str, pd.DataFrame]:
    """(results, missing, parent run id, failures) of a study invocation, read from MLflow.

    ``failures`` lists the evaluate units without results (a FAILED run, or results that
    cannot be read) with the reason; they are left out of the tables, not fatal.
    """
    runs, parent_run_id, experiment_id = evaluate_runs(uri, study, parent_run_id, profile)
    tables, failures = unit_tables(uri, runs, ("results", "missing"))
    failures = pd.concat([failures, never_finished(uri, parent_run_id, runs)], ignore_index=True)
    return (
        tables["results"],
        tables["missing"],
        parent_run_id,
        failures,
        _provenance(runs, experiment_id),
    )


def evaluate_runs(
    uri: str, study: str, parent_run_id: str | None = None, profile: str | None = None
) -> tuple[pd.DataFrame, str, str]:
    """(evaluate unit runs, parent run id, experiment id) of a study's newest invocation (or
    of the given parent run); a one-line error when there is none."""
    from roughnav.tracking import latest_parent_run, unit_runs

    if parent_run_id is None:
        parent = latest_parent_run(uri, study, profile)
        if parent is None:
            hint = f"run `roughnav study run {study}`"
            if _has_tuning(uri, study):
                hint += f"; its tuning report is `roughnav tune {study}`'s tuning.html"
            raise RoughnavError(f"no tracked study runs of {study!r} at {uri}: {hint}")
        parent_run_id = parent.info.run_id
        experiment_id = parent.info.experiment_id
    else:
        experiment_id = _given_parent(uri, study, parent_run_id, profile)
    runs = unit_runs(uri, parent_run_id, experiment_id, "evaluate")
    if runs.empty:
        raise RoughnavError(f"study {study!r}: {_no_results(uri, parent_run_id)}")
    return runs, parent_run_id, experiment_id


def _no_results(uri: str, parent_run_id: str) -> str:
    """Why an invocation has no evaluate results, and what to do, in one line."""
    from roughnav.tracking import _client, invocation_units, outcome_of

    expected, _ = invocation_units(uri, parent_run_id)
    outcome = outcome_of(_client(uri).get_run(parent_run_id)) or "never ended"
    wanted = [u for u in expected or [] if u.get("stage") == "evaluate"]
    count = f"none of its {len(wanted)} evaluate units has results" if wanted else "no results"
    return (
        f"the tracked invocation {parent_run_id[:12]} ({outcome}): {count}; "
        "rerun `roughnav study run` to finish it"
    )


#: Why an evaluate unit has no run under its invocation, by its final status there.
NO_RUN_REASONS = {
    "blocked": "blocked: an input unit failed",
    "interrupted": "interrupted: the invocation was stopped while it ran",
    "not started": "never started: the invocation was stopped first",
    "skipped": "never started: the run was stopped",
    "stopped": "stopped before it finished",
}


def never_finished(uri: str, parent_run_id: str, runs: pd.DataFrame) -> pd.DataFrame:
    """The evaluate units an invocation set out to run that have no run under it, with why
    (from the statuses it recorded as it ended; none recorded: it never ended)."""
    from roughnav.tracking import invocation_units

    expected, statuses = invocation_units(uri, parent_run_id)
    logged = set(runs.get("tags.unit", pd.Series(dtype=str)).dropna())
    rows = []
    for unit in expected or []:
        if unit.get("stage") != "evaluate" or unit["name"] in logged:
            continue
        if statuses is None:
            reason = (
                "never finished: the invocation recorded no result for it (it was killed, "
                "a unit it needed failed, or it still runs)"
            )
        else:
            status = statuses.get(unit["name"], "not started")
            reason = NO_RUN_REASONS.get(status, f"no result ({status})")
        rows.append({"unit": unit["name"], "reason": reason})
    return pd.DataFrame(rows, columns=["unit", "reason"])


def unit_tables(
    uri: str, runs: pd.DataFrame, names: tuple[str, ...]
) -> tuple[dict[str, pd.DataFrame], pd.DataFrame]:
    """The named parquet artifacts (``NAME.parquet``) of evaluate unit runs, concatenated,
    and the units left out with the reason (a FAILED run, or a table that cannot be read)."""
    from roughnav.tracking import download_artifact

    frames: dict[str, list[pd.DataFrame]] = {name: [] for name in names}
    failures = []
    with tempfile.TemporaryDirectory() as tmp:
        for _, run in runs.iterrows():
            unit = run.get("tags.unit", run.run_id)
            if run.status != "FINISHED":
                reason = run.get("tags.error") or f"the unit's run is {run.status}"
                failures.append({"unit": unit, "reason": str(reason)})
                continue
            folder = Path(tmp) / run.run_id
            folder.mkdir()
            try:
                got = {
                    name: read_table(download_artifact(uri, run.run_id, f"{name}.parquet", folder))
                    for name in names
                }
            except Exception as error:  # noqa: BLE001 - one unreadable run must not sink the report
                failures.append({"unit": unit, "reason": f"results unreadable: {error}"})
                continue
            for name, frame in got.items():
                frames[name].append(frame)
    tables = {
        name: pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()
        for name, parts in frames.items()
    }
    return tables, pd.DataFrame(failures, columns=["unit", "reason"])


def _given_parent(uri: str, study: str, run_id: str, profile: str | None = None) -> str:
    """The experiment id of a named study invocation (of ``profile``, when given); a one-line
    error when it is not one."""
    from mlflow.exceptions import MlflowException

    from roughnav.tracking import _client, require_store

    require_store(uri)
    client = _client(uri)
    try:
        run = client.get_run(run_id)
    except MlflowException:
        raise RoughnavError(f"--run {run_id}: no such run at {uri}") from None
    experiment = client.get_experiment(run.info.experiment_id).name
    if experiment != study or run.data.tags.get("role") != "study":
        raise RoughnavError(f"--run {run_id}: not an invocation of study {study!r}")
    ran = run.data.tags.get("profile")
    if profile and ran != profile:
        raise RoughnavError(f"--run {run_id}: an invocation of profile {ran!r}, not {profile!r}")
    return run.info.experiment_id


def _has_tuning(uri: str, study: str) -> bool:
    """Whether the study's experiment holds a tuning invocation."""
    from roughnav.tracking import _client

    experiment = _client(uri).get_experiment_by_name(study)
    if experiment is None:
        return False
    runs = _client(uri).search_runs([experiment.experiment_id], "tags.role = 'tune'", max_results=1)
    return bool(runs)


def _provenance(runs: pd.DataFrame, experiment_id: str) -> dict[str, Any]:
    """What computed the evaluate units, as the report shows it (distinct values joined)."""

    def values(column: str) -> str:
        if column not in runs:
            return "-"
        found = sorted({str(v) for v in runs[column].dropna()})
        return ", ".join(found) or "-"

    libraries = ", ".join(
        f"{c.removeprefix('params.lib.')} {values(c)}"
        for c in sorted(runs.columns)
        if c.startswith("params.lib.")
    )
    return {
        "experiment_id": experiment_id,
        "run_ids": list(runs.run_id),
        "table": {
            "git commit": values("tags.provenance.git_commit"),
            "uncommitted changes": values("tags.provenance.git_dirty"),
            "profile": values("tags.profile"),
            "command": values("tags.provenance.command"),
            "CPU": values("tags.provenance.cpu_model"),
            "torch CPU capability": values("tags.provenance.cpu_capability"),
            "precision": values("tags.runtime.precision"),
            "threads": values("tags.provenance.threads"),
            "libraries": libraries or "-",
        },
    }


SMOKE_NOTE = (
    "Smoke profile: tiny budgets that prove every stage runs end to end; its numbers say "
    "nothing about the method or the paper's claims."
)


def profile_note(profiles: str) -> str | None:
    """The warning at the top of a report whose runs are of the smoke profile, or go beyond
    the paper; None otherwise."""
    notes = [SMOKE_NOTE] if "smoke" in profiles.split(", ") else []
    beyond = beyond_paper_note(profiles)
    return " ".join([*notes, *([beyond] if beyond else [])]) or None


def invocation_tag(uri: str, run_id: str, tag: str) -> str | None:
    """One tag of a study invocation's parent run, or None."""
    from roughnav.tracking import _client

    return _client(uri).get_run(run_id).data.tags.get(tag)


def beyond_paper_profiles(profiles: str) -> list[str]:
    """Those of the runs' profiles (comma-separated) that go beyond the paper."""
    return sorted(set(profiles.split(", ")) & BEYOND_PAPER)


def beyond_paper_note(profiles: str) -> str | None:
    """The report's warning when the runs' profiles (comma-separated) go beyond the paper."""
    beyond = beyond_paper_profiles(profiles)
    return BEYOND_PAPER_NOTE.format(profile=", ".join(beyond)) if beyond else None


def _label(row: pd.Series, varying: list[str]) -> str:
    parts = [str(row["method"])]
    if "noise" in varying or "noise_kind" in varying:
        parts.append(f"q={row['noise']:g} {row['noise_kind']}")
    if "group" in varying:
        parts.append(str(row["group"]))
    return ", ".join(parts)


def summarise(results: pd.DataFrame, missing: pd.DataFrame) -> pd.DataFrame:
    """Success per (series, maze size, distance): mean, 95% interval, basis, episodes."""
    by = tuple(c for c in SERIES if c in results.columns) + ("maze_size",)
    table = success_by_distance(results, missing if len(missing) else None, by=by)
    # 95% bootstrap intervals over seeds, else mazes, else tasks (roughnav.report.intervals).
    table = table.merge(success_intervals(results, by), on=[*by, "distance"], how="left")
    varying = [c for c in SERIES if c in table.columns and table[c].nunique() > 1]
    if "group" in varying and table.groupby("maze_size").group.nunique().max() == 1:
        varying.remove("group")  # one group a size: its panel (or heading) names it already
    table.insert(0, "series", [_label(r, varying) for _, r in table.iterrows()])
    return table


def realisations(results: pd.DataFrame, missing: pd.DataFrame) -> pd.DataFrame | None:
    """Success per noise realisation (method, kind, proportion, noise seed, size, distance)
    where a noise setting was drawn more than once; None when every setting has one draw.

    The main table pools the draws; this shows how much the verdict depends on which one."""
    keys = ["noise_kind", "noise"]
    if results.empty or not {*keys, "noise_seed"} <= set(results.columns):
        return None
    draws = results.groupby(keys).noise_seed.nunique()
    several = draws[draws > 1].reset_index()[keys]
    if several.empty:
        return None
    rows = results.merge(several, on=keys)
    gone = None
    if len(missing) and {*keys, "noise_seed"} <= set(missing.columns):
        gone = missing.merge(several, on=keys)
    by = ("method", *keys, "noise_seed", "maze_size")
    table = success_by_distance(rows, gone, by=by)
    return table.merge(success_intervals(rows, by), on=[*by, "distance"], how="left")


def realisation_cells(table: pd.DataFrame) -> pd.DataFrame:
    """The per-realisation table: a row per (method, noise, seed, size), a cell per distance."""
    shown = table.assign(size=[f"{s}x{s}" for s in table.maze_size])
    return wide_cells(shown, ["method", "noise_kind", "noise", "noise_seed", "size"])


def per_seed(results: pd.DataFrame, missing: pd.DataFrame) -> pd.DataFrame | None:
    """Success per training seed (series, seed, maze size, distance; 95% intervals over the
    evaluation mazes, else tasks) where the run has several seeds; None otherwise.

    The main table averages the seeds; this shows how far one seed's models agree with
    another's, which a mean over three seeds hides."""
    if results.empty or "train_seed" not in results or results.train_seed.nunique() < 2:
        return None
    by = (*[c for c in SERIES if c in results.columns], "train_seed", "maze_size")
    gone = missing if len(missing) and "train_seed" in missing.columns else None
    table = success_by_distance(results, gone, by=by)
    return table.merge(success_intervals(results, by), on=[*by, "distance"], how="left")


def seed_cells(table: pd.DataFrame) -> pd.DataFrame:
    """The per-seed table: a row per (method, the settings that vary, seed, size)."""
    varying = [c for c in SERIES if c != "method" and c in table and table[c].nunique() > 1]
    shown = table.assign(size=[f"{s}x{s}" for s in table.maze_size])
    return wide_cells(shown, ["method", *varying, "train_seed", "size"])


def seed_verdicts(
    results: pd.DataFrame, missing: pd.DataFrame, claims: list[str]
) -> dict[int, list[Any]]:
    """Each claim's verdict on each training seed's units alone (the relabel claim, which
    reads the training curves, is judged on the pooled run only)."""
    from roughnav.report.verdicts import verdicts

    judged = [c for c in claims if c != "relabel-50"]
    out = {}
    for seed in sorted(results.train_seed.unique()):
        gone = missing[missing.train_seed == seed] if len(missing) else missing
        out[int(seed)] = verdicts(summarise(results[results.train_seed == seed], gone), judged)
    return out


def success_figure(table: pd.DataFrame, title: str, path: Path) -> Path:
    """Success vs distance: a panel per maze size, a line and 95% band per series."""
    return panels_figure(table, "maze_size", "series", title, path, lambda s: f"{s}x{s}")


def markdown_table(table: pd.DataFrame) -> str:
    """Series x distance success (%), mean [95% interval], one block per maze size."""
    lines = []
    if "basis" in table.columns and table.basis.notna().any():
        lines += [f"Success (%) with 95% bootstrap intervals over {basis_phrase(table)}.", ""]
    empty = empty_distances(table)
    if empty:
        lines += [
            f"No task at d={', '.join(map(str, empty))}: no two free cells are that far apart "
            "in these mazes (the distances are left out; `missing.parquet` of each evaluation "
            "lists them).",
            "",
        ]
    distances = sorted(d for d in table.distance.unique() if d not in empty)
    for size in sorted(table.maze_size.unique()):
        lines += [f"### {size}x{size}", ""]
        lines.append("| series | " + " | ".join(f"d={d}" for d in distances) + " |")
        lines.append("| --- |" + " --- |" * len(distances))
        panel = table[table.maze_size == size]
        for name in dict.fromkeys(panel.series):
            rows = panel[panel.series == name].set_index("distance")
            cells = []
            for d in distances:
                if d not in rows.index or bool(rows.loc[d, "missing"]):
                    cells.append("-")
                else:
                    r = rows.loc[d]
                    cells.append(format_interval(r["mean"], r["lo"], r["hi"]))
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def empty_distances(table: pd.DataFrame) -> list[int]:
    """The distances with no episode in any series or maze size."""
    if table.empty or "missing" not in table:
        return []
    flags = table.groupby("distance")["missing"].all()
    return [int(d) for d, gone in flags.items() if bool(gone)]


def _percent(frame: pd.DataFrame) -> pd.DataFrame:
    """Rates in [0, 1] as percent with one decimal (mean, lo, hi)."""
    return frame.assign(**{c: (100 * frame[c]).round(1) for c in ("mean", "lo", "hi")})


def html_table(table: pd.DataFrame) -> str:
    """Series x distance cells 'mean [lo, hi]' (%) per maze size, as HTML."""
    if table.empty:
        return "<p>No results.</p>"
    blocks = []
    table = table[~table.distance.isin(empty_distances(table))]
    for size in sorted(table.maze_size.unique()):
        wide = wide_cells(table[table.maze_size == size], ["series"])
        blocks.append(f"<h3>{size}x{size}</h3>" + table_html(wide))
    return "\n".join(blocks)


def html_larger(larger: pd.DataFrame) -> str:
    """The larger-mazes cells 'method's [lo, hi] / paper (difference)' as HTML, a row per
    method and size."""
    from roughnav.report.larger_mazes import cell_text

    wide = larger.assign(cell=[cell_text(r) for _, r in larger.iterrows()]).pivot_table(
        index=["method", "maze_size"], columns="distance", values="cell", aggfunc="first"
    )
    wide.columns = [f"d={d}" for d in wide.columns]
    return table_html(wide.reset_index())


def build_report(
    uri: str,
    study: str,
    out_dir: str | Path,
    parent_run_id: str | None = None,
    profile: str | None = None,
    title: str | None = None,
    claims: list[str] | None = None,
    table_name: str | None = None,
    training: dict[str, int] | None = None,
    export: bool = False,
) -> dict[str, Any]:
    """Write the figure and tables of a tracked study into out_dir and log them to MLflow.

    ``claims``: the claim ids whose verdicts the report gives, and whose paper artefacts it
    regenerates (``report.artefacts``); ``table_name`` ``"table_larger_mazes"`` adds Appendix
    A's table beside the published one; ``training``: the number of training mazes per group
    (for the one-against-five comparison); ``export``: also write the data the report was
    made from to ``out_dir/data`` (``roughnav.report.data``), from which it can be rebuilt.
    """
    from roughnav.report.data import tracked_data, write_export
    from roughnav.tracking import log_artifacts

    described = {"title": title, "claims": claims, "table_name": table_name, "training": training}
    data = tracked_data(uri, study, parent_run_id, profile, described, units=export)
    result = write_report(data, out_dir)
    if export:
        result["written"] += write_export(data, Path(out_dir) / "data")
    log_artifacts(uri, data.parent_run_id, result["logged"], "report")
    return result


def report_from_export(folder: str | Path, out_dir: str | Path | None = None) -> dict[str, Any]:
    """Rebuild a report from its export (``folder/data``, or an export folder), into
    out_dir (default: the report folder the export is in)."""
    from roughnav.report.data import read_export

    folder = Path(folder)
    data = read_export(folder)
    if out_dir is None:
        out_dir = folder.parent if folder.name == "data" else folder
    return write_report(data, out_dir)


def write_report(data: Any, out_dir: str | Path) -> dict[str, Any]:
    """Write a study's report (figures, CSV, Markdown, HTML) from its ``ReportData``."""
    from roughnav.evaluation import write_table
    from roughnav.report.verdicts import verdict_markdown, verdicts

    study, profile, uri, parent = data.study, data.profile, data.tracking, data.parent_run_id
    title = data.described.get("title")
    claims = data.described.get("claims")
    table_name = data.described.get("table_name")
    training = data.described.get("training")
    results, missing, failures, provenance = (
        data.results,
        data.missing,
        data.failures,
        data.provenance,
    )
    if results.empty:
        table = pd.DataFrame(
            columns=["series", "maze_size", "distance", "mean", "lo", "hi", "basis", "missing"]
        )
    else:
        table = summarise(results, missing)
    out = Path(out_dir)
    extra: list[Path] = []  # the tables written besides the main ones
    figure = success_figure(table, title or study, out / f"{study}-success.png")
    csv = write_table(table, out / f"{study}-success.csv")
    note = profile_note(provenance["table"]["profile"])
    narrowing = data.narrowed
    if narrowing:  # a run of some of the study's methods or seeds: said before anything else
        note = " ".join(
            [
                f"Narrowed run: this invocation ran only {narrowing} of the study; the other "
                "methods and seeds are not in this report (`roughnav report --run ID` reads "
                "another invocation).",
                *([note] if note else []),
            ]
        )
    text = f"# {title or study}\n\n" + (f"**{note}**\n\n" if note else "")
    text += markdown_table(table)
    from roughnav.report.curves import curves_figure, final_success

    curves = data.curves
    curve_png = None
    if len(curves):  # Appendix D: one-step success during training, a line per controller
        curve_png = curves_figure(curves, title or study, out / f"{study}-training.png")
    final = final_success(curves) if len(curves) else None
    found = verdicts(table, list(claims or []), final) if len(table) else []
    if found:
        text += "\n## Claims\n\n" + verdict_markdown(found)
    short = None
    if "unseen-short" in (claims or []) and len(results) and (results.distance <= 3).any():
        short = short_distance_summary(results)  # Section 5.2 quotes d <= 3: ours 90, HER 78
        text += (
            "\n## Success at distance <= 3 (%, 95% interval)\n\n"
            + "\n".join(
                f"- {r.method}: {format_interval(r.mean, r.lo, r.hi)}" for r in short.itertuples()
            )
            + "\n\nThe paper: ours about 90, HER 78.\n"
        )
    from roughnav.report.artefacts import artefacts_markdown, paper_artefacts

    beyond = beyond_paper_profiles(provenance["table"]["profile"])
    label = f" ({', '.join(beyond)}: beyond the paper)" if beyond else ""
    artefacts = paper_artefacts(
        table, results, list(claims or []), out, study, training, note=label
    )
    text += artefacts_markdown(artefacts)
    drawn = realisations(results, missing) if len(results) else None
    drawn_cells = None
    if drawn is not None:
        drawn_cells = realisation_cells(drawn)
        text += (
            "\n## Noise realisations (success %, each draw alone; the tables above pool them)"
            "\n\n" + markdown_frame(drawn_cells)
        )
        extra.append(write_table(drawn, out / f"{study}-realisations.csv"))
    seeds = per_seed(results, missing)
    seeds_cells = seeds_verdicts = None
    if seeds is not None:
        seeds_cells = seed_cells(seeds)
        seeds_verdicts = seed_verdicts(results, missing, list(claims or []))
        text += (
            "\n## Training seeds (success %, each seed alone; the tables above average them)"
            "\n\n" + markdown_frame(seeds_cells)
        )
        by_claim: dict[str, list[str]] = {}
        for seed, found_on_seed in seeds_verdicts.items():
            for v in found_on_seed:
                by_claim.setdefault(v.claim, []).append(f"seed {seed} {v.status}")
        if by_claim:
            text += "\nVerdicts on each seed alone:\n\n"
            text += "".join(f"- {c}: {'; '.join(seen)}\n" for c, seen in by_claim.items())
        extra.append(write_table(seeds, out / f"{study}-seeds.csv"))
    larger = bands = None
    if table_name == "table_larger_mazes" and len(results):
        from roughnav.report import larger_mazes

        larger = larger_mazes.side_by_side(larger_mazes.reproduced_table(results))
        bands = larger_mazes.band_summary(larger)
        text += (
            f"\n## Appendix A: larger mazes (each method [95% interval] / paper (difference), %)"
            f"{label}" + "\n\n" + larger_mazes.markdown(larger, bands)
        )
        extra.append(write_table(larger, out / f"{study}-larger-mazes.csv"))
    tuning = data.tuning
    if tuning is not None:
        text += (
            f"\n## Tuning (MLflow run {tuning['run_id'][:12]})\n\n"
            f"Best: {tuning['best']} -> {tuning['best_value']}\n\n"
            + (markdown_frame(tuning["table"]) if len(tuning["table"]) else "No trials.\n")
        )
    if len(failures):
        text += "\n## Missing units\n\n" + "\n".join(
            f"- `{r.unit}`: {r.reason}" for r in failures.itertuples()
        )
        text += "\n"
    md = atomic_write_text(out / f"{study}-success.md", text)
    judged = {
        "study": study,
        "verdicts": [v.to_dict() for v in found],
        "seeds": {
            str(seed): [v.to_dict() for v in on_seed]
            for seed, on_seed in (seeds_verdicts or {}).items()
        },
        "missing_units": failures.to_dict(orient="records"),
    }
    verdicts_json = atomic_write_text(
        out / f"{study}-verdicts.json", json.dumps(judged, indent=1, default=str) + "\n"
    )
    bases = basis_phrase(table)
    html = render_report(
        out / "index.html",
        figure,
        {
            "title": title or study,
            "study": study,
            "profile": profile,
            "beyond_paper": note,
            "tracking": uri,
            "experiment_id": provenance["experiment_id"],
            "parent_run_id": parent,
            "verdicts": found,
            "bases": bases or "-",
            "table_html": html_table(table),
            "larger_html": larger is not None and html_larger(larger),
            "bands_html": larger is not None and table_html(bands.round(1)),
            "failures": failures.to_dict(orient="records"),
            "provenance": provenance["table"],
            "run_ids": provenance["run_ids"],
            "curves_png": curve_png and base64.b64encode(curve_png.read_bytes()).decode(),
            "short_html": short is not None and table_html(_percent(short)),
            "realisations_html": drawn_cells is not None and table_html(drawn_cells),
            "seeds_html": seeds_cells is not None and table_html(seeds_cells),
            "seeds_verdicts": [
                {"seed": seed, "verdicts": [(v.claim, v.status) for v in found]}
                for seed, found in (seeds_verdicts or {}).items()
            ],
            "tuning": tuning
            and {
                **tuning,
                "table_html": table_html(tuning["table"]) if len(tuning["table"]) else "",
            },
            "artefacts": [
                {
                    "title": a.title,
                    "paper": a.paper,
                    "png": a.figure and base64.b64encode(a.figure.read_bytes()).decode(),
                    "html": a.table is not None and table_html(a.table),
                }
                for a in artefacts
            ],
        },
    )
    drawn = [a.figure for a in artefacts if a.figure is not None]
    files = [p for p in (figure, csv, md, verdicts_json, html, curve_png, *drawn) if p]
    written = [Path(p) for p in (*files, *extra)]
    return {
        "figure": figure,
        "csv": csv,
        "markdown": md,
        "parent_run_id": parent,
        "table": table,
        "failures": failures,
        "verdicts": found,
        "larger_mazes": larger,
        "html": html,
        "provenance": provenance,
        "curves": curve_png,
        "artefacts": artefacts,
        "written": written,
        "logged": files,
        "study": study,
        "units": data.units,
    }


def report_stage(
    spec: dict[str, Any], inputs: dict[str, Any], out: Path, **context: Any
) -> dict[str, Any]:
    """The pipeline's report stage: the report of the running invocation, from MLflow."""
    tracking = context.get("tracking")
    if not tracking:
        raise RoughnavError("the report stage reads MLflow: run the study with tracking on")
    report = build_report(
        tracking["uri"],
        spec["study"],
        out,
        tracking["parent_run_id"],
        title=spec.get("title"),
        claims=spec.get("claims"),
        table_name=spec.get("table"),
        training=spec.get("training"),
    )
    names = {k: Path(report[k]).name for k in ("figure", "csv", "markdown")}
    table = report["table"]
    metrics = {"series": float(table.series.nunique()), "rows": float(len(table))}
    return {"outputs": names, "metrics": metrics}
