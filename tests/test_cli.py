import subprocess
import sys

import pytest

from roughnav.cli import main


def _command_paths(command, path=()):
    yield path
    for name, sub in getattr(command, "commands", {}).items():
        yield from _command_paths(sub, (*path, name))


def test_every_command_prints_its_help(capsys):
    # Help text is rich markup: a bracketed word such as "[/PROFILE]" crashed `diagnose --help`.
    import typer

    from roughnav.cli import app

    paths = list(_command_paths(typer.main.get_command(app)))
    assert ("diagnose",) in paths and ("study", "run") in paths
    for path in paths:
        assert main([*path, "--help"]) == 0, path
        assert "Usage: roughnav" in capsys.readouterr().out, path


def test_maze_show_prints_and_writes_png(tmp_path, capsys):
    out = tmp_path / "m.png"
    assert main(["maze", "show", "9", "1", "--noise", "0.2", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert out.exists() and out.read_bytes()[:4] == b"\x89PNG"
    assert "#" in text and f"wrote {out}" in text


def test_maze_show_takes_a_plugged_in_noise_kind(tmp_path, capsys, monkeypatch):
    (tmp_path / "cli_noise.py").write_text(
        "from roughnav.plugins import noise_plugin\n\n\n"
        "@noise_plugin\n"
        "def walled(grid, q, rng):\n"
        "    out = grid.copy()\n"
        "    out[1:-1, 1:-1] = 1\n"
        "    return out\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    args = ["maze", "show", "9", "1", "--noise", "0.2", "--out", str(tmp_path / "m.png")]
    assert main([*args, "--noise-kind", "cli_noise:walled"]) == 0
    rough = capsys.readouterr().out.splitlines()[1:10]  # the rough map is the right column
    assert all(set(line.split()[-1]) == {"#"} for line in rough)  # every cell a wall
    assert main([*args, "--noise-kind", "cli_noise:absent"]) == 2
    assert "'cli_noise' has no 'absent'" in capsys.readouterr().err


def test_maze_export_then_show_file(tmp_path, capsys):
    path = tmp_path / "m.txt"
    assert main(["maze", "export", "7", "2", "--out", str(path)]) == 0
    assert main(["maze", "show", "--file", str(path), "--out", str(tmp_path / "m.png")]) == 0
    assert (tmp_path / "m.png").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["maze", "show", "12", "0"], "maze size 12 is invalid"),
        (["maze", "show", "3", "0"], "maze size 3 is invalid"),
        (["maze", "show", "9", "0", "--cell", "0,0"], "--cell 0,0 is a wall"),
        (["maze", "show", "9", "0", "--cell", "a,b"], "is not ROW,COL"),
        (["maze", "show", "9", "0", "--noise", "1.5"], "outside [0, 1]"),
        (["maze", "show", "9", "0", "--noise-kind", "salt"], "unknown noise kind 'salt'"),
        (["maze", "show", "9", "0", "--bogus"], "No such option"),
        (["train", "cvae", "--config", "nope"], "unknown CVAE config 'nope'"),
        (["train", "controller", "--config", "nope"], "unknown controller config 'nope'"),
        (["train", "controller", "--relabel", "0.5"], "--relabel > 0 needs --cvae"),
        (["train", "controller", "--env", "water"], "unknown env 'water'"),
        (["train", "controller", "--mazes", "paper:8:0"], "maze size 8 is invalid"),
        (["train", "her", "--mazes", "mosaic:7:0"], "is not an integer"),
        (["train", "controller", "--mazes", "paper:7:x"], "maze 'paper:7:x': seeds 'x' are"),
        (["maze", "stats", "paper:7:3-1"], "maze 'paper:7:3-1': seeds '3-1': HI is below LO"),
    ],
)
def test_bad_inputs_get_one_line_errors(args, message, capsys):
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


def test_bad_maze_file_names_file_and_line(tmp_path, capsys):
    path = tmp_path / "bad.txt"
    path.write_text("*****\n* ? *\n*****\n")
    assert main(["maze", "show", "--file", str(path)]) == 2
    err = capsys.readouterr().err
    assert "bad.txt line 2 column 3: unknown character '?'" in err


def test_console_script_exits_nonzero_on_bad_input():
    result = subprocess.run(
        [sys.executable, "-m", "roughnav.cli", "maze", "show", "8", "0"],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 2
    assert "maze size 8 is invalid" in result.stderr
