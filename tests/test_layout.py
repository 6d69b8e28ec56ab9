"""The package layout follows the data flow: a subpackage imports only from upstream ones."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "roughnav"
#: Data-flow order; shared helpers (errors, storage, progress, plugins, the env kind) may be
#: imported anywhere.
ORDER = [
    "maze",
    "roughmap",
    "sim",
    "envs",
    "learned",
    "baselines",
    "planning",
    "evaluation",
    "tracking",
    "report",  # reads tracked runs; the pipeline's report stage calls it
    "pipeline",
    "bench",
    "cli",
]
SHARED = {
    "errors",
    "storage",
    "claims",
    "progress",
    "plugins",
    "env_kind",
    "configdict",
    "__init__",
    "__main__",
}


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module]
        elif isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        else:
            continue
        for name in names:
            parts = name.split(".")
            if parts[0] == "roughnav" and len(parts) > 1:
                found.add(parts[1])
    return found


@pytest.mark.parametrize("package", [p for p in ORDER if (ROOT / p).exists()])
def test_subpackages_import_only_upstream(package):
    allowed = set(ORDER[: ORDER.index(package) + 1]) | SHARED
    for path in (ROOT / package).rglob("*.py"):
        bad = _imports(path) - allowed
        assert not bad, f"{path.relative_to(ROOT)} imports downstream {sorted(bad)}"


def test_every_subpackage_is_placed_in_the_order():
    packages = {p.name for p in ROOT.iterdir() if p.is_dir() and not p.name.startswith("__")}
    assert packages <= set(ORDER)


def test_the_repository_speaks_of_the_software_not_of_its_history(tmp_path):
    import history_lint

    assert history_lint.findings() == [], "\n".join(history_lint.findings())
    bad = tmp_path / "notes.md"
    bad.write_text(
        "fine line\n"
        + "measured in sess"
        + "ion 12\n"
        + "see NO"
        + "TES 3\n"
        + "the workspace /wo"
        + "rk/ws23 held it\n"
        + "tmp_path / 'work' and https://example.org/home/x are not machine paths\n"
    )
    found = history_lint.findings([bad])
    assert [line.split(": ")[1] for line in found] == [
        "a development-history reference",
        "a citation of notes outside the repository",
        "an absolute machine path",
    ]
    assert found[0].startswith(f"{bad}:2: ")
