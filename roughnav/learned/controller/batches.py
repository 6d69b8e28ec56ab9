"""The speed machinery of a controller update, behind one small interface.

A batch names its panoramas by key instead of carrying pixels: (maze, cell, slot), where slot
-1 (``TRUE_VIEW``) is the cell's rendered panorama, k >= 0 is entry k of the cell's pool of
generated panoramas (relabelled goals, Appendix D), and -2 (``FRAME``) is frame ``cell`` of a
pixel replay (the continuous env). Each key packs into one int64 code.

``batch_loss`` encodes every distinct panorama of a batch once and projects it once through the
half of each head's first layer it is used for (``PairLinear``). ``TargetProjector`` gives the
target network's Q-values; with hard target updates it caches the projections of every cell
and pooled goal once per target copy. ``Learner`` holds the networks and the optimiser and
runs one update. Both envs go through the same loss.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from roughnav.learned.controller.config import ControllerConfig
from roughnav.learned.controller.dqn import double_dqn_targets, hard_update, soft_update, td_loss
from roughnav.learned.controller.network import GoalQNetwork
from roughnav.learned.controller.replay import IndexBatch, PixelBatch

TRUE_VIEW = -1
FRAME = -2
_SLOT_OFFSET = 2  # slots from -2 up pack as non-negative integers
_CELL_BITS, _SLOT_BITS = 24, 20


def key_codes(maze: np.ndarray, cell: np.ndarray, slot: np.ndarray | int) -> np.ndarray:
    """One int64 per (maze, cell, slot) key, in the order of the rows."""
    maze = np.asarray(maze, dtype=np.int64)
    slot = np.broadcast_to(np.asarray(slot, dtype=np.int64), maze.shape)
    cell = np.asarray(cell, dtype=np.int64)
    return (maze << (_CELL_BITS + _SLOT_BITS)) | (cell << _SLOT_BITS) | (slot + _SLOT_OFFSET)


def decode_codes(codes: np.ndarray) -> np.ndarray:
    """(N, 3) (maze, cell, slot) rows of codes."""
    codes = np.asarray(codes, dtype=np.int64)
    return np.stack(
        [
            codes >> (_CELL_BITS + _SLOT_BITS),
            (codes >> _SLOT_BITS) & ((1 << _CELL_BITS) - 1),
            (codes & ((1 << _SLOT_BITS) - 1)) - _SLOT_OFFSET,
        ],
        1,
    )


def relabel_slots(
    batch_size: int, proportion: float, pool_size: int, rng: np.random.Generator
) -> np.ndarray:
    """Per row: -1 keeps the true goal; k >= 0 uses generated pool entry k (proportion p)."""
    relabel = rng.random(batch_size) < proportion
    return np.where(relabel, rng.integers(0, pool_size, batch_size), TRUE_VIEW)


@dataclass(frozen=True)
class KeyBatch:
    """A sampled batch as key codes: observations, next observations, goals; and the rest."""

    obs: np.ndarray
    next_obs: np.ndarray
    goal: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    done: np.ndarray

    @classmethod
    def from_index(cls, batch: IndexBatch, slots: np.ndarray) -> KeyBatch:
        """Keys of a discrete-env batch, goals relabelled per row by ``slots``."""
        return cls(
            obs=key_codes(batch.maze, batch.cell, TRUE_VIEW),
            next_obs=key_codes(batch.maze, batch.next_cell, TRUE_VIEW),
            goal=key_codes(batch.maze, batch.goal_cell, slots),
            action=batch.action,
            reward=batch.reward,
            done=batch.done,
        )

    @classmethod
    def from_pixels(cls, batch: PixelBatch, slots: np.ndarray) -> KeyBatch:
        """Keys of a continuous-env batch: observations are replay frames."""
        return cls(
            obs=key_codes(batch.maze, batch.obs_frame, FRAME),
            next_obs=key_codes(batch.maze, batch.next_frame, FRAME),
            goal=key_codes(batch.maze, batch.goal_cell, slots),
            action=batch.action,
            reward=batch.reward,
            done=batch.done,
        )

    def distinct(self, with_next: bool = False) -> int:
        """Distinct panoramas encoded with gradients (observations, goals, next if asked)."""
        parts = [self.obs, self.goal] + ([self.next_obs] if with_next else [])
        return len(np.unique(np.concatenate(parts)))


class PanoramaSource:
    """Panoramas by key code: rendered cells, pooled generated goals and replay frames."""

    def __init__(
        self,
        panoramas: Sequence[np.ndarray],
        pools: list[np.ndarray | None],
        frames: Callable[[np.ndarray], np.ndarray] | None = None,
        device: torch.device | str = "cpu",
        resident: bool | None = None,
        frame_serials: Callable[[np.ndarray], np.ndarray] | None = None,
    ) -> None:
        self.panoramas = panoramas
        self.pools = pools
        self.frames = frames
        self.frame_serials = frame_serials
        """Each replay frame's write number (``PixelReplay.frame_serials``), where given: the
        target caches the projections of the frames it has seen under its current copy."""
        self.device = torch.device(device)
        self.resident = self.device.type != "cpu" if resident is None else resident
        """Whether the panoramas and pools live on ``device`` and batches gather there (the
        default off the CPU: only key indices cross the bus per batch, never pixels)."""
        self._copies: dict[tuple[str, int], tuple[np.ndarray, torch.Tensor]] = {}

    def _on_device(self, kind: str, maze: int, array: np.ndarray) -> torch.Tensor:
        """The device copy of a maze's panoramas or pool, uploaded once per array (a
        refreshed pool is a new array and is uploaded again)."""
        held = self._copies.get((kind, maze))
        if held is None or held[0] is not array:
            held = (array, torch.from_numpy(np.ascontiguousarray(array)).to(self.device))
            self._copies[(kind, maze)] = held
        return held[1]

    def images(self, codes: np.ndarray) -> np.ndarray | torch.Tensor:
        """The panoramas of key codes, stacked in their order (a device tensor when
        ``resident``)."""
        if self.resident:
            return self._resident_images(codes)
        keys = decode_codes(codes)
        out = np.empty((len(keys), *self.panoramas[0].shape[1:]), dtype=np.uint8)
        frame = keys[:, 2] == FRAME
        if frame.any():
            if self.frames is None:
                raise ValueError("frame keys need a source with replay frames")
            out[frame] = self.frames(keys[frame, 1])
        for m in np.unique(keys[~frame, 0]):
            rows = (keys[:, 0] == m) & ~frame
            cells, slots = keys[rows, 1], keys[rows, 2]
            true = slots == TRUE_VIEW
            block = np.empty((len(cells), *out.shape[1:]), dtype=np.uint8)
            block[true] = self.panoramas[m][cells[true]]
            if (~true).any():
                pool = self.pools[m]
                if pool is None:
                    raise ValueError(f"maze {m} has no pool of generated goals")
                block[~true] = pool[cells[~true], slots[~true]]
            out[rows] = block
        return out

    def _resident_images(self, codes: np.ndarray) -> torch.Tensor:
        keys = decode_codes(codes)
        shape = self.panoramas[0].shape[1:]
        out = torch.empty((len(keys), *shape), dtype=torch.uint8, device=self.device)
        frame = keys[:, 2] == FRAME
        if frame.any():
            if self.frames is None:
                raise ValueError("frame keys need a source with replay frames")
            pixels = torch.from_numpy(np.ascontiguousarray(self.frames(keys[frame, 1])))
            out[_on(np.flatnonzero(frame), self.device)] = pixels.to(self.device)
        for m in np.unique(keys[~frame, 0]):
            rows = (keys[:, 0] == m) & ~frame
            true = rows & (keys[:, 2] == TRUE_VIEW)
            pooled = rows & (keys[:, 2] != TRUE_VIEW)
            if true.any():
                cells = self._on_device("cells", int(m), self.panoramas[m])
                out[_on(np.flatnonzero(true), self.device)] = cells[_on(keys[true, 1], self.device)]
            if pooled.any():
                pool = self.pools[m]
                if pool is None:
                    raise ValueError(f"maze {m} has no pool of generated goals")
                held = self._on_device("pool", int(m), pool)
                picked = held[_on(keys[pooled, 1], self.device), _on(keys[pooled, 2], self.device)]
                out[_on(np.flatnonzero(pooled), self.device)] = picked
        return out

    def cacheable_codes(self) -> np.ndarray:
        """Every cell's and every pooled goal's code (what a hard-updated target caches)."""
        codes = [
            key_codes(np.full(len(p), m), np.arange(len(p)), TRUE_VIEW)
            for m, p in enumerate(self.panoramas)
        ]
        for m, pool in enumerate(self.pools):
            if pool is not None:
                cells, slots = np.meshgrid(
                    np.arange(pool.shape[0]), np.arange(pool.shape[1]), indexing="ij"
                )
                codes.append(key_codes(np.full(cells.size, m), cells.ravel(), slots.ravel()))
        return np.unique(np.concatenate(codes))


def distinct_rows(
    codes: np.ndarray, device: torch.device | None = None
) -> tuple[np.ndarray, torch.Tensor]:
    """The sorted distinct codes and each code's row among them (an index on ``device``)."""
    distinct, inverse = np.unique(codes, return_inverse=True)
    return distinct, torch.as_tensor(inverse.reshape(-1), device=device)


def _rows_in(codes: np.ndarray, table: np.ndarray, device: torch.device | None) -> torch.Tensor:
    """Row of each code in the sorted ``table``; every code must be present."""
    return torch.as_tensor(np.searchsorted(table, codes), device=device)


def _on(array: np.ndarray, device: torch.device) -> torch.Tensor:
    """A small host array (a mask, an index, a batch's rewards) as a tensor on ``device``."""
    return torch.as_tensor(array, device=device)


def _encode(network: GoalQNetwork, source: PanoramaSource, codes: np.ndarray) -> torch.Tensor:
    images = source.images(codes)
    return torch.cat([network.encode(images[i : i + 512]) for i in range(0, len(images), 512)])


class TargetProjector:
    """The target network's Q-values for batch keys.

    ``cache=True`` (hard target updates) keeps the projections of every cell and pooled goal
    for the current target copy, and of each replay frame once a batch has encoded it (where
    the source gives frame serials: a reused frame slot holds a new frame, with a new serial).
    A continuous-env batch's next observations are frames: a target copy lives hundreds of
    updates, over which most frames of the replay are drawn more than once. With soft
    updates the target changes every update, so every batch is encoded.
    """

    def __init__(self, target: GoalQNetwork, source: PanoramaSource, cache: bool) -> None:
        self.target, self.source, self.cache = target, source, cache
        self._codes: np.ndarray | None = None
        self._obs: torch.Tensor | None = None
        self._goal: torch.Tensor | None = None
        self._frames: dict[int, tuple[int, torch.Tensor]] = {}
        """Frame code -> (serial, observation projection) under the current target copy."""

    def invalidate(self) -> None:
        """Forget the cached projections (the target or the goal pool changed)."""
        self._codes = None
        self._frames = {}

    def state_dict(self) -> dict[str, Any]:
        """The replay frames' cached projections (for resuming training). A frame's projection
        depends, in its last bits, on the batch it was encoded in, so a resumed run keeps the
        ones it had rather than encoding them again in other company; the cells' and goals'
        projections are rebuilt whole, as the uninterrupted run built them."""
        codes = list(self._frames)
        rows = [self._frames[c][1] for c in codes]
        return {
            "codes": np.asarray(codes, dtype=np.int64),
            "serials": np.asarray([self._frames[c][0] for c in codes], dtype=np.int64),
            "rows": torch.stack(rows).cpu() if rows else None,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what ``state_dict`` returned."""
        rows = state["rows"]
        rows = None if rows is None else rows.to(self.target.device)
        self._frames = {
            int(c): (int(s), rows[i])
            for i, (c, s) in enumerate(zip(state["codes"], state["serials"], strict=True))
        }

    def _frame_hits(self, codes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Which codes are replay frames with a cached projection, and every frame code's
        serial (0 for codes that are not frames)."""
        serials = np.zeros(len(codes), dtype=np.int64)
        if not self.cache or self.source.frame_serials is None:
            return np.zeros(len(codes), bool), serials
        keys = decode_codes(codes)
        frame = keys[:, 2] == FRAME
        if frame.any():
            serials[frame] = self.source.frame_serials(keys[frame, 1])
        held = self._frames
        pairs = zip(codes.tolist(), serials.tolist(), strict=True)
        hit = np.array([c in held and held[c][0] == s for c, s in pairs], dtype=bool)
        return hit & frame, serials

    @property
    def cached(self) -> bool:
        """Whether projections are cached."""
        return self._codes is not None

    @torch.no_grad()
    def rebuild(self) -> None:
        """Cache the projections of every cacheable code."""
        codes = self.source.cacheable_codes()
        feats = _encode(self.target, self.source, codes)
        self._obs, self._goal = self.target.project_obs(feats), self.target.project_goal(feats)
        self._codes = codes

    def _split(self, codes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self._codes is None:
            return np.zeros(len(codes), bool), np.zeros(len(codes), np.int64)
        pos = np.minimum(np.searchsorted(self._codes, codes), len(self._codes) - 1)
        return self._codes[pos] == codes, pos

    @torch.no_grad()
    def __call__(self, next_codes: np.ndarray, goal_codes: np.ndarray) -> torch.Tensor:
        """Target Q-values Q_target(s', ., g) for the batch."""
        if self.cache and self._codes is None:
            self.rebuild()
        dev = self.target.device
        nexts, i_next = distinct_rows(next_codes, dev)
        goals, i_goal = distinct_rows(goal_codes, dev)
        next_hit, next_pos = self._split(nexts)
        goal_hit, goal_pos = self._split(goals)
        frame_hit, serials = self._frame_hits(nexts)
        missing = np.union1d(nexts[~next_hit & ~frame_hit], goals[~goal_hit])
        feats = _encode(self.target, self.source, missing) if len(missing) else None
        p_next = torch.empty(len(nexts), self.target.hidden, device=dev)
        p_goal = torch.empty(len(goals), self.target.hidden, device=dev)
        if next_hit.any():
            p_next[_on(next_hit, dev)] = self._obs[_on(next_pos[next_hit], dev)]  # type: ignore[index]
        if frame_hit.any():
            cached = [self._frames[c][1] for c in nexts[frame_hit].tolist()]
            p_next[_on(frame_hit, dev)] = torch.stack(cached)
        if goal_hit.any():
            p_goal[_on(goal_hit, dev)] = self._goal[_on(goal_pos[goal_hit], dev)]  # type: ignore[index]
        if feats is not None:
            new = ~next_hit & ~frame_hit
            if new.any():
                rows = _rows_in(nexts[new], missing, dev)
                projected = self.target.project_obs(feats[rows])
                p_next[_on(new, dev)] = projected
                for code, serial, row in zip(
                    nexts[new].tolist(), serials[new].tolist(), projected, strict=True
                ):
                    if serial:  # a replay frame, kept for this target copy
                        self._frames[code] = (serial, row)
            if (~goal_hit).any():
                rows = _rows_in(goals[~goal_hit], missing, dev)
                p_goal[_on(~goal_hit, dev)] = self.target.project_goal(feats[rows])
        return self.target.q_from_projections(p_next[i_next], p_goal[i_goal])


def batch_loss(
    network: GoalQNetwork,
    target_q: Callable[[np.ndarray, np.ndarray], torch.Tensor],
    source: PanoramaSource,
    batch: KeyBatch,
    config: ControllerConfig,
    deduplicate: bool = True,
) -> tuple[torch.Tensor, float | None]:
    """Double-DQN TD loss (+ the reach head's NLL for pred) of a key batch.

    With ``deduplicate`` every distinct panorama of the batch is encoded and projected once;
    without it every row is encoded as it comes and the heads run on concatenated features
    (the plain implementation, kept to test the equivalence).
    """
    b = len(batch.obs)
    dev = network.device
    next_target = target_q(batch.next_obs, batch.goal)
    if deduplicate:
        # Gradients flow through observations and goals (and next observations for the reach
        # head); other next observations only feed the double-DQN argmax, so they are encoded
        # without a graph.
        parts = [batch.obs, batch.goal] + ([batch.next_obs] if config.pred else [])
        grad_codes = np.unique(np.concatenate(parts))
        extra = np.setdiff1d(batch.next_obs, grad_codes)
        feats = network.encode(source.images(grad_codes))
        if len(extra):
            with torch.no_grad():
                extra_feats = network.encode(source.images(extra))
            feats = torch.cat([feats, extra_feats])
        encoded = np.concatenate([grad_codes, extra])
        order = np.argsort(encoded, kind="stable")
        encoded, feats = encoded[order], feats[_on(order, dev)]
        # Observation halves for observations and next observations, goal halves for goals.
        obs_like, i_both = distinct_rows(np.concatenate([batch.obs, batch.next_obs]), dev)
        goals, i_goal = distinct_rows(batch.goal, dev)
        f_obs = feats[_rows_in(obs_like, encoded, dev)]
        f_goal = feats[_rows_in(goals, encoded, dev)]
        p_obs, p_goal = network.project_obs(f_obs), network.project_goal(f_goal)
        i_obs, i_next = i_both[:b], i_both[b:]
        q = network.q_from_projections(p_obs[i_obs], p_goal[i_goal])
        with torch.no_grad():
            next_online = network.q_from_projections(
                p_obs.detach()[i_next], p_goal.detach()[i_goal]
            )
        logp = None
        if config.pred:
            nexts, i_reach = distinct_rows(batch.next_obs, dev)
            r_obs = network.project_obs(feats[_rows_in(nexts, encoded, dev)], head="reach")
            r_goal = network.project_goal(f_goal, head="reach")
            logp = network.reach_from_projections(r_obs[i_reach], r_goal[i_goal])
    else:
        feats = network.encode(
            source.images(np.concatenate([batch.obs, batch.next_obs, batch.goal]))
        )
        f_obs, f_next, f_goal = feats[:b], feats[b : 2 * b], feats[2 * b :]
        q = network.q_values(f_obs, f_goal)
        with torch.no_grad():
            next_online = network.q_values(f_next, f_goal)
        logp = network.reach_logits(f_next, f_goal) if config.pred else None
    y = double_dqn_targets(
        _on(batch.reward, dev), _on(batch.done, dev), next_online, next_target, config.gamma
    )
    loss = td_loss(q, _on(batch.action, dev).long(), y, config.loss)
    accuracy = None
    if logp is not None:
        label = _on(batch.done, dev).long()
        loss = loss + config.reach_weight * F.nll_loss(logp, label)
        accuracy = float((logp.argmax(1) == label).float().mean())
    return loss, accuracy


class Learner:
    """The online and target networks, the optimiser and one double-DQN update."""

    def __init__(self, config: ControllerConfig, source: PanoramaSource, precision: str) -> None:
        torch.manual_seed(config.seed)
        self.config = config
        # Initialised on the CPU from the seed, then moved: the same first weights everywhere.
        self.network = GoalQNetwork(pred=config.pred, precision=precision).to(source.device)
        self.target = copy.deepcopy(self.network)
        for p in self.target.parameters():
            p.requires_grad_(False)
        self.optimiser = torch.optim.Adam(self.network.parameters(), lr=config.lr, fused=True)
        self.target_q = TargetProjector(self.target, source, cache=config.target_update == "hard")
        self.source = source
        self.updates = 0

    def update(self, batch: KeyBatch) -> tuple[float, float | None]:
        """One gradient step on a batch; its loss and (pred) reach accuracy."""
        loss, accuracy = batch_loss(self.network, self.target_q, self.source, batch, self.config)
        self.optimiser.zero_grad(set_to_none=True)
        loss.backward()
        self.optimiser.step()
        if self.config.target_update == "soft":
            soft_update(self.target, self.network, self.config.tau)
        self.updates += 1
        return float(loss.detach()), accuracy

    def copy_target(self) -> None:
        """Hard target update: copy the online network, forget cached projections."""
        hard_update(self.target, self.network)
        self.target_q.invalidate()

    def state_dict(self) -> dict[str, Any]:
        """Networks, optimiser, update count and cached frame projections (for resuming
        training)."""
        return {
            "network": self.network.state_dict(),
            "target": self.target.state_dict(),
            "optimiser": self.optimiser.state_dict(),
            "updates": self.updates,
            "target_frames": self.target_q.state_dict(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what ``state_dict`` returned; cached cell and goal projections are
        rebuilt (a state without frame projections rebuilds those too)."""
        self.network.load_state_dict(state["network"])
        self.target.load_state_dict(state["target"])
        self.optimiser.load_state_dict(state["optimiser"])
        self.updates = int(state["updates"])
        self.target_q.invalidate()
        if "target_frames" in state:
            self.target_q.load_state_dict(state["target_frames"])
