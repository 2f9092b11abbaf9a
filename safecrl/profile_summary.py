"""The top of a sampling profile: ``python -m safecrl.bench profile RAW [--top 15]``.

    py-spy record --format raw --native -o ant.txt -- python -m safecrl.bench protocol --study study/ant_paper.yaml:P algo=ppo
    python -m safecrl.bench profile ant.txt

Reads py-spy's ``raw`` (collapsed stacks: ``frame;frame;...;frame COUNT`` per line, the root
first) and prints two Markdown tables: where the samples were when taken (the innermost frame,
"self") and which functions were on the stack (inclusive, each counted once per sample however
deep its recursion; the frames on every sample, the entry points, left out). Frames are ``function (file:line)``; the summary groups them by function
and file, so one function's lines add up. A profile's raw file is large and machine-specific; its
summary is what goes in a document.
"""

from __future__ import annotations

import argparse
import re
from collections import Counter
from pathlib import Path

_FRAME = re.compile(r"^(?P<function>.*?) \((?P<file>[^():]*)(?::\d+)?\)$")


def frame_name(frame: str) -> str:
    """``step (gymnasium/envs/mujoco/ant_v5.py:250)`` -> ``step (gymnasium/envs/mujoco/ant_v5.py)``:
    a function and the tail of its file (site-packages' and the checkout's prefixes cut)."""
    match = _FRAME.match(frame.strip())
    if not match:
        return frame.strip()
    path = match["file"]
    for marker in ("site-packages/", "/safecrl/", "lib/python3."):
        if marker in path:
            path = path.split(marker, 1)[1]
            path = ("safecrl/" + path) if marker == "/safecrl/" else path
            break
    function = match["function"]
    if len(function) > 80 and "<" in function:  # a C++ template instance: its outer name is enough
        function = function[:function.index("<")] + "<...>"
    return f"{function} ({path})" if path else function


def read_raw(text: str) -> list[tuple[list[str], int]]:
    """py-spy raw lines -> [(frames root first, samples)]; blank or malformed lines skipped."""
    stacks = []
    for line in text.splitlines():
        stack, _, count = line.rpartition(" ")
        if stack and count.isdigit():
            stacks.append(([frame_name(f) for f in stack.split(";") if f.strip()], int(count)))
    return stacks


def summarize(text: str, top: int = 15) -> dict:
    """Self and inclusive sample shares per function, the largest first."""
    stacks = read_raw(text)
    total = sum(n for _, n in stacks)
    if not total:
        raise SystemExit("safecrl.bench profile: no samples in the file (give py-spy's --format raw output)")
    own, inclusive = Counter(), Counter()
    for frames, n in stacks:
        if frames:
            own[frames[-1]] += n
        for name in set(frames):
            inclusive[name] += n
    # the frames on every sample (the interpreter's and the launcher's entry points) say nothing
    below_root = [(name, n) for name, n in inclusive.most_common() if n < total]
    return {"samples": total,
            "self": [(name, n / total) for name, n in own.most_common(top)],
            "inclusive": [(name, n / total) for name, n in below_root[:top]]}


def table(summary: dict) -> str:
    lines = [f"{summary['samples']:,} samples", "", "| self | function |", "|---|---|"]
    lines += [f"| {share:.1%} | `{name}` |" for name, share in summary["self"]]
    lines += ["", "| inclusive (below the entry points) | function |", "|---|---|"]
    lines += [f"| {share:.1%} | `{name}` |" for name, share in summary["inclusive"]]
    return "\n".join(lines)


def main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(prog="python -m safecrl.bench profile", description=__doc__.split("\n")[0])
    parser.add_argument("raw", help="py-spy record --format raw output")
    parser.add_argument("--top", type=int, default=15, help="rows per table")
    args = parser.parse_args(argv)
    path = Path(args.raw)
    if not path.is_file():
        raise SystemExit(f"safecrl.bench profile: {args.raw}: no such file")
    print(table(summarize(path.read_text(errors="replace"), args.top)))
