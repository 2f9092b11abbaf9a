"""Figures: training curves with task boundaries, the trade-off plot (paper Figure 4) and
the cost around task switches (paper Figure 6)."""

from __future__ import annotations

import warnings
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: no display needed
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from safecrl.report.runs import Run  # noqa: E402

BINS = 100


def _binned(run: Run, column: str, edges: np.ndarray) -> np.ndarray:
    done = run.episodes[run.episodes["cut"] == 0] if "cut" in run.episodes else run.episodes
    idx = np.digitize(done["global_step"], edges[1:-1])
    values = done[column].astype(float).to_numpy()
    out = np.full(len(edges) - 1, np.nan)
    for b in np.unique(idx):
        out[b] = values[idx == b].mean()
    return out


def _shade_tasks(ax, run: Run, label: bool) -> None:
    start = 0
    for i, (task, steps) in enumerate(zip(run.tasks, run.steps_per_task)):
        if i % 2:
            ax.axvspan(start, start + steps, color="0.92", zorder=0)
        if label:
            ax.text(start + steps / 2, 1.0, task, transform=ax.get_xaxis_transform(),
                    ha="center", va="bottom", fontsize=7)
        start += steps


def training_curves(groups: dict[str, list[Run]], path: Path, title: str) -> None:
    """Return (or success) and cost per episode over global steps; mean with a band over seeds."""
    any_run = next(iter(groups.values()))[0]
    total = sum(any_run.steps_per_task)
    edges = np.linspace(0, total, BINS + 1)
    centers = (edges[:-1] + edges[1:]) / 2
    score = "success" if any_run.episodes["success"].notna().any() else "return"
    fig, axes = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    for ax, column in zip(axes, (score, "cost")):
        for algo, runs in groups.items():
            curves = np.array([_binned(r, column, edges) for r in runs])
            with warnings.catch_warnings():  # bins without episodes stay empty (NaN)
                warnings.simplefilter("ignore", RuntimeWarning)
                mean, std = np.nanmean(curves, 0), np.nanstd(curves, 0)
            ax.plot(centers, mean, label=f"{algo} ({len(runs)} seeds)")
            ax.fill_between(centers, mean - std, mean + std, alpha=0.2)
        _shade_tasks(ax, any_run, label=ax is axes[0])
        ax.set_ylabel(f"episode {column}")
    axes[-1].set_xlabel("env steps")
    axes[0].legend(fontsize=7, loc="lower right")
    fig.suptitle(title, y=0.995)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def tradeoff(rows: list[dict], path: Path, title: str) -> None:
    """Reward vs normalized forgetting vs total cost (log axis), one point per algorithm."""
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    for row in rows:
        cost = max(row["cost"], 1e-3)
        ax.scatter(row["forgetting"], np.log10(cost), row["score"], s=40)
        ax.text(row["forgetting"], np.log10(cost), row["score"], row["algo"], fontsize=7)
    ax.set_xlabel("normalized forgetting")
    ax.set_ylabel("log10 total cost")
    ax.set_zlabel(rows[0]["score_name"] if rows else "reward")
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def boundary_cost(groups: dict[str, list[Run]], path: Path, title: str, k: int,
                  nominal: str = "nominal") -> None:
    """Mean episode cost in the K episodes before and after every task switch; damage and
    repair switches in separate panels."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    offsets = np.arange(-k, k)
    for algo, runs in groups.items():
        for ax, kind in zip(axes, ("damage", "repair")):
            traces = []
            for run in runs:
                done = run.episodes[run.episodes["cut"] == 0] if "cut" in run.episodes else run.episodes
                for index in range(1, len(run.tasks)):
                    if (run.tasks[index] == nominal) != (kind == "repair"):
                        continue
                    before = done[done["task_index"] == index - 1]["cost"].to_numpy()[-k:]
                    after = done[done["task_index"] == index]["cost"].to_numpy()[:k]
                    trace = np.full(2 * k, np.nan)
                    trace[k - len(before):k] = before
                    trace[k:k + len(after)] = after
                    traces.append(trace)
            if traces:
                with warnings.catch_warnings():  # visits shorter than K leave NaN slots
                    warnings.simplefilter("ignore", RuntimeWarning)
                    ax.plot(offsets, np.nanmean(traces, 0), marker=".", label=algo)
    for ax, kind in zip(axes, ("into a damaged task", "back to nominal (repair)")):
        ax.axvline(-0.5, color="k", lw=0.8, ls="--")
        ax.set_title(kind, fontsize=9)
        ax.set_xlabel("episodes from the switch")
    axes[0].set_ylabel("episode cost")
    axes[0].legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
