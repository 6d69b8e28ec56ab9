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


def test_the_continuous_bench_update_trains_on_replay_frames():
    from roughnav.bench.bits import state_digest
    from roughnav.bench.train import ours_stepper

    steps, info = ours_stepper(5, "continuous", "float32")
    # Pixels in replay: about a frame (8 views of 32x32x3 bytes) a transition, not a cell key.
    assert info["replay_bytes_per_transition"] > 8 * 32 * 32 * 3 / 2
    before = state_digest(steps.module)
    steps(1)
    assert state_digest(steps.module) != before


def test_the_compile_bench_compares_rates_and_bits_of_two_runs_of_the_same_steps():
    from roughnav.bench.compile import _compare, compare_part
    from roughnav.bench.train import Stepper

    def make(compiled: bool, drift: float = 0.0) -> Stepper:
        torch.manual_seed(0)
        layer = torch.nn.Linear(4, 2)
        optimiser = torch.optim.SGD(layer.parameters(), lr=0.1)
        data = torch.randn(16, 4, generator=torch.Generator().manual_seed(1))

        def run(n: int) -> None:
            for _ in range(n):
                optimiser.zero_grad()
                (layer(data) ** 2).mean().backward()
                if compiled and drift:  # a compiled kernel that rounds differently
                    layer.weight.grad.add_(drift)
                optimiser.step()

        return Stepper(run, layer)

    same = _compare(make, rounds=2, steps=3, warmup=2)
    assert same["compiled_repeats_bits"] and same["compiled_equals_eager_bits"]
    assert same["eager_per_s"] > 0 and same["compiled_per_s"] > 0 and same["compile_speedup"] > 0
    assert same["first_compiled_call_s"] >= 0
    other = _compare(lambda compiled: make(compiled, drift=1e-6), rounds=2, steps=3, warmup=2)
    assert other["compiled_repeats_bits"] and not other["compiled_equals_eager_bits"]

    def failing(compiled: bool) -> Stepper:  # compiled numbers the loss rejects
        stepper = make(False)
        if compiled:
            stepper.run = lambda n: torch.nn.functional.binary_cross_entropy(
                torch.tensor([1.5]), torch.tensor([1.0])
            )
        return stepper

    assert compare_part(failing, rounds=2, steps=3, warmup=2) == {
        "compile_error": "RuntimeError: all elements of input should be between 0 and 1"
    }


def test_the_compile_bench_compiles_the_encoders_and_trains_the_cvae():
    from roughnav.bench.bits import state_digest
    from roughnav.bench.compile import cvae_stepper
    from roughnav.bench.train import ours_stepper
    from roughnav.learned.cvae import collect_views

    steps, _ = ours_stepper(5, "quick", "float32", compiled=True)
    assert isinstance(steps.module.encoder, torch._dynamo.eval_frame.OptimizedModule)
    cvae = cvae_stepper("cpu", False, collect_views(((5, 0),), 64, seed=0))
    before = state_digest(cvae.module)
    cvae(2)
    assert state_digest(cvae.module) != before  # the step trains
