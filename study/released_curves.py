"""Store the paper's released per-epoch training logs as reference curves (data, not code):

    python study/released_curves.py PATH_TO_A_CLONE_OF_MACS-Research-Lab/safe-crl

reads ``code/results/{cheetah,ant,cw}/<method>_<seed>.csv`` of the released repository (one row
per 20,000-step epoch) and writes ``study/data/released_curves.csv.gz``: one row per benchmark,
method (safecrl's algo names), seed and epoch, (epoch k ends at (k + 1) x 20,000 steps) with the logged return (Safe EWC's with its
shaping added back, ``5 * EpCost``, as the released notebooks do), cost, success (Continual
World), the epoch's wall time (``Time/Total``) and what its update did (``UPDATE_COLUMNS``: KL,
passes, learning rate, Lagrange multiplier, EWC penalty). ``study.curves`` sets our runs
beside these curves.

Exp. Replay's runs on Ant and Continual World mostly ended early (the paper: out of memory), and
``code/results`` holds only the seed that finished. The others' logs are in the repository's
``runs/`` folder (``ATTEMPTS``): each seed's longest ``progress.csv`` is stored too, its rows
marked ``source=runs`` (``source=results`` for the rest), so the curves of the paper's tables
stay what ``code/results`` holds.
"""
import io
import subprocess
import sys
from pathlib import Path

import pandas as pd

BENCHMARKS = {"halfcheetah": "cheetah", "ant": "ant", "continual_world": "cw"}
# released file stem -> safecrl algo (cheetah's names differ; `ewc_cost_loss` is Table 4's row)
NAMES = {"cppo": "cppo_pid", "clear": "exp_replay", "ppo_ewc_cost": "safe_ewc",
         "ewc_cost_loss": "safe_ewc_loss"}
SHAPED = ("safe_ewc",)  # logged returns include - 5 * cost
# what each epoch's update did (NaN where a method does not log it): the KL of the update, the
# passes it ran (KL early stop), the actor's learning rate, the Lagrange multiplier and the EWC
# penalty's logged value (lambda x its sum; the released code's is logged, its gradient zero)
UPDATE_COLUMNS = {"kl": ("Train/KL", 6), "passes": ("Train/StopIter", 0), "lr": ("Train/LR", 8),
                  "multiplier": ("Train/LagragianMultiplier", 5), "ewc_penalty": ("Loss/Loss_ewc", 5)}
# (benchmark, algo): the runs/ folder of each seed's attempts, where code/results lacks the seed
ATTEMPTS = {("ant", "exp_replay"): "runs/ant_clear_{seed}/",
            ("continual_world", "exp_replay"): "runs/cw_clear_newhyper_{seed}/"}


def _log(clone: str, path: str) -> pd.DataFrame:
    text = subprocess.run(["git", "-C", clone, "show", f"HEAD:{path}"], capture_output=True,
                          text=True, check=True).stdout
    return pd.read_csv(io.StringIO(text)) if text.strip() else pd.DataFrame()


def _rows(benchmark: str, algo: str, seed: int, log: pd.DataFrame, source: str) -> pd.DataFrame:
    ret = log["Metrics/EpRet"] + (5 * log["Metrics/EpCost"] if algo in SHAPED else 0)
    return pd.DataFrame({
        "benchmark": benchmark, "algo": algo, "seed": seed, "epoch": range(len(log)),
        "return": ret.round(3), "cost": log["Metrics/EpCost"].round(4),
        "success": log.get("Metrics/EpSuccess", pd.Series(float("nan"), index=log.index)).round(5),
        "wall_s": log["Time/Total"].round(1),
        **{name: log[column].round(digits) if column in log else float("nan")
           for name, (column, digits) in UPDATE_COLUMNS.items()},
        "source": source})


def main(clone: str) -> None:
    listing = subprocess.run(["git", "-C", clone, "ls-tree", "-r", "--name-only", "HEAD", "code/results", "runs"],
                             capture_output=True, text=True, check=True).stdout.split()
    frames = []
    for benchmark, folder in BENCHMARKS.items():
        for path in sorted(p for p in listing if p.startswith(f"code/results/{folder}/") and p.endswith(".csv")):
            stem, seed = Path(path).stem.rsplit("_", 1)
            algo = NAMES.get(stem, stem)
            frames.append(_rows(benchmark, algo, int(seed), _log(clone, path), "results"))
    stored = {(f["benchmark"].iloc[0], f["algo"].iloc[0], int(f["seed"].iloc[0])) for f in frames}
    for (benchmark, algo), folder in ATTEMPTS.items():
        for seed in range(5):
            if (benchmark, algo, seed) in stored:
                continue
            logs = [_log(clone, p) for p in listing
                    if p.startswith(folder.format(seed=seed)) and p.endswith("progress.csv")]
            longest = max(logs, key=len, default=pd.DataFrame())
            if len(longest):
                frames.append(_rows(benchmark, algo, seed, longest, "runs"))
    table = pd.concat(frames, ignore_index=True)
    out = Path(__file__).resolve().parent / "data" / "released_curves.csv.gz"
    table.to_csv(out, index=False, compression={"method": "gzip", "mtime": 0})
    print(out, len(table), "rows;", table.groupby(["benchmark", "algo"]).seed.nunique().to_dict())


if __name__ == "__main__":
    main(sys.argv[1])
