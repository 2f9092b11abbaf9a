"""The compiled minibatch step's build: ``fused_step.cpp`` compiled once per Python environment by
``torch.utils.cpp_extension`` into a folder keyed by what makes two builds differ, loaded from its
``.so`` without writing anything, or (no compiler, a failed build) None with one warning line: the
eager step runs. What the step computes is ``fused.py``'s; this module only builds and finds it.
It imports nothing of safecrl (the container image builds it from this file and the C++ alone)."""

from __future__ import annotations

import logging
import os
import shutil
import sys
import time
from pathlib import Path

import torch

log = logging.getLogger("safecrl")

COMPILE_MODES = ("auto", True, False)
_SOURCE = Path(__file__).with_name("fused_step.cpp")
# errno-free sqrt: the Adam loop vectorises, the same bits; no fused multiply-adds where a loop is
# built for a wider unit (the tanh's AVX-512 lanes must round as its SSE lanes do)
_CFLAGS = ["-O3", "-fno-math-errno", "-ffp-contract=off"]
_extension = None  # the built extension; False once building failed in this process


def extension_key() -> str:
    """What makes two builds differ: the source, the flags, torch's build, this Python and its
    environment (sys.prefix). Two virtual environments on one machine get two builds, and
    neither forces the other to rebuild."""
    import hashlib

    parts = [_SOURCE.read_bytes(), " ".join(_CFLAGS).encode(), torch.__version__.encode(),
             str(torch.version.git_version).encode(), sys.version.encode(), sys.prefix.encode()]
    return hashlib.sha256(b"\0".join(parts)).hexdigest()[:16]


def extension_dir() -> Path:
    """Where this build lives: $SAFECRL_EXTENSION_DIR (e.g. a folder baked into an image), else
    torch's extension cache ($TORCH_EXTENSIONS_DIR or ~/.cache/torch_extensions), one folder per key."""
    root = os.environ.get("SAFECRL_EXTENSION_DIR") or os.environ.get("TORCH_EXTENSIONS_DIR") or \
        os.path.join(os.path.expanduser("~"), ".cache", "torch_extensions")
    return Path(root) / f"safecrl_fused_step_{extension_key()}"


def _module_name() -> str:
    return f"safecrl_fused_step_{extension_key()}"


def _load_built(folder: Path):
    """Import an already-built extension straight from its .so: no lock file, nothing written
    (a read-only image, another user's cache)."""
    import importlib.machinery
    import importlib.util

    library = folder / f"{_module_name()}.so"
    if not library.exists():
        return None
    loader = importlib.machinery.ExtensionFileLoader(_module_name(), str(library))
    spec = importlib.util.spec_from_file_location(_module_name(), library, loader=loader)
    module = importlib.util.module_from_spec(spec)
    loader.exec_module(module)
    return module


def build_extension(verbose: bool = False):
    """Build (or load) the compiled step for this key; raises when it cannot be built."""
    folder = extension_dir()
    built = _load_built(folder)
    if built is not None:
        return built
    compiler = os.environ.get("CXX", "c++")
    if shutil.which(compiler) is None:
        raise RuntimeError(f"no C++ compiler ({compiler}) on PATH")
    from torch.utils.cpp_extension import load

    log.info("building the compiled update step (fused_step.cpp) for this Python environment: about a "
             "minute, once (python -m safecrl.build does it ahead of a run); into %s", folder)
    t0 = time.perf_counter()
    folder.mkdir(parents=True, exist_ok=True)
    # ninja (a dependency) sits beside this interpreter, which need not be on PATH (.venv/bin/python
    # called without activating the venv): torch looks for it on PATH
    path = os.environ.get("PATH", "")
    os.environ["PATH"] = os.pathsep.join([os.path.dirname(sys.executable), path])
    try:
        module = load(_module_name(), [str(_SOURCE)], extra_cflags=_CFLAGS, build_directory=str(folder),
                      verbose=verbose)
    finally:
        os.environ["PATH"] = path
    log.info("compiled update step built in %.0f s", time.perf_counter() - t0)
    return module


def compiled_step_kernel(mode="auto"):
    """The compiled minibatch step (``fused_step.cpp``), or None for the eager one.

    ``mode``: False never compiles; "auto" and True build it at first use (a C++ compiler and
    ninja needed; about a minute once per Python environment, announced in the log; then loaded
    from its .so in well under a second) and fall back to eager with one warning line when
    that fails."""
    global _extension
    if mode not in COMPILE_MODES:
        raise ValueError(f"algo.compile={mode!r}: allowed: auto, true, false")
    if mode is False:
        return None
    if _extension is None:
        try:
            _extension = build_extension()
        except Exception as err:  # noqa: BLE001  (any build failure: eager still works)
            reason = " ".join(str(err).split())[:200]
            log.warning("algo.compile=%s: the compiled update step is unavailable (%s); using the "
                        "eager step", str(mode).lower(), reason)
            _extension = False
    return _extension or None


def loaded_kernel():
    """The extension ``compiled_step_kernel`` built or loaded in this process (None before, or
    where it failed)."""
    return _extension or None


