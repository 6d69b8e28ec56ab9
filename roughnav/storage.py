"""Atomic file writes and the cache directory every stage shares."""

from __future__ import annotations

import contextlib
import io
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

CACHE_ENV = "ROUGHNAV_CACHE_DIR"


def cache_dir(override: str | os.PathLike[str] | None = None) -> Path:
    """The cache root: the override, else $ROUGHNAV_CACHE_DIR, else ~/.cache/roughnav."""
    if override is not None:
        return Path(override)
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env)
    return Path.home() / ".cache" / "roughnav"


def current_umask() -> int:
    """The process's umask, read without changing it where the platform allows (Linux)."""
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)  # elsewhere: read by setting it, then set it back at once
    os.umask(mask)
    return mask


def file_mode() -> int:
    """The mode a new file gets under the user's umask (``open`` gives 0o666 & ~umask)."""
    return 0o666 & ~current_umask()


@contextlib.contextmanager
def atomic_writer(path: str | os.PathLike[str]) -> Iterator[BinaryIO]:
    """A binary file that replaces ``path`` in one rename once the block ends without error
    (a temporary file in the same folder, synced first; removed if the block fails)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        # mkstemp makes the file 0600 whatever the umask: a shared workspace or a served
        # report needs the mode a plain open() would have given it.
        os.fchmod(fd, file_mode())
        with os.fdopen(fd, "wb") as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write bytes to path via a temporary file in the same folder and an atomic rename."""
    with atomic_writer(path) as handle:
        handle.write(data)
    return Path(path)


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write UTF-8 text atomically."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_save_npy(path: str | os.PathLike[str], array: np.ndarray) -> Path:
    """Save one array as .npy atomically."""
    buffer = io.BytesIO()
    np.save(buffer, np.ascontiguousarray(array), allow_pickle=False)
    return atomic_write_bytes(path, buffer.getvalue())


def atomic_torch_save(obj: object, path: str | os.PathLike[str]) -> Path:
    """torch.save straight into a temporary file, then one atomic rename (no copy of the
    whole file in memory: a HER resume state holds a replay buffer of hundreds of MB)."""
    import torch

    with atomic_writer(path) as handle:
        torch.save(plain(obj), handle)
    return Path(path)


def plain(obj: object) -> object:
    """numpy scalars to Python numbers and numpy arrays to tensors, through dicts, lists and
    tuples: what ``torch.load(weights_only=True)`` accepts."""
    import torch

    if isinstance(obj, dict):
        return type(obj)((k, plain(v)) for k, v in obj.items())
    if isinstance(obj, (list, tuple)):
        return type(obj)(plain(v) for v in obj)
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(obj))
    return obj


def load_checkpoint(
    path: str | os.PathLike[str], kind: str | None, what: str, required: tuple[str, ...] = ()
) -> dict:
    """A torch checkpoint dict (saved with ``"kind": kind`` unless kind is None) holding the
    ``required`` keys; a one-line error otherwise.

    Loaded with ``weights_only=True``: a checkpoint holds tensors and plain data only
    (numbers, strings, lists, tuples, dicts), so one fetched from a shared MLflow server
    cannot run code when it is opened; anything else is refused.
    """
    import pickle

    import torch

    from roughnav.errors import RoughnavError

    try:
        data = torch.load(Path(path), map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as error:
        lines = [ln.strip() for ln in str(error).splitlines() if "Unsupported global" in ln]
        first = lines[0].removeprefix("WeightsUnpickler error: ") if lines else "unsafe object"
        raise RoughnavError(
            f"{what} checkpoint {path} holds objects that are not plain data; refusing to load "
            f"it ({first[:160]})"
        ) from None
    except (OSError, RuntimeError, EOFError) as error:
        raise RoughnavError(f"cannot read {what} checkpoint {path}: {error}") from None
    if not isinstance(data, dict) or (kind is not None and data.get("kind", kind) != kind):
        raise RoughnavError(f"{path} is not a {what} checkpoint")
    lacking = [key for key in required if key not in data]
    if lacking:
        raise RoughnavError(
            f"{what} checkpoint {path} lacks {', '.join(map(repr, lacking))}: it is incomplete "
            "or was not written by roughnav"
        )
    return data


def load_state(module: Any, state: Any, path: str | os.PathLike[str], what: str) -> None:
    """``module.load_state_dict(state)``, a one-line error when the weights do not fit."""
    from roughnav.errors import RoughnavError

    try:
        module.load_state_dict(state)
    except (RuntimeError, TypeError, AttributeError) as error:
        first = str(error).strip().splitlines()[0][:200]
        raise RoughnavError(f"{what} checkpoint {path}: its weights do not fit ({first})") from None
