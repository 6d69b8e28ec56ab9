"""Resuming a controller's training mid-run: the whole loop's state, written atomically.

A multi-hour training unit (``improved`` profile: about 2 hours a controller on a float32
CPU) should not start over when its session ends, its laptop sleeps or its cluster job is
preempted. Every ``every_s`` seconds the loop writes everything its next step depends on:
the online and target networks, Adam's moments, the update count, numpy's and torch's
random states, the replay memory, each env's cell, goal and step count, the maze rotation
and the curve so far. A resumed run then takes exactly the steps an uninterrupted one would
have taken, to the bit (``tests/test_resume.py``). Cached target projections of cells and
pooled goals are rebuilt from the restored target network; those of replay frames are saved
(encoded again in another batch, a frame's projection can differ in its last bits on some
CPUs, e.g. AMD Zen 4), and generated goal pools are made again rather than
stored (a pool is up to hundreds of MB): round 0 as at the start, the current round from the
generator's random state before it. That state matters because ``CVAEGenerator.panoramas``
draws z from the generator's own stream, not from the per-round seed ``generate_pool``
offers it: a pool depends on every draw before it. A generator with such hidden state
offers ``get_rng_state``/``set_rng_state``; one without (the retrieval pool) must be a
function of its seed. In the continuous env the sphere's position and velocity are the env's
state (``ContinuousMazeEnv.state``), and the replay's frames are saved with it.
"""

from __future__ import annotations

from typing import Any

from roughnav.learned.resume import DEFAULT_EVERY_S, KIND, Resume

__all__ = ["DEFAULT_EVERY_S", "KIND", "Resume", "rng_state_of", "set_rng_state_of"]


def rng_state_of(generator: Any) -> Any:
    """A goal generator's hidden random state (``get_rng_state``), or None."""
    get = getattr(generator, "get_rng_state", None)
    return get() if callable(get) else None


def set_rng_state_of(generator: Any, state: Any) -> None:
    """Restore what ``rng_state_of`` returned (nothing to do for None)."""
    if state is not None:
        generator.set_rng_state(state)
