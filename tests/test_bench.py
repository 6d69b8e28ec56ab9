"""`roughnav bench`: `bits` gives one seed the same bits in every process (other kernels, other
bits); `train` trains our side as the config does."""

import json
import os
import subprocess
import sys

import pytest
import torch

from roughnav.bench.bits import bench_bits, state_digest

CODE = (
    "import json; from roughnav.bench.bits import bench_bits; "
    "print(json.dumps(bench_bits(('her',))))"
)


def _in_another_process(**env: str) -> dict:
    done = subprocess.run(
        [sys.executable, "-c", CODE],
        capture_output=True,
        text=True,
        env={**os.environ, **env},
        check=True,
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_the_digest_names_every_tensor_and_its_bits():
    a = torch.nn.Linear(3, 2)
    b = torch.nn.Linear(3, 2)
    b.load_state_dict(a.state_dict())
    assert state_digest(a) == state_digest(b)
    with torch.no_grad():
        b.bias[0] = torch.nextafter(b.bias[0], torch.tensor(1.0))  # one bit of one number
    assert state_digest(a) != state_digest(b)


@pytest.mark.slow
def test_a_seeded_training_gives_the_same_bits_in_another_process_and_other_bits_on_other_kernels():
    here = bench_bits(("her",))
    assert set(here) >= {"her_sha", "cpu_capability", "ATEN_CPU_CAPABILITY"}
    assert _in_another_process()["her_sha"] == here["her_sha"]
    if here["cpu_capability"] == "DEFAULT":
        pytest.skip("torch runs its unvectorised kernels here already")
    other = _in_another_process(ATEN_CPU_CAPABILITY="default")
    assert other["cpu_capability"] == "DEFAULT"
    assert other["her_sha"] != here["her_sha"]  # only the kernels changed


def test_the_training_bench_trains_our_side_as_the_config_does():
    from roughnav.bench.train import RELABEL, ours_stepper

    steps, info = ours_stepper(7, "quick", "float32")
    # Relabelled goals in the configured proportion, from the generated pool.
    assert info["relabelled_fraction_of_goals"] == pytest.approx(RELABEL, abs=0.03)
    assert info["replay_bytes_per_transition"] == 20
    assert info["encoder_work_ratio"] > 1
    steps(2)  # the real update runs
