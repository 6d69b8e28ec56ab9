"""The report stage: a study invocation's report, read back from MLflow as it ends."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from roughnav.errors import RoughnavError
from roughnav.report.build import build_report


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
