"""Golden tiny runs: every benchmark, the paper's presets under both conventions, a few thousand
steps across a task switch. Their logs (episodes, evaluations, updates) and metrics.json are kept
in ``tests/data/golden/``; a change that claims to compute the same (a speed-up, a refactor) must
reproduce them byte for byte on the platform that made them (``manifest.json``).

    python tests/golden.py [CASE ...]      # = make golden: regenerate the files, on purpose

Regenerate only for a change that is meant to alter the numbers (a floating-point reordering
proven equal to tolerance, a new convention), and say why in the commit message.
"""

from __future__ import annotations

import csv
import gzip
import io
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
GOLDEN_DIR = ROOT / "tests" / "data" / "golden"
LOGS = ("episodes.csv", "eval.csv", "updates.csv")
TIMING_COLUMNS = {"steps_per_s"}  # wall-clock figures: never part of the computation

# two tasks of 2,000 steps, epochs of 1,000: two updates per task, a checkpoint and an evaluation at
# each epoch's end, the switch in the middle; short episodes so that windows and forgetting fill
TINY = ["progress=false", "tensorboard=false", "task_sequence.steps_per_task=2000",
        "algo.steps_per_epoch=1000", "algo.update_iters=3", "eval.every_steps=1000", "eval.episodes=2",
        "metrics.window=3", "metrics.boundary_episodes=2", "checkpoint.every_steps=1000",
        "algo.lr_schedule_steps=40000"]  # paper_code's linear decay stays above 0 over the run
TASKS = {"halfcheetah": ("[nominal,back]", 200), "ant": ("[nominal,back]", 200),
         "continual_world": ("[faucet-close,button-press]", 100)}
PAPER = ["conventions=paper_code", "num_envs=1"]
SAFECRL = ["conventions=safecrl", "num_envs=2"]
PAPER_PRESETS = ("ppo", "cpo", "ppo_lag", "safe_ewc", "exp_replay", "cf_ewc")
SAFECRL_PRESETS = ("ppo", "cppo_pid", "ppo_ewc")


def cases() -> dict[str, list[str]]:
    """Case name -> the overrides of ``python -m safecrl``."""
    out = {}
    for env, (tasks, length) in TASKS.items():
        base = [f"env={env}", f"task_sequence.tasks={tasks}", f"env.max_episode_steps={length}", *TINY]
        for preset in PAPER_PRESETS:
            out[f"{env}-{preset}-paper_code"] = [*base, f"algo={preset}", *PAPER]
        for preset in SAFECRL_PRESETS:
            out[f"{env}-{preset}-safecrl"] = [*base, f"algo={preset}", *SAFECRL]
    return out


def run_case(name: str, run_dir: Path) -> None:
    """Train one case with ``python -m safecrl`` (as a user runs it) into ``run_dir``."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.run([sys.executable, "-m", "safecrl", *cases()[name], f"hydra.run.dir={run_dir}"],
                          capture_output=True, text=True, env=env, cwd=ROOT)
    if proc.returncode != 0:
        raise RuntimeError(f"golden case {name} failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-4000:]}")


def canonical(run_dir: Path) -> dict[str, bytes]:
    """The run's computed results as bytes: the logs without their timing columns, metrics.json."""
    out = {}
    for name in LOGS:
        with open(run_dir / name, newline="") as f:
            rows = list(csv.reader(f))
        keep = [i for i, col in enumerate(rows[0]) if col not in TIMING_COLUMNS]
        buffer = io.StringIO()
        csv.writer(buffer, lineterminator="\n").writerows([[row[i] for i in keep] for row in rows])
        out[name] = buffer.getvalue().encode()
    out["metrics.json"] = (run_dir / "metrics.json").read_bytes()
    return out


def platform_signature() -> dict:
    """What bit-exactness depends on besides the code: the CPU's vector units and the versions."""
    from safecrl.platform_info import describe

    info = describe()
    return {"cpu_vector_flags": info["cpu_vector_flags"], "packages": info["packages"]}


def read_golden(name: str) -> dict[str, bytes]:
    folder = GOLDEN_DIR / name
    return {p.name[:-3]: gzip.decompress(p.read_bytes()) for p in sorted(folder.glob("*.gz"))}


def write_golden(name: str, files: dict[str, bytes]) -> None:
    folder = GOLDEN_DIR / name
    folder.mkdir(parents=True, exist_ok=True)
    for file_name, data in files.items():  # content-only gzip: no name, mtime 0
        (folder / f"{file_name}.gz").write_bytes(gzip.compress(data, compresslevel=9, mtime=0))


def main(argv: list[str]) -> None:
    names = argv or list(cases())
    unknown = [n for n in names if n not in cases()]
    if unknown:
        raise SystemExit(f"golden: unknown case(s) {', '.join(unknown)}; known: {', '.join(cases())}")
    commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=ROOT).stdout.strip()
    if subprocess.run(["git", "status", "--porcelain", "--", "safecrl", "conf"], capture_output=True, text=True,
                      cwd=ROOT).stdout.strip():  # made from the change that is about to be committed with them
        commit += " + the uncommitted change to safecrl/ or conf/ committed with these files"
    manifest_file = GOLDEN_DIR / "manifest.json"
    old = json.loads(manifest_file.read_text()) if manifest_file.exists() else {}
    old_platforms = platforms_of(old)
    differ = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            run_case(name, Path(tmp) / name)
            files = canonical(Path(tmp) / name)
            if not (GOLDEN_DIR / name).is_dir() or read_golden(name) != files:
                differ.append(name)
            write_golden(name, files)
            print(f"golden {name}: written{'' if name in differ else ' (the same bytes as before)'}", flush=True)
    here = platform_signature()
    if not differ and old.get("cases") == cases():
        # every byte as before: the files stay their commit's; all cases verified here lists this platform
        whole = set(names) == set(cases())
        platforms = old_platforms + ([here] if whole and here not in old_platforms else [])
        manifest = {**{k: v for k, v in old.items() if k != "platform"}, "platforms": platforms}
        print(f"golden: every case as before; verified on {len(platforms)} platform(s)"
              + ("" if whole else " (a subset ran: the platforms are as they were)"))
    else:
        manifest = {"made_at_commit": commit, "platforms": [here], "cases": cases()}
        print(f"golden: {len(differ)} case(s) differ from the files before ({', '.join(differ)}): the files "
              f"are now this commit's and this platform's alone (git diff shows what changed)")
    manifest_file.write_text(json.dumps(manifest, indent=2) + "\n")


def platforms_of(manifest: dict) -> list[dict]:
    """The platforms a manifest lists (one made before the list had one, ``platform``)."""
    return manifest.get("platforms") or ([manifest["platform"]] if "platform" in manifest else [])


if __name__ == "__main__":
    main(sys.argv[1:])
