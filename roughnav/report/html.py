"""The self-contained HTML report (Jinja2 templates in ``report/templates``, figures inlined)."""

from __future__ import annotations

import base64
from pathlib import Path
from typing import Any

import pandas as pd
from jinja2 import Environment, FileSystemLoader, select_autoescape
from markupsafe import Markup, escape

TEMPLATES = Path(__file__).with_name("templates")


def _environment() -> Environment:
    return Environment(
        loader=FileSystemLoader(TEMPLATES), autoescape=select_autoescape(["html", "j2"])
    )


def run_linker(uri: str, experiment_id: str | None) -> Any:
    """A template function: a run id as a link into the MLflow UI when the store is a server."""

    def link(run_id: str) -> Markup:
        text = escape(str(run_id)[:12])
        if uri.startswith(("http://", "https://")) and experiment_id:
            href = f"{uri.rstrip('/')}/#/experiments/{experiment_id}/runs/{run_id}"
            return Markup(f'<a href="{escape(href)}"><code>{text}</code></a>')
        return Markup(f"<code>{text}</code>")

    return link


def table_html(frame: pd.DataFrame) -> str:
    """A DataFrame as an escaped HTML table without its index."""
    return frame.to_html(index=False, escape=True, na_rep="-", border=0)


def render_report(path: Path, figure: Path, context: dict[str, Any]) -> Path:
    """Write ``index.html`` for one study report (the figure embedded as base64 PNG)."""
    from roughnav.storage import atomic_write_text

    env = _environment()
    env.globals["run_link"] = run_linker(context["tracking"], context.get("experiment_id"))
    png = base64.b64encode(Path(figure).read_bytes()).decode("ascii")
    html = env.get_template("report.html.j2").render(figure_png=png, **context)
    return atomic_write_text(path, html)


def render_template(name: str, path: Path, context: dict[str, Any]) -> Path:
    """Write one template's page (figures already inlined in the context)."""
    from roughnav.storage import atomic_write_text

    return atomic_write_text(path, _environment().get_template(name).render(**context))


def render_index(path: Path, reports: list[dict[str, Any]], kinds: list[dict[str, Any]]) -> Path:
    """Write the index of every tracked study's report, with its claims judged on each kind."""
    from roughnav.report.index import differs
    from roughnav.storage import atomic_write_text

    html = (
        _environment()
        .get_template("index.html.j2")
        .render(
            reports=reports,
            kinds=[{**item, "held": differs(item)} for item in kinds],
        )
    )
    return atomic_write_text(path, html)
