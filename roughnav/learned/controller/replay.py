"""Replay buffers of the controller.

Discrete env (``IndexReplay``): every observation is one of a maze's cached panoramas, so a
transition is a handful of integers: maze, cell, action, next cell, goal cell. That is about
40 bytes a transition where SB3's Dict buffer holds two observations and two goals in pixels
(about 147 KB). Goal relabelling happens at sampling time.

Continuous env (``PixelReplay``): observations are rendered at arbitrary positions, so pixels
are stored, uint8, each frame once: a transition points at its frame and the next frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class IndexBatch:
    """A sampled batch of index transitions."""

    maze: np.ndarray
    cell: np.ndarray
    action: np.ndarray
    next_cell: np.ndarray
    goal_cell: np.ndarray
    reward: np.ndarray
    done: np.ndarray


class IndexReplay:
    """A ring buffer of (maze, cell, action, next cell, goal cell) integer transitions."""

    FIELDS = ("maze", "cell", "action", "next_cell", "goal_cell")

    def __init__(self, capacity: int) -> None:
        self.capacity = int(capacity)
        self._data = {f: np.zeros(self.capacity, dtype=np.int32) for f in self.FIELDS}
        self._size = 0
        self._next = 0

    def __len__(self) -> int:
        return self._size

    @property
    def bytes_per_transition(self) -> int:
        """Memory a transition takes."""
        return sum(a.itemsize for a in self._data.values())

    def add(self, maze: int, cell: int, action: int, next_cell: int, goal_cell: int) -> None:
        """Store one transition (cells are indices into the maze's free cells)."""
        i = self._next
        for name, value in zip(
            self.FIELDS, (maze, cell, action, next_cell, goal_cell), strict=True
        ):
            self._data[name][i] = value
        self._next = (i + 1) % self.capacity
        self._size = min(self._size + 1, self.capacity)

    def state_dict(self) -> dict[str, Any]:
        """The stored transitions and ring position (for resuming training)."""
        n = self._size
        return {"data": {f: a[:n].copy() for f, a in self._data.items()}, "next": self._next}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what ``state_dict`` returned."""
        for name, values in state["data"].items():
            values = np.asarray(values)
            self._data[name][: len(values)] = values
            self._size = len(values)
        self._next = int(state["next"])

    def sample(self, batch_size: int, rng: np.random.Generator) -> IndexBatch:
        """A uniform batch; reward -1, or 0 with done where the next cell is the goal."""
        idx = rng.integers(0, self._size, size=batch_size)
        d = {name: arr[idx] for name, arr in self._data.items()}
        done = d["next_cell"] == d["goal_cell"]
        return IndexBatch(**d, reward=np.where(done, 0.0, -1.0).astype(np.float32), done=done)


@dataclass(frozen=True)
class PixelBatch:
    """A sampled batch of pixel transitions: frame indices (``PixelReplay.frames`` gives the
    pixels), goals as maze and cell indices."""

    obs_frame: np.ndarray
    action: np.ndarray
    next_frame: np.ndarray
    maze: np.ndarray
    goal_cell: np.ndarray
    reward: np.ndarray
    done: np.ndarray
    reached_cell: np.ndarray
    """The tile whose centre the step arrived within reach of (-1: none), for hindsight."""


class PixelReplay:
    """Frames stored once, uint8; transitions index a frame and its successor."""

    INTS = ("action", "maze", "goal_cell", "done", "reached_cell")

    def __init__(self, capacity: int, frame_shape: tuple[int, ...]) -> None:
        self.capacity = int(capacity)
        # A transition adds one frame and an episode start one more, so 2 * capacity + 1 frame
        # slots guarantee that no stored transition loses its frames. np.zeros pages are only
        # resident once written, so memory follows the frames actually stored.
        self._frames = np.zeros((2 * self.capacity + 1, *frame_shape), dtype=np.uint8)
        self._frames_written = 0
        # The write number of each slot's frame (0: never written): a frame's identity where
        # its slot is reused, for caches keyed by frame.
        self._serials = np.zeros(len(self._frames), dtype=np.int64)
        self._obs = np.zeros(self.capacity, dtype=np.int64)
        self._next_obs = np.zeros(self.capacity, dtype=np.int64)
        # action, maze, goal, done, reached cell
        self._ints = np.zeros((self.capacity, len(self.INTS)), dtype=np.int32)
        self._frame = 0
        self._size = 0
        self._next = 0
        self._last_frame: int | None = None

    def __len__(self) -> int:
        return self._size

    @property
    def bytes_per_transition(self) -> float:
        """Memory per stored transition: frames written per transition, plus indices."""
        frames = min(self._frames_written, len(self._frames)) / max(self._size, 1)
        return float(frames * self._frames[0].nbytes + 8 * 2 + 4 * len(self.INTS))

    def _store(self, frame: np.ndarray) -> int:
        slot = self._frame
        self._frames[slot] = frame
        self._frame = (slot + 1) % len(self._frames)
        self._frames_written += 1
        self._serials[slot] = self._frames_written
        return slot

    def start_episode(self, obs: np.ndarray) -> None:
        """Store the first frame of an episode."""
        self._last_frame = self._store(obs)

    def add(
        self,
        action: int,
        next_obs: np.ndarray,
        maze: int,
        goal_cell: int,
        done: bool,
        reached_cell: int = -1,
    ) -> None:
        """Store a step from the last frame to next_obs (``reached_cell``: the tile whose
        centre the step arrived within reach of, -1 if none)."""
        if self._last_frame is None:
            raise RuntimeError("call start_episode before add")
        nxt = self._store(next_obs)
        i = self._next
        self._obs[i], self._next_obs[i] = self._last_frame, nxt
        self._ints[i] = (action, maze, goal_cell, int(done), reached_cell)
        self._last_frame = nxt
        self._next = (i + 1) % self.capacity
        self._size = min(self._size + 1, self.capacity)

    def state_dict(self) -> dict[str, Any]:
        """The frames written so far, the transitions and the ring positions (for resuming
        training; only written frame slots are kept)."""
        written = min(self._frames_written, len(self._frames))
        n = self._size
        return {
            "frames": self._frames[:written].copy(),
            "serials": self._serials[:written].copy(),
            "frames_written": self._frames_written,
            "obs": self._obs[:n].copy(),
            "next_obs": self._next_obs[:n].copy(),
            "ints": self._ints[:n].copy(),
            "frame": self._frame,
            "next": self._next,
            "last_frame": self._last_frame,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what ``state_dict`` returned."""
        frames = np.asarray(state["frames"])
        self._frames[: len(frames)] = frames
        self._frames_written = int(state["frames_written"])
        if "serials" in state:  # kept, so projections cached by serial stay valid
            self._serials[: len(frames)] = state["serials"]
        else:  # a state without them: numbered anew, distinct from every earlier serial
            self._serials[: len(frames)] = self._frames_written - np.arange(len(frames))[::-1]
        n = len(state["obs"])
        self._obs[:n], self._next_obs[:n] = state["obs"], state["next_obs"]
        ints = np.asarray(state["ints"])
        self._ints[:n, : ints.shape[1]] = ints
        self._ints[:n, ints.shape[1] :] = -1  # a state saved before a column existed
        self._size = n
        self._frame, self._next = int(state["frame"]), int(state["next"])
        last = state["last_frame"]
        self._last_frame = None if last is None else int(last)

    def frames(self, index: np.ndarray) -> np.ndarray:
        """The stored frames at these indices."""
        return self._frames[np.asarray(index)]

    def frame_serials(self, index: np.ndarray) -> np.ndarray:
        """The write number of the frames at these indices: two reads of a slot hold the same
        frame exactly when their serials agree."""
        return self._serials[np.asarray(index)]

    def sample(self, batch_size: int, rng: np.random.Generator) -> PixelBatch:
        """A uniform batch of stored transitions."""
        idx = rng.integers(0, self._size, size=batch_size)
        ints = self._ints[idx]
        done = ints[:, 3].astype(bool)
        return PixelBatch(
            obs_frame=self._obs[idx],
            action=ints[:, 0],
            next_frame=self._next_obs[idx],
            maze=ints[:, 1],
            goal_cell=ints[:, 2],
            reward=np.where(done, 0.0, -1.0).astype(np.float32),
            done=done,
            reached_cell=ints[:, 4],
        )
