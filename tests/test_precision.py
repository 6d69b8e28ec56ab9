"""Precision chosen by the hardware: bf16 only where the CPU runs it natively."""

import subprocess
import sys
import warnings

import pytest
from helpers import tiny_controller

from roughnav.errors import RoughnavError
from roughnav.learned import precision as prec
from roughnav.learned.precision import CpuInfo, probe_cpu, resolve_precision

AMX = CpuInfo("Xeon (AMX)", "AVX512", frozenset({"avx2", "avx512f", "amx_bf16", "amx_tile"}))
AVX2 = CpuInfo("EPYC (AVX2)", "AVX2", frozenset({"avx2", "fma"}))


def test_auto_picks_bf16_only_with_native_support():
    assert resolve_precision("auto", AMX) == "bfloat16"
    assert resolve_precision("auto", AVX2) == "float32"
    # The flag alone is not enough when torch runs AVX2 kernels (ATEN_CPU_CAPABILITY=avx2) ...
    capped = CpuInfo("Xeon", "AVX2", AMX.flags)
    assert resolve_precision("auto", capped) == "float32"
    # ... nor when oneDNN is capped below the bf16 instructions.
    onednn = CpuInfo("Xeon", "AVX512", AMX.flags, onednn_max_isa="AVX2")
    assert resolve_precision("auto", onednn) == "float32"
    assert CpuInfo("Xeon", "AVX512", frozenset({"avx512_bf16"})).native_bf16
    assert not CpuInfo("Xeon", "AVX512", frozenset({"avx512f"})).native_bf16


def test_forced_precisions_are_kept_and_bf16_without_support_warns_once(monkeypatch):
    monkeypatch.setattr(prec, "_warned", set())
    assert resolve_precision("float32", AMX) == "float32"
    with pytest.warns(RuntimeWarning, match="without native bf16"):
        assert resolve_precision("bfloat16", AVX2) == "bfloat16"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert resolve_precision("bfloat16", AVX2) == "bfloat16"  # once per process
        assert resolve_precision("bfloat16", AMX) == "bfloat16"


def test_unknown_precision_is_a_one_line_error():
    with pytest.raises(RoughnavError, match="precision 'fp8': use one of auto, float32"):
        resolve_precision("fp8", AMX)


def test_the_probe_reads_this_machine():
    cpu = probe_cpu()
    assert cpu.capability and cpu.model
    info = cpu.to_dict()
    assert info["cpu_native_bf16"] in ("true", "false")


@pytest.mark.parametrize(("cpu", "expected"), [(AVX2, "float32"), (AMX, "bfloat16")])
def test_training_under_auto_runs_at_the_probed_precision(monkeypatch, cpu, expected):
    from roughnav.learned.controller import train_controller
    from roughnav.maze import generate_maze

    monkeypatch.setattr(prec, "probe_cpu", lambda: cpu)
    config = tiny_controller(
        total_steps=40,
        learning_starts=20,
        eval_every=40,
        eval_tasks=4,
        relabel_proportion=0.0,
        precision="auto",
    )
    assert config.precision == "auto"
    result = train_controller([generate_maze(5, 0)], config)
    assert result.precision == expected
    assert result.network.bf16 == (expected == "bfloat16")
    assert result.network.q_head[0].bf16 == (expected == "bfloat16")


def test_deterministic_kernels_are_set_and_restored_without_importing_the_compiler():
    # A fresh process: in this one another test may have imported torch._inductor already.
    code = (
        "import sys, torch\n"
        "from roughnav.learned.runtime import deterministic_torch\n"
        "with deterministic_torch(threads=1):\n"
        "    assert torch.are_deterministic_algorithms_enabled()\n"
        "    assert torch.get_num_threads() == 1\n"
        "    torch.index_add(torch.zeros(3), 0, torch.tensor([0, 0]), torch.ones(2))\n"
        "assert not torch.are_deterministic_algorithms_enabled()\n"
        "print('torch._inductor' in sys.modules)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "False"
