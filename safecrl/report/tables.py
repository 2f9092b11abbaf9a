"""The paper's tables (1-3 and the per-task appendix tables) as Markdown, CSV and LaTeX."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np
import pandas as pd

from safecrl.report.runs import Run


SPREAD = "std"  # "std": mean ± sample std over seeds; "ci": mean [95% bootstrap interval]


def mean_std(values) -> tuple | None:
    """Mean and its spread over seeds: the sample std (ddof 1), or with SPREAD="ci" the 95%
    bootstrap interval of the mean; the spread is None for a single seed. None when nothing
    to average."""
    values = [v for v in values if v is not None and not np.isnan(v)]
    if not values:
        return None
    mean = float(np.mean(values))
    if len(values) < 2:
        return mean, None
    if SPREAD == "ci":
        picks = np.random.default_rng(0).integers(0, len(values), (2000, len(values)))
        means = np.asarray(values)[picks].mean(1)
        return mean, (float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5)))
    return mean, float(np.std(values, ddof=1))


def fmt(cell) -> str:
    if cell is None:
        return "-"
    mean, spread = cell
    if spread is None:
        return f"{mean:.2f} ± n/a"
    if isinstance(spread, tuple):
        return f"{mean:.2f} [{spread[0]:.2f}, {spread[1]:.2f}]"
    return f"{mean:.2f} ± {spread:.2f}"


def group_runs(runs: list[Run]) -> dict[tuple[str, str], list[Run]]:
    """(env, algorithm) -> its seeds. Runs of one label with different settings (overrides,
    task sequence, budgets) are not pooled: the label then names what sets them apart."""
    groups = defaultdict(list)
    for run in runs:
        groups[(run.env, run.algo, run.settings)].append(run)
    variants = defaultdict(list)
    for env, algo, settings in groups:
        variants[(env, algo)].append(set(settings))
    named = {}
    for (env, algo, settings), group in groups.items():
        common = set.intersection(*variants[(env, algo)])
        own = sorted(set(settings) - common)
        named[(env, f"{algo} [{' '.join(own)}]" if own else algo)] = group
    return dict(sorted(named.items()))


def uses_success(runs: list[Run]) -> bool:
    return all("success_rate" in r.metrics["overall"] for r in runs)


def main_table(env_runs: dict[str, list[Run]]) -> pd.DataFrame:
    """Paper Tables 1-3: one row per algorithm; final reward (or success), normalized
    forgetting, total cost; mean ± std over seeds; and, where the runs evaluated, the
    evaluation's average performance and forgetting (Continual World's metrics)."""
    from safecrl.report.plots import display_name

    rows = []
    for algo, runs in env_runs.items():
        score = "success_rate" if uses_success(runs) else "final_return"
        row = {
            "algorithm": display_name(algo),
            "seeds": len(runs),
            "Success" if score == "success_rate" else "Reward":
                mean_std([r.metrics["overall"][score] for r in runs]),
            "Normalized forgetting": mean_std([r.metrics["overall"]["normalized_forgetting"] for r in runs]),
            "Total cost": mean_std([r.metrics["overall"]["total_cost"] for r in runs]),
        }
        evals = [r.metrics.get("eval") for r in runs]
        if all(evals):
            row["Eval average performance"] = mean_std([e["average_performance"] for e in evals])
            row["Eval forgetting"] = mean_std([np.mean(list(e["forgetting"].values())) if e["forgetting"]
                                               else None for e in evals])
        rows.append(row)
    return pd.DataFrame(rows)


def per_task_table(env_runs: dict[str, list[Run]]) -> pd.DataFrame:
    """The appendix tables: per task, final reward (success), forgetting and total cost."""
    from safecrl.report.plots import display_name

    rows = []
    for algo, runs in env_runs.items():
        tasks = list(dict.fromkeys(runs[0].tasks))
        score = "success_rate" if uses_success(runs) else "final_return"
        for task in tasks:
            per = [r.metrics["per_task"].get(task, {}) for r in runs]
            rows.append({
                "algorithm": display_name(algo), "task": task,
                "Success" if score == "success_rate" else "Reward": mean_std([p.get(score) for p in per]),
                "Forgetting": mean_std([p.get("forgetting") for p in per]),
                "Total cost": mean_std([p.get("total_cost") for p in per]),
            })
    return pd.DataFrame(rows)


def to_markdown(df: pd.DataFrame) -> str:
    cells = df.map(lambda c: fmt(c) if isinstance(c, tuple) or c is None else str(c))
    lines = ["| " + " | ".join(df.columns) + " |", "|" + "---|" * len(df.columns)]
    lines += ["| " + " | ".join(row) + " |" for row in cells.itertuples(index=False)]
    return "\n".join(lines) + "\n"


def to_latex(df: pd.DataFrame, caption: str) -> str:
    def tex(cell):
        if isinstance(cell, tuple):
            mean, spread = cell
            if spread is None:
                return f"${mean:.2f}$"
            if isinstance(spread, tuple):
                return f"${mean:.2f}$ [{spread[0]:.2f}, {spread[1]:.2f}]"
            return f"${mean:.2f} \\pm {spread:.2f}$"
        return "-" if cell is None else str(cell).replace("_", r"\_").replace("+", r"$+$")

    lines = [r"\begin{table}[t]", r"\centering", f"\\caption{{{caption}}}",
             r"\begin{tabular}{@{}" + "l" * len(df.columns) + "@{}}", r"\toprule",
             " & ".join(tex(c) for c in df.columns) + r" \\", r"\midrule"]
    lines += [" & ".join(tex(c) for c in row) + r" \\" for row in df.itertuples(index=False)]
    lines += [r"\bottomrule", r"\end{tabular}", r"\end{table}"]
    return "\n".join(lines) + "\n"


def to_csv(df: pd.DataFrame, path: Path) -> None:
    flat = {}
    for col in df.columns:
        if df[col].map(lambda c: isinstance(c, tuple) or c is None).all() and col not in ("algorithm", "task"):
            flat[f"{col} mean"] = df[col].map(lambda c: None if c is None else c[0])
            if SPREAD == "ci":
                flat[f"{col} ci low"] = df[col].map(lambda c: None if c is None or c[1] is None else c[1][0])
                flat[f"{col} ci high"] = df[col].map(lambda c: None if c is None or c[1] is None else c[1][1])
            else:
                flat[f"{col} std"] = df[col].map(lambda c: None if c is None else c[1])
        else:
            flat[col] = df[col]
    pd.DataFrame(flat).to_csv(path, index=False)


def write_tables(df: pd.DataFrame, out: Path, stem: str, caption: str) -> str:
    """Write stem.md/.csv/.tex; return the Markdown."""
    markdown = to_markdown(df)
    (out / f"{stem}.md").write_text(markdown)
    (out / f"{stem}.tex").write_text(to_latex(df, caption))
    to_csv(df, out / f"{stem}.csv")
    return markdown
