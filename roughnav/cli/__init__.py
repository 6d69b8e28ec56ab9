"""The ``roughnav`` command line: a thin layer over the library."""

from __future__ import annotations

import sys

import typer

try:  # typer >= 0.20 runs on its own copy of click
    from typer._click import exceptions as click_exceptions
except ImportError:  # pragma: no cover - older typer uses click itself
    from click import exceptions as click_exceptions

from roughnav.cli.bench import bench_app
from roughnav.cli.demo import demo
from roughnav.cli.diagnose import diagnose
from roughnav.cli.maze import maze_app
from roughnav.cli.navigate import evaluate, navigate, probe
from roughnav.cli.study import report, study_app
from roughnav.cli.train import train_app
from roughnav.cli.tune import tune
from roughnav.cli.workspace import workspace_app
from roughnav.errors import Interrupted, RoughnavError

app = typer.Typer(
    name="roughnav",
    help="Hierarchical robot navigation with rough 2-D maps: mazes, studies and reports.",
    no_args_is_help=True,
    add_completion=True,
    pretty_exceptions_enable=False,
)


@app.callback()
def world(
    ctx: typer.Context,
    wall_textures: str = typer.Option(
        "theme",
        "--wall-textures",
        help="the simulator's wall textures for train, evaluate and navigate: theme (one look "
        "in every maze, the default), per-maze or per-face (a texture per wall face); "
        "studies set theirs with `render:`",
    ),
) -> None:
    """Hierarchical robot navigation with rough 2-D maps: mazes, studies and reports."""
    from roughnav.learned.huge_pages import huge_pages_setting
    from roughnav.sim import RenderSettings, render_defaults

    huge_pages_setting()  # ROUGHNAV_HUGE_PAGES, checked before any work

    try:  # RenderSettings checks the value and names what is allowed
        settings = RenderSettings(wall_textures=wall_textures)
    except ValueError as error:
        raise typer.BadParameter(str(error), param_hint="--wall-textures") from None
    ctx.with_resource(render_defaults(settings))


app.add_typer(maze_app, name="maze")
app.add_typer(bench_app, name="bench")
app.add_typer(train_app, name="train")
app.add_typer(study_app, name="study")
app.add_typer(workspace_app, name="workspace")
app.command("report")(report)
app.command("tune")(tune)
app.command("demo")(demo)
app.command("navigate")(navigate)
app.command("evaluate")(evaluate)
app.command("probe")(probe)
app.command("diagnose")(diagnose)


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; bad input is reported as one line on stderr with exit status 2."""
    command = typer.main.get_command(app)
    try:
        code = command.main(args=argv, prog_name="roughnav", standalone_mode=False)
        if isinstance(code, int):  # click returns a typer.Exit's code when not standalone
            return code
    except RoughnavError as exc:
        print(f"roughnav: error: {exc}", file=sys.stderr)
        return 2
    except Interrupted as exc:
        print(f"roughnav: {exc}", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        print("roughnav: interrupted", file=sys.stderr)
        return 130
    except click_exceptions.NoArgsIsHelpError as exc:
        print(exc.ctx.get_help() if exc.ctx else str(exc))
        return 0
    except click_exceptions.UsageError as exc:
        where = f"{exc.ctx.command_path}: " if exc.ctx else ""
        print(f"roughnav: error: {where}{exc.format_message()}", file=sys.stderr)
        return 2
    except click_exceptions.ClickException as exc:
        print(f"roughnav: error: {exc.format_message()}", file=sys.stderr)
        return 2
    except typer.Exit as exc:
        return int(exc.exit_code)
    except typer.Abort:
        print("roughnav: aborted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
