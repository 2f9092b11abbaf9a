"""Our training curves beside the paper's released per-epoch logs, and a distance that can fail.

The released logs (``study/data/released_curves.csv.gz``, written by
``study/released_curves.py``) hold one row per 20,000-step epoch: the mean over the epoch's
episode ends of the running mean of the last 20 episodes. ``run_curve`` rebuilds the same
statistic from a run's ``episodes.csv`` (``safecrl.metrics.epoch_table``, what the paper-unit
metrics use), so the two curves are in one unit, epoch by epoch.

The distance between two curves a and b (score: return, or success on Continual World; and
cost) is the root mean square over epochs and both metrics of their difference, each metric
divided by one fixed scale per benchmark::

    d(a, b) = sqrt( mean_epochs[ ((a_s - b_s) / S_s)^2 + ((a_c - b_c) / S_c)^2 ] / 2 )

with S the std over all epochs of every released method's seed-mean curve on that benchmark
(so a method's own swings count, and one number serves all methods). A distance alone says
little: the released code's seeds differ from each other too. So each of our methods' distance
is set against the released code's own re-runs at the same number of seeds n:

- ours: d(mean of our n seeds, mean of the released seeds the paper used, 0-4);
- reference: where the released logs hold seeds beyond the paper's (HalfCheetah's 5-9), d(mean
  of n of them, mean of seeds 0-4) over every such choice of n seeds: like with like. At n = 5
  that is one choice, so there every split of the ten seeds into two groups of five counts (126:
  the re-runs are the same code, so any five stand for the paper's as well as 0-4). Elsewhere,
  d(mean of k seeds, mean of the other 5 - k) over every choice of k of the 5, with k = n, or 4
  (leave one out) once n reaches 5, times sqrt((1/n + 1/5) / (1/k + 1/(5 - k))): the two
  released means, of fewer seeds, are noisier than our n-seed mean and the 5-seed mean ours is
  set against, and where seeds differ by independent noise the squared distance between a mean
  of n and a mean of m seeds grows as 1/n + 1/m.

The ratio ours / mean reference near 1: we differ from the paper's runs no more than its own
re-runs do; well above 1: a difference to explain.
"""

from __future__ import annotations

import itertools
import math
from functools import lru_cache
from pathlib import Path

import numpy as np
import pandas as pd
from omegaconf import OmegaConf

from safecrl.metrics import epoch_table, notebook_metrics, run_config_file
from safecrl.report import plots
from safecrl.report.runs import Run

RELEASED = Path(__file__).resolve().parent / "data" / "released_curves.csv.gz"
PAPER_SEEDS = (0, 1, 2, 3, 4)  # the seeds behind the paper's tables
# released methods that are one computation under the released code: its EWC penalty has no
# gradient (but for a rounding that depends on the Fisher: docs/conventions.md), so PPO+EWC and
# CF-EWC (the same tuned numbers on every benchmark) both train as PPO at those numbers; Table
# 4's "loss" Safe EWC adds a constant to PPO+EWC's loss
SAME_COMPUTATION = {"halfcheetah": [("ppo_ewc", "cf_ewc", "safe_ewc_loss")],
                    "ant": [("ppo_ewc", "cf_ewc")], "continual_world": [("ppo_ewc", "cf_ewc")]}
# the task sequence behind each benchmark's released logs, and the epochs each task lasts there
_DAMAGE = ["nominal", "back", "nominal", "front", "back", "nominal", "front", "nominal"]
RELEASED_SEQUENCES = {"halfcheetah": (_DAMAGE, 50), "ant": (_DAMAGE, 50),
                      "continual_world": (["faucet-close", "button-press", "drawer-close"] * 2, 100)}


def score_name(benchmark: str) -> str:
    return "success" if benchmark == "continual_world" else "return"


@lru_cache(maxsize=1)
def _released_table() -> pd.DataFrame:
    return pd.read_csv(RELEASED)


def released(benchmark: str, attempts: bool = False) -> pd.DataFrame:
    """The released per-epoch rows of one benchmark: algo, seed, epoch, return, cost, success,
    wall_s, the update's statistics (``UPDATE_COLUMNS``), source. Those of ``code/results``, the
    logs behind the paper's tables; with ``attempts``, also the runs that ended early and were
    kept only in the released ``runs/`` folder (Exp. Replay's on Ant and Continual World: ``study/released_curves.py``)."""
    table = _released_table()
    rows = table[table["benchmark"] == benchmark]
    return rows if attempts else rows[rows["source"] == "results"]


def released_curves(benchmark: str, algo: str, attempts: bool = False) -> dict[int, pd.DataFrame]:
    """{seed: DataFrame(score, cost) indexed by epoch} of one released method (``attempts``: as
    ``released``)."""
    score = score_name(benchmark)
    return {seed: part[[score, "cost"]].rename(columns={score: "score"})
            for seed, part in _released_by_seed(benchmark, algo, attempts).items()}


# what each released epoch's update did (study/released_curves.py's UPDATE_COLUMNS)
UPDATE_COLUMNS = ("kl", "passes", "lr", "multiplier", "ewc_penalty")


def released_updates(benchmark: str, algo: str) -> dict[int, pd.DataFrame]:
    """{seed: DataFrame(kl, passes, lr, multiplier, ewc_penalty) indexed by epoch}: the released
    logs' ``Train/KL``, ``Train/StopIter``, ``Train/LR``, ``Train/LagragianMultiplier`` and
    ``Loss/Loss_ewc`` (NaN where the method logs none), beside our ``updates.csv``."""
    return {seed: part[list(UPDATE_COLUMNS)] for seed, part in _released_by_seed(benchmark, algo).items()}


def _released_by_seed(benchmark: str, algo: str, attempts: bool = False) -> dict[int, pd.DataFrame]:
    rows = released(benchmark, attempts)
    return {int(s): part.set_index("epoch") for s, part in rows[rows["algo"] == algo].groupby("seed")}


@lru_cache(maxsize=None)
def released_seed_metrics(benchmark: str, algo: str) -> dict[int, tuple[dict, dict]]:
    """{seed: (per_task, overall)}: the released notebook's metrics of each released seed's log
    (``safecrl.metrics.notebook_metrics``, the paper's unit)."""
    sequence, epochs_per_task = RELEASED_SEQUENCES[benchmark]
    score = score_name(benchmark)
    out = {}
    for seed, curve in released_curves(benchmark, algo).items():
        table = pd.DataFrame({"task_index": np.arange(len(curve)) // epochs_per_task,
                              score: curve["score"].to_numpy(), "cost": curve["cost"].to_numpy()})
        out[seed] = notebook_metrics(table, dict(enumerate(sequence)), score)
    return out


def run_config(run: Run):
    """The run's config: as loaded with the run, else read from its folder."""
    return run.config if run.config is not None else OmegaConf.load(run_config_file(run.path))


def run_curve(run: Run) -> pd.DataFrame:
    """A run's per-epoch statistic in the released code's unit: DataFrame(score, cost) by epoch."""
    cfg = run_config(run)
    steps_per_epoch = int(cfg.algo.steps_per_epoch)
    episodes = run.episodes
    finished = episodes["cut"].fillna(0) == 0 if "cut" in episodes else slice(None)
    done = episodes[finished].sort_values("global_step", kind="stable")
    score = "success" if "success" in done and done["success"].notna().any() else "return"
    starts = np.concatenate([[0], np.cumsum(run.steps_per_task)[:-1]]).tolist()
    table = epoch_table(done, int(cfg.metrics.window), steps_per_epoch, starts, run.steps_per_task, score)
    return table[[score, "cost"]].rename(columns={score: "score"}).rename_axis("epoch")


def mean_curve(curves: list[pd.DataFrame]) -> pd.DataFrame:
    return sum(curves) / len(curves)


@lru_cache(maxsize=None)
def scales(benchmark: str) -> tuple[float, float]:
    """(score scale, cost scale): the std over all epochs of every released method's seed-mean curve."""
    rows = released(benchmark)
    means = rows.groupby(["algo", "epoch"])[[score_name(benchmark), "cost"]].mean()
    return float(means.iloc[:, 0].std()), float(means["cost"].std())


def _aligned(a: pd.DataFrame, b: pd.DataFrame) -> pd.DataFrame:
    """The epochs both curves have: score_a, cost_a, score_b, cost_b."""
    return a.add_suffix("_a").join(b.add_suffix("_b"), how="inner").dropna()


def distance(a: pd.DataFrame, b: pd.DataFrame, benchmark: str) -> float:
    """RMS over the epochs both curves have and over both metrics of their scaled difference."""
    s_score, s_cost = scales(benchmark)
    joined = _aligned(a, b)
    if not len(joined):
        return math.nan
    d_score = (joined["score_a"] - joined["score_b"]) / s_score
    d_cost = (joined["cost_a"] - joined["cost_b"]) / s_cost
    return float(np.sqrt(((d_score ** 2 + d_cost ** 2) / 2).mean()))


def reference_distances(benchmark: str, algo: str, n: int) -> list[float]:
    """The released code's own seed-to-seed distances at n seeds (see the module's text)."""
    curves = released_curves(benchmark, algo)
    paper = [s for s in PAPER_SEEDS if s in curves]
    extra = sorted(set(curves) - set(paper))
    if len(extra) > n:  # re-runs beyond the paper's seeds, n at a time, against the paper's seeds' mean
        target = mean_curve([curves[s] for s in paper])
        return [distance(mean_curve([curves[s] for s in pick]), target, benchmark)
                for pick in itertools.combinations(extra, n)]
    if n == len(extra) == len(paper):  # one such choice: every split of all of them into two groups of n
        pool = paper + extra
        return [distance(mean_curve([curves[s] for s in pick]),
                         mean_curve([curves[s] for s in pool if s not in pick]), benchmark)
                for pick in itertools.combinations(pool, n) if pool[0] in pick]  # each split once
    k = min(n, len(paper) - 1)  # as many as n of them, or all but one: leave-one-out
    if k < 1:
        return []
    like = math.sqrt((1 / n + 1 / len(paper)) / (1 / k + 1 / (len(paper) - k)))
    return [like * distance(mean_curve([curves[s] for s in pick]),
                            mean_curve([curves[s] for s in paper if s not in pick]), benchmark)
            for pick in itertools.combinations(paper, k)]


def _paper_mean(benchmark: str, algo: str) -> pd.DataFrame | None:
    curves = released_curves(benchmark, algo)
    paper = [curves[s] for s in PAPER_SEEDS if s in curves]
    return mean_curve(paper) if paper else None


def distance_table(benchmark: str, groups: dict[str, list[Run]]) -> pd.DataFrame:
    """Per method: our seeds, our distance to the released mean, the released code's own
    distances at as many seeds, their ratio, and each metric's part of ours."""
    rows = []
    s_score, s_cost = scales(benchmark)
    for algo, runs in groups.items():
        target = _paper_mean(benchmark, algo)
        if target is None or not runs:
            continue
        ours = mean_curve([run_curve(r) for r in runs])
        refs = reference_distances(benchmark, algo, len(runs))
        d = distance(ours, target, benchmark)
        joined = _aligned(ours, target)
        rows.append({
            "method": algo, "seeds": len(runs), "distance": d,
            "score part": float(np.sqrt((((joined["score_a"] - joined["score_b"]) / s_score) ** 2).mean())),
            "cost part": float(np.sqrt((((joined["cost_a"] - joined["cost_b"]) / s_cost) ** 2).mean())),
            "released seed-to-seed": float(np.mean(refs)) if refs else math.nan,
            "released max": float(np.max(refs)) if refs else math.nan,
            "released splits": len(refs),
            "ratio": d / float(np.mean(refs)) if refs else math.nan})
    return pd.DataFrame(rows)


def same_computation(benchmark: str, a: str, b: str) -> bool:
    return a == b or any(a in group and b in group for group in SAME_COMPUTATION.get(benchmark, []))


def nearest_table(benchmark: str, groups: dict[str, list[Run]]) -> pd.DataFrame:
    """Per method of ours: the released method whose seed-mean curve is nearest, and whether
    that is the same method, one the released code computed identically, or one whose released
    curve lies within the released seed-to-seed distance of the method's own (the released logs
    themselves cannot tell the two apart)."""
    algos = sorted(released(benchmark)["algo"].unique())
    targets = {a: _paper_mean(benchmark, a) for a in algos}
    rows = []
    for algo, runs in groups.items():
        if not runs:
            continue
        ours = mean_curve([run_curve(r) for r in runs])
        dist = {a: distance(ours, t, benchmark) for a, t in targets.items() if t is not None}
        ranked = sorted(dist, key=dist.get)
        nearest = ranked[0]
        apart = (distance(targets[algo], targets[nearest], benchmark)
                 if algo in dist and nearest != algo else math.nan)
        noise = reference_distances(benchmark, algo, len(runs)) if algo in dist else []
        rows.append({"method": algo, "nearest released": nearest, "its distance": dist[nearest],
                     "own distance": dist.get(algo, math.nan),
                     "own rank": ranked.index(algo) + 1 if algo in ranked else None,
                     "released own to nearest": apart,
                     "match": ("same" if nearest == algo else
                               "same computation" if same_computation(benchmark, nearest, algo) else
                               "no released run" if algo not in dist else
                               "within released noise" if noise and apart <= float(np.mean(noise)) else "no")})
    return pd.DataFrame(rows)


def first_epoch_groups(benchmark: str) -> list[tuple[list[str], pd.Series]]:
    """The released methods grouped by their first epoch's return, seed by seed: a list of
    (methods, that return by seed), groups ordered by their first method's name.

    That epoch is collected before any update, by the initial policy. The released scripts seed
    torch before building their networks, so two methods at the same width (and code path)
    start from the same weights and log the same first epoch on every seed, while another width
    draws other weights: a group is a width the released runs shared, whatever their configs
    say. A method joins a group when it agrees with every seed the group's methods hold (at
    least one shared); methods with more seeds are placed first, so a one-seed method (Exp.
    Replay's released log) cannot seed a group that full runs then join on that one seed."""
    rows = released(benchmark)
    first = rows[rows["epoch"] == 0].groupby(["algo", "seed"])["return"].first().unstack()
    by_seeds = first.notna().sum(axis=1).sort_values(ascending=False, kind="stable").index
    groups: list[tuple[list[str], pd.Series]] = []
    for algo in by_seeds:
        mine = first.loc[algo].dropna()
        for i, (members, values) in enumerate(groups):
            shared = mine.index.intersection(values.index)
            if len(shared) and np.allclose(mine[shared], values[shared], rtol=0, atol=1e-6):
                groups[i] = (sorted([*members, algo]), values.combine_first(mine))
                break
        else:
            groups.append(([algo], mine))
    return sorted(groups, key=lambda group: group[0][0])


def released_band(benchmark: str, algo: str) -> tuple[pd.DataFrame, pd.DataFrame] | None:
    """(mean, std) over the paper's seeds of a released method's curve, for figures: per epoch,
    over the seeds that logged it (runs that ended early included)."""
    curves = released_curves(benchmark, algo, attempts=True)
    paper = [curves[s] for s in PAPER_SEEDS if s in curves]
    if not paper:
        return None
    stacked = pd.concat(paper, keys=range(len(paper)))
    return stacked.groupby(level=1).mean(), stacked.groupby(level=1).std(ddof=0).fillna(0.0)


def figure(benchmark: str, groups: dict[str, list[Run]], path: Path, title: str) -> list[Path]:
    """Our per-epoch curves over the released ones, one row per method (plots.beside_released)."""
    ours, theirs = {}, {}
    for algo, runs in groups.items():
        if not runs:
            continue
        ours[algo] = np.stack([run_curve(r).to_numpy() for r in runs])
        band = released_band(benchmark, algo)
        if band is not None:
            theirs[algo] = (band[0].to_numpy(), band[1].to_numpy(), band[0].index.to_numpy())
    spe = int(run_config(next(iter(groups.values()))[0]).algo.steps_per_epoch)
    return plots.beside_released(ours, theirs, spe, path, title, score_name(benchmark))
