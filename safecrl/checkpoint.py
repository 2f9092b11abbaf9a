"""Checkpoint files: atomic writes, the last few kept, loads that cannot run code.

A checkpoint is a tree of dicts, lists, numbers, strings and tensors, saved with
``torch.save`` and read back with ``torch.load(weights_only=True)``: torch's restricted
unpickler, which refuses any other object, so a checkpoint cannot carry code. NumPy arrays
and random-generator states are converted to that vocabulary on the way in (``to_plain``)
and back by their owners. Files are written to a temporary name and renamed, so a crash
leaves either the old file or the new one, never half of one.
"""

from __future__ import annotations

import logging
import os
import pickle
import re
import zipfile
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np
import torch

log = logging.getLogger("safecrl")

CHECKPOINT_DIR = "checkpoints"
_NAME = re.compile(r"^step_(\d{12})\.pt$")


class UnsafeCheckpoint(RuntimeError):
    """A checkpoint file holds objects other than tensors and plain data: refused unread."""


def to_plain(obj: Any) -> Any:
    """The same data as tensors, lists, dicts and Python scalars (what weights_only loads)."""
    if isinstance(obj, np.ndarray):
        return torch.from_numpy(obj.copy())
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, dict):
        return {k: to_plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, deque)):
        return [to_plain(v) for v in obj]
    return obj


def to_numpy(value: Any) -> Any:
    """Tensors in a loaded tree back to NumPy arrays (the inverse of ``to_plain`` for arrays)."""
    if isinstance(value, torch.Tensor):
        return value.numpy()
    if isinstance(value, dict):
        return {k: to_numpy(v) for k, v in value.items()}
    if isinstance(value, list):
        return [to_numpy(v) for v in value]
    return value


def checkpoint_path(run_dir: Path, global_step: int) -> Path:
    return Path(run_dir) / CHECKPOINT_DIR / f"step_{global_step:012d}.pt"


def list_checkpoints(run_dir: Path) -> list[Path]:
    """The run's checkpoint files, oldest first."""
    folder = Path(run_dir) / CHECKPOINT_DIR
    if not folder.is_dir():
        return []
    return sorted(p for p in folder.iterdir() if _NAME.match(p.name))


def save(state: dict, path: Path, keep: int, protect=()) -> float:
    """Write ``state`` atomically to ``path``; keep the newest ``keep`` checkpoints, and those at
    the global steps in ``protect`` (task ends) besides them.

    Returns the file's size in MB."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        torch.save(state, f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)  # atomic on POSIX: readers see the old file or the new one
    folder = os.open(path.parent, os.O_RDONLY)
    try:  # and the rename itself survives a power cut
        os.fsync(folder)
    finally:
        os.close(folder)
    protected = {f"step_{step:012d}.pt" for step in protect}
    for old in list_checkpoints(path.parent.parent)[:-keep]:
        if old.name not in protected:
            old.unlink(missing_ok=True)
    return path.stat().st_size / 2**20


def load(path: Path) -> dict:
    """Load one checkpoint with torch's weights-only unpickler.

    Raises ``UnsafeCheckpoint`` if the file holds anything but tensors and plain data
    (nothing in it is executed), and ``ValueError`` if it is truncated or corrupt."""
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as err:
        if "weights only" in str(err).lower() or "unsupported global" in str(err).lower():
            raise UnsafeCheckpoint(
                f"{path}: refused, the file holds pickled objects other than tensors and plain "
                "data (a checkpoint never does; it may have been crafted)") from None
        raise ValueError(f"{path}: corrupt checkpoint ({err})") from None
    except (RuntimeError, EOFError, OSError, zipfile.BadZipFile) as err:
        raise ValueError(f"{path}: unreadable checkpoint ({' '.join(str(err).split())[:200]})") from None


def load_latest(run_dir: Path) -> tuple[dict, Path] | None:
    """The newest checkpoint that loads; unreadable newer ones are skipped with a warning.

    A file with pickled objects is never skipped silently: ``UnsafeCheckpoint`` propagates."""
    for path in reversed(list_checkpoints(run_dir)):
        try:
            return load(path), path
        except ValueError as err:
            log.warning("skipping checkpoint: %s", err)
    return None
