"""What a study's report is made of, read from MLflow or from an export, and written as one.

A report is a function of its ``ReportData``: the episodes and missing distances of the
evaluate units, the units without results, the provenance, the training curves and the
tuning search that ended last. ``tracked_data`` reads it from a tracking store; ``write_export``
writes it as plain files (``export.json``, Parquet tables, the tuning plots) that can be
committed beside the report; ``read_export`` reads such a folder back, so that the report
can be regenerated, and judged by today's code, without the workspace that ran it.
"""

from __future__ import annotations

import base64
import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from roughnav.errors import RoughnavError
from roughnav.storage import atomic_write_bytes, atomic_write_text

#: The version of the export layout; a folder of another version is refused.
EXPORT_FORMAT = 1
#: The export's index file, in the export folder (``data/`` of a committed report).
EXPORT_FILE = "export.json"
#: The tables of an export, each ``NAME.parquet``.
TABLES = ("results", "missing", "curves")


@dataclass
class ReportData:
    """Everything a study's report shows, wherever it was read from."""

    study: str
    profile: str | None
    described: dict[str, Any]
    results: pd.DataFrame
    missing: pd.DataFrame
    failures: pd.DataFrame
    provenance: dict[str, Any]
    parent_run_id: str
    tracking: str
    narrowed: str | None = None
    curves: pd.DataFrame = field(default_factory=pd.DataFrame)
    tuning: dict[str, Any] | None = None
    units: list[dict[str, Any]] = field(default_factory=list)


def tracked_data(
    uri: str,
    study: str,
    parent_run_id: str | None = None,
    profile: str | None = None,
    described: dict[str, Any] | None = None,
    units: bool = False,
) -> ReportData:
    """A study invocation's report data, read from a tracking store (``units``: also every
    unit run's resolved config and provenance, as an export records them)."""
    from roughnav.report.curves import training_curves
    from roughnav.report.tracked import invocation_tag, results_from_mlflow
    from roughnav.report.tuning import tracked_tuning

    results, missing, parent, failures, provenance = results_from_mlflow(
        uri, study, parent_run_id, profile
    )
    curves = training_curves(uri, parent, provenance["experiment_id"])
    with tempfile.TemporaryDirectory() as tmp:
        tuning = tracked_tuning(uri, provenance["experiment_id"], Path(tmp))
    return ReportData(
        study=study,
        profile=profile,
        described=dict(described or {}),
        results=results,
        missing=missing,
        failures=failures,
        provenance=provenance,
        parent_run_id=parent,
        tracking=uri,
        narrowed=invocation_tag(uri, parent, "narrowed"),
        curves=curves,
        tuning=tuning,
        units=unit_records(uri, parent, provenance["experiment_id"]) if units else [],
    )


def unit_records(uri: str, parent_run_id: str, experiment_id: str) -> list[dict[str, Any]]:
    """One record per unit run of an invocation: its name, stage, status, whether it was
    cached, when it ran, its resolved config and what computed it."""
    from roughnav.tracking import nested_runs

    runs = nested_runs(uri, parent_run_id, experiment_id)
    records = []
    for _, run in runs.iterrows():

        def group(prefix: str, row: pd.Series = run) -> dict[str, str]:
            return {
                k.removeprefix(prefix): str(v)
                for k, v in row.items()
                if k.startswith(prefix) and isinstance(v, str)
            }

        provenance = group("tags.provenance.")
        provenance.pop("host", None)  # a machine's name is not a result
        if "command" in provenance:
            provenance["command"] = portable_command(provenance["command"])
        start = run.get("start_time")
        records.append(
            {
                "unit": str(run.get("tags.unit", run.run_id)),
                "stage": str(run.get("tags.stage", "")),
                "status": str(run.status),
                "cached": str(run.get("tags.cached", "")),
                "run_id": str(run.run_id),
                "date": start.isoformat(timespec="seconds") if pd.notna(start) else None,
                "provenance": provenance,
                "runtime": group("tags.runtime."),
                "resolved": group("params.resolved."),
            }
        )
    return sorted(records, key=lambda r: r["unit"])


def portable_command(command: str) -> str:
    """A recorded command line with its program named, not its path (``/x/.venv/bin/roughnav
    study run`` -> ``roughnav study run``)."""
    program, _, rest = command.partition(" ")
    name = os.path.basename(program)
    return f"{name} {rest}".strip()


def portable_tracking(uri: str) -> str:
    """A tracking URI as an export records it: a local store by its file name only."""
    if uri.startswith("sqlite:///"):
        return "sqlite:///" + Path(uri.removeprefix("sqlite:///")).name
    return uri


def write_export(data: ReportData, folder: Path) -> list[Path]:
    """Write a report's data as an export folder; return the files written."""
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for name in TABLES:
        frame = getattr(data, name)
        path = folder / f"{name}.parquet"
        written.append(atomic_write_bytes(path, _parquet(frame)))
    tuning = None
    if data.tuning is not None:
        tuning = {k: data.tuning[k] for k in ("run_id", "best", "best_value")}
        written.append(atomic_write_text(folder / "tuning.csv", data.tuning["table"].to_csv()))
        for name, png in sorted(data.tuning.get("figures", {}).items()):
            written.append(atomic_write_bytes(folder / f"tuning-{name}.png", base64.b64decode(png)))
    index = {
        "format": EXPORT_FORMAT,
        "study": data.study,
        "profile": data.profile,
        "described": data.described,
        "parent_run_id": data.parent_run_id,
        "tracking": portable_tracking(data.tracking),
        "narrowed": data.narrowed,
        "provenance": {**data.provenance, "table": _portable_table(data.provenance["table"])},
        "failures": data.failures.to_dict(orient="records"),
        "tuning": tuning,
        "units": data.units,
    }
    text = json.dumps(index, indent=1, sort_keys=True, default=str) + "\n"
    written.append(atomic_write_text(folder / EXPORT_FILE, text))
    return written


def _portable_table(table: dict[str, str]) -> dict[str, str]:
    """The report's provenance table with each command's program named, not its path."""
    commands = [portable_command(c) for c in table.get("command", "-").split(", ")]
    return {**table, "command": ", ".join(sorted(set(commands)))}


def _parquet(frame: pd.DataFrame) -> bytes:
    """A table as Parquet bytes (an empty table keeps its columns)."""
    import io

    buffer = io.BytesIO()
    frame.reset_index(drop=True).to_parquet(buffer, index=False)
    return buffer.getvalue()


def is_export(folder: Path) -> bool:
    """Whether a folder holds an export (``export.json``), or a report with one in ``data/``."""
    return (folder / EXPORT_FILE).is_file() or (folder / "data" / EXPORT_FILE).is_file()


def read_export(folder: Path) -> ReportData:
    """A report's data read back from an export folder (or a report folder with ``data/``)."""
    folder = Path(folder)
    if not (folder / EXPORT_FILE).is_file() and (folder / "data" / EXPORT_FILE).is_file():
        folder = folder / "data"
    path = folder / EXPORT_FILE
    try:
        index = json.loads(path.read_text())
    except FileNotFoundError:
        raise RoughnavError(f"{folder}: no {EXPORT_FILE}: not a report export") from None
    except (OSError, ValueError) as error:
        raise RoughnavError(f"{path}: unreadable export: {error}") from None
    if not isinstance(index, dict) or index.get("format") != EXPORT_FORMAT:
        found = index.get("format") if isinstance(index, dict) else None
        raise RoughnavError(
            f"{path}: export format {found!r}; this roughnav reads format {EXPORT_FORMAT}"
        )
    tables = {}
    for name in TABLES:
        table = folder / f"{name}.parquet"
        try:
            tables[name] = pd.read_parquet(table)
        except Exception as error:  # noqa: BLE001 - any unreadable table is the same fault
            raise RoughnavError(f"{table}: unreadable export table: {error}") from None
    tuning = index.get("tuning")
    if tuning is not None:
        table = pd.read_csv(folder / "tuning.csv", index_col=0)
        figures = {
            p.stem.removeprefix("tuning-"): base64.b64encode(p.read_bytes()).decode()
            for p in sorted(folder.glob("tuning-*.png"))
        }
        tuning = {**tuning, "table": table, "figures": figures}
    return ReportData(
        study=index["study"],
        profile=index.get("profile"),
        described=index.get("described") or {},
        results=tables["results"],
        missing=tables["missing"],
        failures=pd.DataFrame(index.get("failures") or [], columns=["unit", "reason"]),
        provenance=index["provenance"],
        parent_run_id=index["parent_run_id"],
        tracking=index.get("tracking") or "-",
        narrowed=index.get("narrowed"),
        curves=tables["curves"],
        tuning=tuning,
        units=index.get("units") or [],
    )


def find_exports(root: Path) -> list[Path]:
    """Every report folder under root whose ``data/`` holds an export, sorted."""
    return sorted(p.parent.parent for p in Path(root).glob(f"**/data/{EXPORT_FILE}"))
