"""Does a released seed's standing carry over between methods? Each released seed s of most
methods starts from the same first rollout (the same initial policy where the widths agree), as
ours do. Ranks the five released seeds of every method by the mean running score at the ends of
the chosen visits and asks, with a Friedman test over the methods, whether the seeds' ranks agree
more than chance gives. docs/reproduction_ant.md and docs/reproduction.md quote its output.

    python study/released_seed_ranks.py [BENCHMARK] [FIRST_VISIT LAST_VISIT]
    python study/released_seed_ranks.py ant 5 8
"""

from __future__ import annotations

import sys

import numpy as np
import pandas as pd
from scipy.stats import friedmanchisquare

from study.paper import paper_results
from study.curves import RELEASED_SEQUENCES, released_curves


def visit_end_means(benchmark: str, first_visit: int, last_visit: int) -> pd.DataFrame:
    """Rows: the paper's released seeds 0-4 (HalfCheetah's later re-runs left out); columns: the
    paper's methods on the benchmark; values: the mean running score at the last epoch of visits
    first_visit..last_visit (1-based)."""
    _, epochs_per_task = RELEASED_SEQUENCES[benchmark]
    ends = [visit * epochs_per_task - 1 for visit in range(first_visit, last_visit + 1)]
    return pd.DataFrame({algo: {seed: float(curve["score"].iloc[ends].mean())
                                for seed, curve in released_curves(benchmark, algo).items() if seed < 5}
                         for algo in paper_results()["main"][benchmark]})


def seed_rank_agreement(means: pd.DataFrame):
    """Friedman test of whether the seeds (rows) rank alike across the methods (columns, the
    blocks): each seed is one group, measured once under every method."""
    return friedmanchisquare(*np.asarray(means))


def main(argv: list[str]) -> None:
    benchmark = argv[0] if argv else "ant"
    first_visit, last_visit = (int(v) for v in argv[1:3]) if len(argv) >= 3 else (5, 8)
    means = visit_end_means(benchmark, first_visit, last_visit)
    ranks = means.rank()
    print(f"{benchmark}: mean running score at the ends of visits {first_visit}-{last_visit}")
    print(means.round(1).to_string())
    print("\neach seed's rank within a method (5 = highest), and its mean rank over the methods")
    print(ranks.assign(mean=ranks.mean(axis=1)).round(2).to_string())
    result = seed_rank_agreement(means)
    print(f"\nFriedman test over {means.shape[1]} methods: statistic {result.statistic:.2f}, "
          f"p = {result.pvalue:.3f}")


if __name__ == "__main__":
    main(sys.argv[1:])
