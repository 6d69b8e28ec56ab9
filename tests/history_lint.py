"""The lint guard: the repository speaks of the software, not of how it was made.

Fails (exit 1, one line a finding) on a development-history reference (a session or issue
number, a citation of field notes kept outside the repository) or an absolute path of one
machine in the code, docs, studies, stage graphs and tests. ``make lint`` runs it; so does
the test suite.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: What is scanned: every tracked text file under these, and these top-level files.
FOLDERS = ("roughnav", "tests", "docs", "studies", "pipelines")
FILES = ("README.md", "CHANGELOG.md", "Makefile", "mkdocs.yml", "pyproject.toml", "setup.py")
SUFFIXES = {".py", ".md", ".yaml", ".yml", ".toml", ".j2", ".txt", ".cfg", ""}
# Spelled in pieces so that this file does not match itself.
PATTERNS = {
    "a development-history reference": re.compile(
        r"\b(?:" + "sess" + r"ions?|" + "iss" + r"ues?)\s+#?\d+", re.IGNORECASE
    ),
    "a citation of notes outside the repository": re.compile(r"\b" + "NO" + r"TES\s+\d+"),
    "an absolute machine path": re.compile(
        r"(?<![\w.~:/-])/(?:" + "wo" + r"rk|home|Users|mnt|scratch)/[\w.-]+"
    ),
}


def tracked_files() -> list[Path]:
    """The tracked (and new, not ignored) text files the guard reads."""
    listed = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard", *FOLDERS, *FILES],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    return [ROOT / p for p in listed if Path(p).suffix in SUFFIXES and (ROOT / p).is_file()]


def findings(paths: list[Path] | None = None) -> list[str]:
    """One line per offending line: path:line: what it is: the text."""
    found = []
    for path in tracked_files() if paths is None else paths:
        try:
            text = path.read_text()
        except UnicodeDecodeError:
            continue
        for number, line in enumerate(text.splitlines(), 1):
            for what, pattern in PATTERNS.items():
                match = pattern.search(line)
                if match:
                    where = path.relative_to(ROOT) if path.is_relative_to(ROOT) else path
                    found.append(f"{where}:{number}: {what}: {match.group(0)!r}")
    return found


def main() -> int:
    """Print each finding; exit 1 if there is any."""
    found = findings()
    for line in found:
        print(line)
    if found:
        print(f"history lint: {len(found)} finding(s): describe the software, not its history")
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
