"""The robot steps in C (``ant_step.c``): compiled once per Python environment against the
installed MuJoCo's own library and headers (the mujoco wheel ships both) into a folder keyed by
what makes two builds differ, loaded with ctypes. Where that cannot be done (no C compiler, a
MuJoCo without its headers) ``ant_step_function`` gives None with one warning line and the env
steps in Python: the same numbers, 3-8 µs more a step (docs/performance.md, round 17).
Imports nothing of safecrl."""

from __future__ import annotations

import ctypes
import hashlib
import logging
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import mujoco

log = logging.getLogger("safecrl")

_SOURCE = Path(__file__).with_name("ant_step.c")
# no fused multiply-adds, errno-free isfinite: the same arithmetic as NumPy's
_CFLAGS = ["-O2", "-fPIC", "-shared", "-fno-math-errno", "-ffp-contract=off"]
_MUJOCO_DIR = Path(mujoco.__file__).resolve().parent
_library: ctypes.CDLL | bool | None = None  # the loaded library; False once building failed here


def library_key() -> str:
    """What makes two builds differ: the source, the flags, MuJoCo's version and where it is
    installed, this Python and its environment (sys.prefix)."""
    parts = [_SOURCE.read_bytes(), " ".join(_CFLAGS).encode(), mujoco.__version__.encode(),
             str(_MUJOCO_DIR).encode(), sys.version.encode(), sys.prefix.encode()]
    return hashlib.sha256(b"\0".join(parts)).hexdigest()[:16]


def library_path() -> Path:
    """$SAFECRL_EXTENSION_DIR (e.g. a folder baked into an image), else ~/.cache/safecrl, one
    folder per key."""
    root = os.environ.get("SAFECRL_EXTENSION_DIR") or os.path.join(os.path.expanduser("~"), ".cache", "safecrl")
    return Path(root) / f"safecrl_ant_step_{library_key()}" / "ant_step.so"


def _mujoco_library() -> Path:
    found = sorted(_MUJOCO_DIR.glob(f"libmujoco.so.{mujoco.__version__}")) or sorted(_MUJOCO_DIR.glob("libmujoco.so*"))
    if not found or not (_MUJOCO_DIR / "include" / "mujoco" / "mujoco.h").exists():
        raise RuntimeError(f"the mujoco package at {_MUJOCO_DIR} has no libmujoco.so and headers")
    return found[0]


def build_library(verbose: bool = False) -> ctypes.CDLL:
    """Build (or load) the C steps for this key; raises when they cannot be built."""
    path = library_path()
    if not path.exists():
        compiler = os.environ.get("CC", "cc")
        if shutil.which(compiler) is None:
            raise RuntimeError(f"no C compiler ({compiler}) on PATH")
        libmujoco = _mujoco_library()
        path.parent.mkdir(parents=True, exist_ok=True)
        # built beside its place and renamed into it: runs starting at once never load half a file
        fd, partial = tempfile.mkstemp(suffix=".so", dir=path.parent)
        os.close(fd)
        command = [compiler, *_CFLAGS, str(_SOURCE), f"-I{_MUJOCO_DIR / 'include'}", str(libmujoco),
                   f"-Wl,-rpath,{libmujoco.parent}", "-o", partial]
        done = subprocess.run(command, capture_output=True, text=True)
        if verbose or done.returncode:
            log.info("%s\n%s%s", " ".join(command), done.stdout, done.stderr)
        if done.returncode:
            os.unlink(partial)
            raise RuntimeError(f"{compiler} failed on {_SOURCE.name}: {done.stderr.strip()[-300:]}")
        os.replace(partial, path)
    library = ctypes.CDLL(str(path))
    library.ant_step.restype = None
    library.ant_step.argtypes = [ctypes.c_void_p] * 4  # model, data, settings, io (ant_step.c)
    return library


def ant_step_function():
    """``ant_step.c``'s ``ant_step`` (built at first use, a second or two), or None with one
    warning line where it cannot be built."""
    global _library
    if _library is None:
        try:
            _library = build_library()
        except Exception as err:  # noqa: BLE001  (any build failure: the Python step still works)
            reason = " ".join(str(err).split())[:200]
            log.warning("the Ant step in C is unavailable (%s); stepping in Python", reason)
            _library = False
    return _library.ant_step if _library else None
