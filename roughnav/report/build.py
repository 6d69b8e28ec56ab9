"""Building a study's report: the figure, tables, verdicts, paper artefacts and HTML page
written from its ``ReportData`` (read from MLflow or from an export), and its notes."""

from __future__ import annotations

import base64
import json
from pathlib import Path
from typing import Any

import pandas as pd

from roughnav.report.html import render_report, table_html
from roughnav.report.intervals import (
    basis_phrase,
    format_interval,
    short_distance_summary,
)
from roughnav.report.markdown import markdown_frame
from roughnav.report.tables import (
    _percent,
    html_larger,
    html_table,
    markdown_table,
    per_seed,
    realisation_cells,
    realisations,
    seed_cells,
    seed_verdicts,
    success_figure,
    summarise,
)
from roughnav.storage import atomic_write_text

#: What a verdict's "rests on" says, under every report's claims.
RESTS_ON = (
    '"Rests on" names the training seeds pooled, how many of them, judged alone, give the '
    "same verdict, and in how many redraws of the seeds, mazes and tasks (drawn with "
    "replacement, shared by every method) the verdict holds: near 100% the data settle it, "
    "near 50% another draw would likely overturn it."
)

#: Profiles whose methods go beyond the paper: their reports say so at the top.
BEYOND_PAPER = {"improved"}


BEYOND_PAPER_NOTE = (
    "Beyond the paper: the {profile} profile adds roughnav's levers (map-noise augmented "
    "CVAE, noisy relabel pool, goals 1..3 tiles away with hindsight, five training mazes, a "
    "longer schedule, landmarks retrieved from other mazes' real views instead of decoded); "
    "its numbers are not the paper's method."
)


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


def beyond_paper_profiles(profiles: str) -> list[str]:
    """Those of the runs' profiles (comma-separated) that go beyond the paper."""
    return sorted(set(profiles.split(", ")) & BEYOND_PAPER)


def beyond_paper_note(profiles: str) -> str | None:
    """The report's warning when the runs' profiles (comma-separated) go beyond the paper."""
    beyond = beyond_paper_profiles(profiles)
    return BEYOND_PAPER_NOTE.format(profile=", ".join(beyond)) if beyond else None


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


def cpu_with_kernels(table: dict[str, str]) -> str:
    """A provenance table's CPU with torch's kernels for it, 'AMD EPYC (AVX2 kernels)'."""
    kernels = table.get("torch CPU capability")
    return table["CPU"] + (f" ({kernels} kernels)" if kernels else "")


def write_report(data: Any, out_dir: str | Path) -> dict[str, Any]:
    """Write a study's report (figures, CSV, Markdown, HTML) from its ``ReportData``."""
    from roughnav.evaluation import write_table
    from roughnav.report.stability import report_stability
    from roughnav.report.verdicts import seed_support, verdict_markdown, verdicts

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
    if data.tuning is not None:  # relabel-50 from the search's trials: all four proportions
        from roughnav.report.tuning import trials_final

        from_trials = trials_final(data.tuning["table"])
        final = final if from_trials is None else from_trials
    found = verdicts(table, list(claims or []), final) if len(table) else []
    seeds = per_seed(results, missing)
    seeds_verdicts = (
        seed_verdicts(results, missing, list(claims or [])) if seeds is not None else None
    )
    trained_seeds = (
        sorted(int(s) for s in results.train_seed.unique())
        if len(results) and "train_seed" in results
        else []
    )
    support = seed_support(found, trained_seeds, seeds_verdicts)
    search = data.tuning["table"] if data.tuning is not None else None
    stability = report_stability(results, missing, found, curves, search)
    for claim, held in stability.items():
        support[claim] = "; ".join([*filter(None, [support.get(claim)]), held.phrase()])
    if found:
        ptable = provenance["table"]
        text += "\n## Claims\n\n" + verdict_markdown(found, support or None)
        text += (
            f"\nJudged on runs computed on: CPU {cpu_with_kernels(ptable)}, precision "
            f"{ptable['precision']}, device {ptable.get('device', 'cpu')}. {RESTS_ON}\n"
        )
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
    seeds_cells = None
    if seeds is not None:
        seeds_cells = seed_cells(seeds)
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
        "verdicts": [
            {
                **v.to_dict(),
                "rests_on": support.get(v.claim),
                **({"stability": stability[v.claim].to_dict()} if v.claim in stability else {}),
            }
            for v in found
        ],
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
            "support": support,
            "rests_on_note": RESTS_ON,
            "computed_on": {
                "cpu": cpu_with_kernels(provenance["table"]),
                "precision": provenance["table"]["precision"],
                "device": provenance["table"].get("device", "cpu"),
            },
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
        "support": support,
        "larger_mazes": larger,
        "html": html,
        "provenance": provenance,
        "curves": curve_png,
        "artefacts": artefacts,
        "written": written,
        "logged": files,
        "study": study,
        "units": data.units,
        "narrowed": data.narrowed,
    }
