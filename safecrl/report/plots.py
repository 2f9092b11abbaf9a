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


def _around_switch(run: Run, index: int, k: int) -> np.ndarray:
    """Episode costs of the last K finished episodes before switch ``index`` and the first K
    after it (NaN where a visit has fewer)."""
    done = run.episodes[run.episodes["cut"] == 0] if "cut" in run.episodes else run.episodes
    before = done[done["task_index"] == index - 1]["cost"].to_numpy()[-k:]
    after = done[done["task_index"] == index]["cost"].to_numpy()[:k]
    trace = np.full(2 * k, np.nan)
    trace[k - len(before):k] = before
    trace[k:k + len(after)] = after
    return trace


def _nanmean(traces) -> np.ndarray:
    with warnings.catch_warnings():  # visits shorter than K leave NaN slots
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(traces, 0)


def boundary_cost_each(groups: dict[str, list[Run]], path: Path, title: str, k: int) -> None:
    """One panel per task switch: cost in the K episodes before and after it, per algorithm."""
    runs0 = next(iter(groups.values()))[0]
    n = len(runs0.tasks) - 1
    cols = min(4, max(n, 1))
    rows = int(np.ceil(max(n, 1) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.8 * rows), sharey=True, squeeze=False)
    offsets = np.arange(-k, k)
    for i in range(1, n + 1):
        ax = axes.flat[i - 1]
        for algo, runs in groups.items():
            ax.plot(offsets, _nanmean([_around_switch(r, i, k) for r in runs]), marker=".", label=algo)
        ax.axvline(-0.5, color="k", lw=0.8, ls="--")
        ax.set_title(f"{i}: {runs0.tasks[i - 1]} -> {runs0.tasks[i]}", fontsize=8)
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    axes.flat[0].legend(fontsize=6)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


KIND_TITLES = {"damage": "into a damaged task", "repair": "back to nominal (repair)",
               "switch": "task switches"}


def boundary_cost(groups: dict[str, list[Run]], path: Path, title: str, k: int) -> None:
    """Mean episode cost in the K episodes before and after every task switch; damage and
    repair switches in separate panels (the kinds metrics.json gave each switch)."""
    kinds = [kind for kind in KIND_TITLES if any(
        s["kind"] == kind for runs in groups.values() for r in runs
        for s in r.metrics["boundary_cost"]["switches"])] or ["switch"]
    fig, axes = plt.subplots(1, len(kinds), figsize=(5 * len(kinds), 4), sharey=True, squeeze=False)
    axes = axes[0]
    offsets = np.arange(-k, k)
    for algo, runs in groups.items():
        for ax, kind in zip(axes, kinds):
            traces = [_around_switch(run, s["task_index"], k) for run in runs
                      for s in run.metrics["boundary_cost"]["switches"] if s["kind"] == kind]
            if traces:
                ax.plot(offsets, _nanmean(traces), marker=".", label=algo)
    for ax, kind in zip(axes, [KIND_TITLES[k_] for k_ in kinds]):
        ax.axvline(-0.5, color="k", lw=0.8, ls="--")
        ax.set_title(kind, fontsize=9)
        ax.set_xlabel("episodes from the switch")
    axes[0].set_ylabel("episode cost")
    axes[0].legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
