"""The smoke study's HTML report, opened in a real headless Chromium (Debian's ``chromium``).

``make test`` installs the browser when it is missing and sets ROUGHNAV_REQUIRE_BROWSER=1, so
there a missing browser fails this test instead of skipping it.
"""

import html
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from roughnav.cli import main

ROOT = Path(__file__).resolve().parents[1]

# Appended to a copy of the page: on load, it writes what a reader would see into the DOM,
# which ``--dump-dom`` prints once the page has loaded.
PROBE = """
<script>
window.addEventListener("load", () => {
  const tables = [...document.querySelectorAll("table")];
  const verdicts = tables.find(t => t.rows.length && t.rows[0].innerText.includes("verdict"));
  const out = document.createElement("pre");
  out.id = "probe";
  out.textContent = JSON.stringify({
    images: [...document.images].map(i => ({alt: i.alt, width: i.naturalWidth})),
    verdict_rows: verdicts ? [...verdicts.rows].slice(1).map(r => r.cells[1].innerText) : null,
    headings: [...document.querySelectorAll("h2")].map(h => h.innerText),
  });
  document.body.appendChild(out);
});
</script>
"""


def _browser() -> str:
    found = shutil.which("chromium") or shutil.which("chromium-browser")
    if found is None:
        if os.environ.get("ROUGHNAV_REQUIRE_BROWSER") == "1":
            pytest.fail("no chromium on PATH: `make test` installs Debian's chromium")
        pytest.skip("no chromium on PATH (`make test` installs Debian's chromium)")
    return found


def _chromium(browser: str, profile: Path, *args: str) -> subprocess.CompletedProcess:
    command = [
        browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
        f"--user-data-dir={profile}", "--allow-file-access-from-files", *args,
    ]  # fmt: skip
    return subprocess.run(command, capture_output=True, text=True, timeout=120, check=True)


@pytest.mark.slow
def test_the_smoke_reports_page_loads_every_image_and_shows_its_verdicts(tmp_path, monkeypatch):
    browser = _browser()
    monkeypatch.chdir(tmp_path)
    workspace = tmp_path / "ws"
    study = str(ROOT / "studies" / "smoke.yaml")
    assert main(["study", "run", study, "--workspace", str(workspace), "--quiet"]) == 0
    out = tmp_path / "report"
    assert main(["report", "smoke", "--workspace", str(workspace), "--out", str(out)]) == 0
    page = out / "index.html"
    probe = out / "probe.html"
    probe.write_text(page.read_text().replace("</body>", PROBE + "</body>"))

    dom = _chromium(
        browser, tmp_path / "profile", "--virtual-time-budget=10000", "--dump-dom", probe.as_uri()
    ).stdout
    found = re.search(r'<pre id="probe">(.*?)</pre>', dom, re.S)
    assert found, dom[-2000:]
    seen = json.loads(html.unescape(found.group(1)))
    assert len(seen["images"]) >= 2  # the success figure and the training curves
    assert all(image["width"] > 0 for image in seen["images"]), seen["images"]
    assert seen["verdict_rows"] and all(
        v in ("reproduced", "not reproduced", "not testable here") for v in seen["verdict_rows"]
    )
    assert {"Claims", "Success against distance", "Provenance"} <= set(seen["headings"])

    shot = tmp_path / "smoke-report.png"
    _chromium(
        browser,
        tmp_path / "profile",
        "--window-size=1300,2400",
        f"--screenshot={shot}",
        page.as_uri(),
    )
    assert shot.stat().st_size > 20_000  # a page with figures, not a blank one
