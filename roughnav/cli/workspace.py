"""``roughnav workspace gc``: remove what no run of this checkout can use again."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import typer

from roughnav.errors import RoughnavError

workspace_app = typer.Typer(
    help="The workspace of finished units and mid-run states.", no_args_is_help=True
)


def _megabytes(n: int) -> str:
    return f"{n / 1e6:.1f} MB"


@workspace_app.command("gc")
def gc(
    workspace: Path | None = typer.Option(None, "--workspace", help="Default ./workspace."),
    dry_run: bool = typer.Option(False, "--dry-run", help="Say what would go; remove nothing."),
    yes: bool = typer.Option(False, "--yes", "-y", help="Remove without asking."),
    as_json: bool = typer.Option(False, "--json", help="Print what goes as one JSON object."),
) -> None:
    """Remove units and mid-run states computed under other code or libraries (adopt first)."""
    from roughnav.pipeline import Workspace
    from roughnav.pipeline.gc import collect, plan, size

    ws = Workspace(workspace)
    if not (ws.root / "units").is_dir():
        raise RoughnavError(f"--workspace {ws.root}: no units/ folder there (not a workspace)")
    items = plan(ws)
    freed = size(items)
    if as_json:
        if not dry_run and items:
            items = collect(ws, items)
        record = {"workspace": str(ws.root), "dry_run": dry_run, "bytes": freed}
        typer.echo(json.dumps(record | {"removed": [i.as_dict() for i in items]}, indent=1))
        return
    for item in items:
        what = {"resume": "mid-run state of ", "broken": "broken folder "}.get(item.kind, "")
        verb = "would remove" if dry_run else "remove"
        typer.echo(f"{verb} {what}{item.name} [{item.short}] ({item.reason})")
    counts = Counter(item.kind for item in items)
    parts = [f"{counts['unit']} units", f"{counts['resume']} mid-run states"]
    parts += [f"{counts['broken']} broken folders"] if counts["broken"] else []
    summary = f"{', '.join(parts[:-1])} and {parts[-1]}, {_megabytes(freed)}"
    if not items:
        typer.echo(f"{ws.root}: nothing to remove")
        return
    if dry_run:
        typer.echo(f"{ws.root}: would remove {summary}")
        return
    if not yes:
        typer.confirm(f"Remove {summary} from {ws.root}?", abort=True)
    done = collect(ws, items)
    typer.echo(f"{ws.root}: removed {len(done)} of {len(items)} ({summary} planned)")
