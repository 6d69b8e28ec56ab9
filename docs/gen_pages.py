"""Pages the docs site generates at build time (mkdocs-gen-files): the CLI reference from the
Typer app, the study-file reference from the pydantic models, and one page per study from its
study file, its claims and its committed reports."""

from __future__ import annotations

import json
import shutil
import types
import typing
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]


def cli_reference() -> str:
    """Every command, its arguments and options, as Markdown (from the Typer app)."""
    import click
    import typer
    import typer.cli

    from roughnav.cli import app

    command = typer.main.get_command(app)
    context = click.Context(command, info_name="roughnav")
    text = typer.cli.get_docs_for_click(
        obj=command, ctx=context, name="roughnav", title="Command line"
    )
    intro = (
        "Generated from the command line itself (`roughnav COMMAND --help` prints the same). "
        "Bad input to any command (a bad flag, maze, study file or config value) is one line "
        "on standard error naming it and what is allowed, with exit status 2.\n\n"
    )
    head, _, rest = text.partition("\n\n")
    return f"{head}\n\n{intro}{rest}"


def _type_name(annotation: Any) -> str:
    """A field's type as a reader writes it in YAML."""
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin is typing.Annotated:
        return _type_name(args[0])
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_name(a) for a in args)
    if origin is typing.Literal:
        return " \\| ".join(f"`{a}`" for a in args)
    if origin in (list, tuple):
        return f"list of {_type_name(args[0])}" if args else "list"
    if origin is dict:
        return f"map of {_type_name(args[1])}" if args else "map"
    if annotation is type(None):
        return "null"
    if isinstance(annotation, type):
        return {"str": "string", "int": "integer", "float": "number", "bool": "boolean"}.get(
            annotation.__name__, annotation.__name__
        )
    return str(annotation).replace("typing.", "")


def _default(field: Any) -> str:
    """A field's default as YAML would show it, or 'required'."""
    if field.is_required():
        return "required"
    value = field.default
    if hasattr(value, "model_dump"):
        return "see below"
    if isinstance(value, list) and value and hasattr(value[0], "model_dump"):
        return "`" + str([v.model_dump(mode="json") for v in value]) + "`"
    if value in ({}, [], None):
        return {dict: "`{}`", list: "`[]`"}.get(type(value), "unset")
    return f"`{value}`"


def _models(model: Any, seen: dict[str, Any]) -> None:
    """Every pydantic model reachable from a model's fields, in order of first use."""
    from pydantic import BaseModel

    seen.setdefault(model.__name__, model)
    for field in model.model_fields.values():
        stack = [field.annotation]
        while stack:
            annotation = stack.pop()
            if isinstance(annotation, type) and issubclass(annotation, BaseModel):
                if annotation.__name__ not in seen:
                    _models(annotation, seen)
            stack.extend(typing.get_args(annotation))


def study_file_reference() -> str:
    """Every key of a study file with its type, default and meaning (from the models)."""
    from roughnav.pipeline.schema import Study, StudyFile

    lines = [
        "# Study-file keys",
        "",
        "Generated from roughnav's study schema (`roughnav.pipeline.schema`): every key, its",
        "type, its default and what it means. An unknown key, a wrong type or a value out of",
        "range is one line naming the file, the key path and what is allowed. The",
        "[study-file guide](../guide/study-files.md) explains how the parts fit together.",
        "",
    ]
    models: dict[str, Any] = {}
    _models(StudyFile, models)
    _models(Study, models)
    for name, model in models.items():
        title = {"StudyFile": "The file", "Study": "`study:` (and each profile)"}.get(name, name)
        lines += [f"## {title}", "", " ".join((model.__doc__ or "").split()), ""]
        lines += ["| key | type | default | meaning |", "| --- | --- | --- | --- |"]
        for key, field in model.model_fields.items():
            meaning = " ".join((field.description or "").split()).replace("|", "\\|")
            lines.append(
                f"| `{key}` | {_type_name(field.annotation)} | {_default(field)} | {meaning} |"
            )
        lines.append("")
    return "\n".join(lines)


def _intro(path: Path) -> str:
    """The comment block that opens a study file, as prose."""
    words = []
    for line in path.read_text().splitlines():
        if not line.startswith("#"):
            break
        words.append(line.lstrip("#").strip())
    return " ".join(words)


def study_page(path: Path, images: list[tuple[Path, str]]) -> str:
    """A study's page: what it reproduces, its claims and rules, its profiles and what they
    cost in units, and its latest committed results."""
    from roughnav.claims import claim as find_claim
    from roughnav.cli.study import pipelines_dir
    from roughnav.pipeline import (
        expand,
        load_pipeline,
        load_study_file,
        resolve_study,
        study_profiles,
        unit_counts,
    )
    from roughnav.report.verdicts import RULES

    pipeline = load_pipeline(pipelines_dir() / "standard.yaml")
    doc = load_study_file(path)
    name = path.stem
    study = doc.study
    paper = study.get("paper", {})
    where = ", ".join(str(paper[k]) for k in ("section", "figure", "table") if paper.get(k))
    lines = [f"# {study.get('title', name)}", "", f"**Reproduces:** {where}.", ""]
    lines += [_intro(path), ""]
    lines += ["```bash", f"roughnav study run {name} --profile {doc.default_profile}"]
    lines += [f"roughnav report {name} --profile {doc.default_profile}", "```", ""]
    lines += ["## Claims", ""]
    for claim_id in study.get("claims", []):
        text = find_claim(claim_id).get("text", "")
        rule = RULES.get(claim_id)
        lines += [f"- **`{claim_id}`**: {text}"]
        if rule is not None and rule.__doc__:
            lines += [f"    *Rule:* {' '.join(rule.__doc__.split())}"]
    table = paper.get("table")
    if table:
        lines += ["", *published_table(table)]
    lines += ["", "## Profiles", ""]
    lines += [
        "| profile | units (by stage) | training seeds | title |",
        "| --- | --- | --- | --- |",
    ]
    for profile in study_profiles(path):
        resolved = resolve_study(path, profile)
        counts = dict(unit_counts(expand(resolved, pipeline)))
        total = counts.pop("total", sum(counts.values()))
        by_stage = ", ".join(f"{k} {v}" for k, v in counts.items())
        mark = " (default)" if profile == doc.default_profile else ""
        lines.append(
            f"| `{profile}`{mark} | {total}: {by_stage} | "
            f"{'seed' if len(resolved.seeds) == 1 else 'seeds'} "
            f"{', '.join(map(str, resolved.seeds))} | {resolved.report_title} |"
        )
    lines += [
        "",
        "`roughnav study show NAME --profile P` prints a profile's resolved config; the",
        "[profiles guide](../guide/profiles.md) says what each scale costs.",
        "",
        "## Committed results",
        "",
    ]
    reports = sorted((ROOT / "reports" / name).glob("*/data/export.json"))
    if not reports:
        lines += [
            "None committed yet. Run the study, then `roughnav report "
            f"{name} --profile P --out reports/{name}/P` and `make reports`.",
            "",
        ]
    for export in reports:
        folder = export.parent.parent
        profile = folder.name  # the record's folder: the profile, or PROFILE-KIND beside it
        table = json.loads(export.read_text())["provenance"]["table"]
        machine = f"{table['CPU']}, {table['precision']}"
        heading = f"Profile `{table['profile']}`"
        if profile != table["profile"]:
            heading += f" (record `{profile}`)"
        lines += [f"### {heading}: {machine}", ""]
        figure = folder / f"{name}-success.png"
        if figure.is_file():
            target = f"studies/img/{name}-{profile}-success.png"
            images.append((figure, target))
            lines += [f"![{name} ({profile})](img/{name}-{profile}-success.png)", ""]
        markdown = (folder / f"{name}-success.md").read_text()
        body = markdown.split("\n", 1)[1] if markdown.startswith("# ") else markdown
        body = body.replace("\n## ", "\n#### ").replace("\n### ", "\n##### ")
        lines += [body.strip(), ""]
        lines += [
            f"The whole report, with its provenance, is `reports/{name}/{profile}/index.html`;",
            f"its data is `reports/{name}/{profile}/data/`.",
            "",
        ]
    return "\n".join(lines)


def published_table(name: str) -> list[str]:
    """A published table of ``claims.yaml`` (mean success %, standard error), as Markdown."""
    from roughnav.claims import paper_claims

    table = paper_claims()[name]
    distances = table["distances"]
    lines = [
        "## Published",
        "",
        f"The paper's table, success % (standard error): {table.get('method', 'the method')},"
        f" trained on {table.get('trained_on', '')}, tested on {table.get('tested_on', '')}.",
        "",
        "| size | " + " | ".join(f"d={d}" for d in distances) + " |",
        "| --- |" + " --- |" * len(distances),
    ]
    for size, row in table["rows"].items():
        cells = [f"{m} ({e})" for m, e in zip(row["mean"], row["stderr"], strict=True)]
        lines.append(f"| {size}x{size} | " + " | ".join(cells) + " |")
    bands = table.get("summary") or {}
    if bands:
        lines += ["", "Bands as printed: " + "; ".join(f"{k}: {v}" for k, v in bands.items()) + "."]
    return lines


def studies_index() -> str:
    """The table of every study: what it reproduces, its claims and profiles."""
    from roughnav.pipeline import load_study_file, study_profiles

    lines = [
        "# Studies",
        "",
        "One study file per experiment of the paper (`studies/`), each with its profiles.",
        "`roughnav study list` prints this table.",
        "",
        "| study | reproduces | claims | profiles |",
        "| --- | --- | --- | --- |",
    ]
    for path in sorted((ROOT / "studies").glob("*.yaml")):
        study = load_study_file(path).study
        paper = study.get("paper", {})
        where = ", ".join(str(paper[k]) for k in ("section", "figure", "table") if paper.get(k))
        claims = ", ".join(f"`{c}`" for c in study.get("claims", []))
        profiles = ", ".join(study_profiles(path))
        lines.append(f"| [{path.stem}]({path.stem}.md) | {where} | {claims} | {profiles} |")
    return "\n".join(lines) + "\n"


def generate(write: Any, copy: Any) -> None:
    """Write every generated page through ``write(path, text)`` and figure through
    ``copy(source, path)``."""
    write("reference/cli.md", cli_reference())
    write("reference/study-file.md", study_file_reference())
    write("studies/index.md", studies_index())
    images: list[tuple[Path, str]] = []
    for path in sorted((ROOT / "studies").glob("*.yaml")):
        write(f"studies/{path.stem}.md", study_page(path, images))
    for source, target in images:
        copy(source, target)


def _main() -> None:
    import mkdocs_gen_files

    def write(path: str, text: str) -> None:
        with mkdocs_gen_files.open(path, "w") as handle:
            handle.write(text)

    def copy(source: Path, path: str) -> None:
        with mkdocs_gen_files.open(path, "wb") as handle, source.open("rb") as data:
            shutil.copyfileobj(data, handle)

    generate(write, copy)


if __name__ in ("__main__", "<run_path>") or __name__.startswith("mkdocs_gen_files"):
    _main()
