"""Large CPU tensors on transparent huge pages: set before torch allocates, recorded, checked,
and no number changes."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from roughnav.learned.huge_pages import TORCH_VARIABLE, kernel_mode

# Write and free a 256 MB tensor; the page faults that cost, and what the process recorded.
FAULTS = """
import json, resource
import roughnav
import torch
from roughnav.learned.huge_pages import huge_pages_state
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
x = torch.ones(64 * 2**20)
faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before
print(json.dumps({"state": huge_pages_state(), "faults": faults}))
"""
PAGES = 256 * 2**20 // 4096
OFFERED = kernel_mode() in ("always", "madvise")


def _run(code: str, **env: str) -> subprocess.CompletedProcess:
    clean = {
        k: v for k, v in os.environ.items() if k not in (TORCH_VARIABLE, "ROUGHNAV_HUGE_PAGES")
    }
    return subprocess.run(
        [sys.executable, "-c", code], env={**clean, **env}, capture_output=True, text=True
    )


@pytest.mark.skipif(not OFFERED, reason="the kernel offers no transparent huge pages")
def test_on_by_default_a_large_tensor_takes_a_few_faults_where_off_takes_one_a_page():
    on = json.loads(_run(FAULTS).stdout)
    off = json.loads(_run(FAULTS, ROUGHNAV_HUGE_PAGES="off").stdout)
    assert on["state"] == f"on ({kernel_mode()})", on
    assert off["state"] == "off (ROUGHNAV_HUGE_PAGES=off)", off
    assert on["faults"] < PAGES // 20 and off["faults"] > PAGES // 2, (on, off)


@pytest.mark.skipif(not OFFERED, reason="the kernel offers no transparent huge pages")
def test_the_record_says_when_torch_allocated_before_roughnav_could_ask():
    late = "import torch; torch.zeros(10**6)\n" + FAULTS
    assert json.loads(_run(late).stdout)["state"] == (
        "off (torch allocated memory before roughnav was imported)"
    )
    mine = json.loads(_run(FAULTS, **{TORCH_VARIABLE: "0"}).stdout)  # the user's own choice
    assert mine["state"] == f"off ({TORCH_VARIABLE}='0')"


def test_the_kernel_mode_is_the_bracketed_word_or_none(tmp_path):
    path = tmp_path / "enabled"
    path.write_text("always [madvise] never\n")
    assert kernel_mode(path) == "madvise"
    path.write_text("[never]\n")
    assert kernel_mode(path) == "never"
    assert kernel_mode(tmp_path / "absent") == "none"


def test_a_bad_setting_is_one_line_naming_it_and_the_choices():
    out = subprocess.run(
        [sys.executable, "-m", "roughnav", "maze", "stats", "paper:5:0"],
        env={**os.environ, "ROUGHNAV_HUGE_PAGES": "always"},
        capture_output=True,
        text=True,
    )
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "ROUGHNAV_HUGE_PAGES='always'" in lines[0]
    assert "auto, off" in lines[0]


def test_a_units_runtime_records_the_huge_page_state():
    from roughnav.learned.precision import runtime_info

    state = runtime_info("float32")["huge_pages"]
    assert state.startswith("on (") or state.startswith("off (")


def test_the_bench_runs_the_same_updates_both_ways_and_their_bits_agree():
    from roughnav.bench.huge_pages import compare_huge_pages

    result = compare_huge_pages(5, "quick", "float32", rounds=1, updates=2, warmup=1, threads=1)
    assert result["bits_equal"] is True
    assert result["without"] == "off (ROUGHNAV_HUGE_PAGES=off)"
    assert result["updates_per_s"] > 0 and result["updates_per_s_without"] > 0
    assert result["speedup"] == pytest.approx(
        result["updates_per_s"] / result["updates_per_s_without"]
    )
