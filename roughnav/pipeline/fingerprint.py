"""What computed a unit's result, as digests: code, input files, libraries, provenance.

A unit's key hashes its resolved config, the digests of its input files, the code of the
roughnav subpackages its stage declares in the pipeline file (``code:``; as syntax trees, so
comments, docstrings and formatting do not count), the versions of the libraries that change
numbers, and the precision chosen on this CPU: DVC's declared dependencies, for Python
packages. Editing ``roughnav/report`` then recomputes only reports,
editing ``roughnav/learned`` recomputes training and everything after it.
"""

from __future__ import annotations

import ast
import hashlib
import os
import platform
import shlex
import subprocess
import sys
from functools import cache
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
"""The roughnav package folder."""
#: Libraries whose versions change numbers.
NUMERIC_LIBRARIES = (
    "torch",
    "stable-baselines3",
    "gymnasium",
    "pybullet",
    "labmaze",
    "numpy",
    "scipy",
)


def subpackages() -> list[str]:
    """roughnav's subpackages (what a stage's ``code:`` may name)."""
    return sorted(p.name for p in ROOT.iterdir() if (p / "__init__.py").is_file())


def source_text(path: Path) -> bytes:
    """What of a Python file decides what it computes: its syntax tree without docstrings
    (comments, formatting and docstrings then leave a unit's key alone); the raw bytes where
    the file does not parse."""
    raw = path.read_bytes()
    try:
        tree = ast.parse(raw)
    except (SyntaxError, ValueError):
        return raw
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if (
            isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef))
            and body
            and isinstance(body[0], ast.Expr)
            and isinstance(body[0].value, ast.Constant)
            and isinstance(body[0].value.value, str)
        ):
            node.body = body[1:] or [ast.Pass()]
    return ast.dump(tree, include_attributes=False).encode()


def _digest_files(paths: list[Path], base: Path) -> str:
    h = hashlib.sha256()
    for path in sorted(paths):
        h.update(str(path.relative_to(base)).encode())
        h.update(b"\0")
        h.update(source_text(path))
        h.update(b"\0")
    return h.hexdigest()


@cache
def package_digest(package: str, root: Path = ROOT) -> str:
    """sha256 of the code of one subpackage (``source_text`` of every .py file below it)."""
    folder = root / package
    return _digest_files(list(folder.rglob("*.py")), root)


@cache
def module_digest(ref: str) -> str:
    """sha256 of the code (``source_text``) of the module of a 'module:function' reference."""
    import importlib.util

    spec = importlib.util.find_spec(ref.partition(":")[0])
    if spec is None or not spec.origin or not os.path.isfile(spec.origin):
        return "unknown"
    path = Path(spec.origin)
    return hashlib.sha256(source_text(path)).hexdigest()


def code_fingerprint(packages: tuple[str, ...], run: str) -> dict[str, str]:
    """Digests of the declared subpackages and of the stage function's module."""
    out = {f"roughnav/{p}": package_digest(p) for p in packages}
    out[run.partition(":")[0]] = module_digest(run)
    return out


def file_digest(path: str | os.PathLike[str]) -> str:
    """sha256 of a file's bytes, read in blocks ('missing' if it cannot be read)."""
    digest = hashlib.sha256()
    try:
        with open(path, "rb") as handle:
            for block in iter(lambda: handle.read(2**20), b""):
                digest.update(block)
    except OSError:
        return "missing"
    return digest.hexdigest()


@cache
def library_versions() -> dict[str, str]:
    """Installed versions of the libraries that change numbers."""
    out = {}
    for name in NUMERIC_LIBRARIES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "absent"
    return out


def _git(*args: str) -> str | None:
    # --no-optional-locks: `git status` would otherwise take the index lock to refresh it,
    # and a git killed by the timeout below would leave that lock behind for the user's git.
    command = ["git", "--no-optional-locks", *args]
    try:
        done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout if done.returncode == 0 else None


def git_state() -> dict[str, Any]:
    """The source tree's commit and whether tracked files differ from it."""
    commit = (_git("rev-parse", "HEAD") or "").strip() or "unknown"
    status = _git("status", "--porcelain", "--untracked-files=no")
    return {"git_commit": commit, "git_dirty": None if status is None else bool(status.strip())}


def invocation_provenance() -> dict[str, Any]:
    """What the parent process knows of a study invocation: commit, command, libraries."""
    return {
        **git_state(),
        "command": shlex.join([Path(sys.argv[0]).name, *sys.argv[1:]]),
        "python": platform.python_version(),
        "libraries": library_versions(),
    }
