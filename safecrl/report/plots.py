"""Figures: training curves with task boundaries, the trade-off plot (paper Figure 4, and a 2-D
version with error bars) and the cost around task switches (paper Figure 6).

Every figure is written as PNG and PDF. Curves are rolling means over each task visit's
episodes (restarting at every switch), drawn at every episode, so a line is continuous at any
budget; the band is the spread over seeds (sample std, or a 95% bootstrap interval).
"""

from __future__ import annotations

import textwrap
import warnings
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: no display needed
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from safecrl.presets import display_names  # noqa: E402
from safecrl.report.runs import Run  # noqa: E402

GRID = 400  # points per curve, over the whole run
ZERO_COST_FLOOR = 0.1  # where a total cost of 0 sits on a log axis (said on the figure)
plt.rcParams.update({"font.size": 9, "axes.titlesize": 10, "axes.labelsize": 9, "legend.fontsize": 8,
                     "figure.dpi": 110, "savefig.bbox": "tight"})


def display_name(label: str, width: int | None = None) -> str:
    """PPO-Lag for ppo_lag (a label's preset part; its [settings] and +mechanisms kept), wrapped
    to lines of ``width`` characters for legends."""
    preset, _, rest = label.partition(" ")
    base, *mechanisms = preset.split("+")
    name = f"{display_names().get(base, base)}{''.join(f'+{m}' for m in mechanisms)} {rest}".strip()
    return (textwrap.fill(name, width, subsequent_indent="  ", break_long_words=False, break_on_hyphens=False)
            if width else name)


def budget(runs: list[Run]) -> str:
    """'8 tasks x 1,000,000 steps, 3 seeds' for a caption."""
    run = runs[0]
    steps = set(run.steps_per_task)
    per_task = f"{steps.pop():,}" if len(steps) == 1 else "/".join(f"{s:,}" for s in run.steps_per_task)
    return (f"{len(run.tasks)} task{'s' if len(run.tasks) > 1 else ''} x {per_task} steps, "
            f"{len(runs)} seed{'s' if len(runs) > 1 else ''}")


def curve_colors(labels) -> dict:
    """One colour per curve, the same in every panel, however many curves: matplotlib's default
    cycle has 10 and gives the 11th curve the 1st one's colour. Up to 10, that cycle; up to 20,
    tab20's dark shades, then its light ones; beyond, evenly spaced hues."""
    labels = list(labels)
    if len(labels) <= 10:
        shades = [plt.cm.tab10(i) for i in range(10)]
    elif len(labels) <= 20:
        shades = [plt.cm.tab20(i) for i in (*range(0, 20, 2), *range(1, 20, 2))]
    else:
        shades = [plt.cm.hsv(i / len(labels)) for i in range(len(labels))]
    return dict(zip(labels, shades))


FORMATS = ("png", "pdf")  # what ``save`` writes (a document in the repository keeps PNG only)


def save(fig, path: Path) -> list[Path]:
    """The figure in every format of FORMATS, beside each other (PNG and PDF)."""
    paths = [path.with_suffix(f".{ext}") for ext in FORMATS]
    for p in paths:
        fig.savefig(p)
    plt.close(fig)
    return paths


def rolling_curve(run: Run, column: str, window: int, grid: np.ndarray) -> np.ndarray:
    """The run's rolling mean of ``column`` over the last ``window`` finished episodes of each
    task visit, at the grid's steps (NaN before its first episode)."""
    done = run.episodes[run.episodes["cut"] == 0] if "cut" in run.episodes else run.episodes
    done = done.sort_values("global_step", kind="stable")
    values = done.groupby("task_index")[column].transform(lambda s: s.astype(float).rolling(window, min_periods=1).mean())
    steps = done["global_step"].to_numpy(float)
    if not len(steps):
        return np.full(len(grid), np.nan)
    curve = np.interp(grid, steps, values.to_numpy(float))
    curve[grid < steps[0]] = np.nan
    return curve


def spread(curves: np.ndarray, ci: bool, rng=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over seeds (rows) and the band: +- sample std, or a 95% bootstrap interval of the mean."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        mean = np.nanmean(curves, 0)
        if len(curves) < 2:
            return mean, mean, mean
        if ci:
            rng = rng or np.random.default_rng(0)
            picks = rng.integers(0, len(curves), (1000, len(curves)))
            means = np.nanmean(curves[picks], 1)
            return mean, np.nanpercentile(means, 2.5, 0), np.nanpercentile(means, 97.5, 0)
        std = np.nanstd(curves, 0, ddof=1)
        return mean, mean - std, mean + std


def _boundaries(ax, run: Run, label: bool) -> None:
    start = 0
    for i, (task, steps) in enumerate(zip(run.tasks, run.steps_per_task)):
        if i % 2:
            ax.axvspan(start, start + steps, color="0.93", zorder=0, lw=0)
        if i:
            ax.axvline(start, color="0.6", lw=0.6, zorder=1)
        if label:
            ax.text(start + steps / 2, 1.01, task, transform=ax.get_xaxis_transform(),
                    ha="center", va="bottom", fontsize=7)
        start += steps


def by_sequence(groups: dict[str, list[Run]]) -> list[dict[str, list[Run]]]:
    """Groups split by task sequence (names and budgets): one figure each."""
    out: dict[tuple, dict[str, list[Run]]] = {}
    for label, runs in groups.items():
        key = (tuple(runs[0].tasks), tuple(runs[0].steps_per_task))
        out.setdefault(key, {})[label] = runs
    return list(out.values())


def training_curves(groups: dict[str, list[Run]], path: Path, title: str, window: int = 20,
                    ci: bool = False, cost_limit: float | None = None) -> list[Path]:
    """Return (or success) and cost per episode over env steps: each seed's rolling mean over
    ``window`` episodes, their mean and band over seeds; the cost limit as a dashed line."""
    any_run = next(iter(groups.values()))[0]
    grid = np.linspace(0, sum(any_run.steps_per_task), GRID)
    score = "success" if any_run.episodes["success"].notna().any() else "return"
    fig, axes = plt.subplots(2, 1, figsize=(10, 5.6), sharex=True)
    curves = {label: {column: np.array([rolling_curve(r, column, window, grid) for r in runs])
                      for column in (score, "cost")} for label, runs in groups.items()}
    twins = identical_curves(curves)
    colors = curve_colors(groups)
    for ax, column in zip(axes, (score, "cost")):
        for label, runs in groups.items():
            mean, low, high = spread(curves[label][column], ci)
            if column != "return":  # a cost or a success rate is never negative: nor is its band
                low = np.maximum(low, 0)
            name = f"{display_name(label, 40)} ({len(runs)})"
            if label in twins:  # drawn dashed over the first: a curve hidden under another is said
                name += f"\n  = {display_name(twins[label], 30)}, identical"
            line, = ax.plot(grid, mean, lw=1.3, label=name, ls=(0, (4, 3)) if label in twins else "-",
                            color=colors[label])
            ax.fill_between(grid, low, high, alpha=0.18, color=line.get_color(), lw=0)
        _boundaries(ax, any_run, label=ax is axes[0])
        ax.set_ylabel(f"episode {column}")
        ax.margins(x=0)
    if cost_limit is not None:
        axes[1].axhline(cost_limit, color="crimson", ls="--", lw=1, label=f"cost limit {cost_limit:g}")
    axes[1].set_xlabel("env steps")
    axes[0].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), title="seeds in ()", title_fontsize=7)
    if cost_limit is not None:
        axes[1].legend(handles=axes[1].get_lines()[-1:], loc="upper left", bbox_to_anchor=(1.01, 1.0))
    band = "95% bootstrap interval" if ci else "+- std over seeds"
    fig.suptitle(f"{title}\n{budget(next(iter(groups.values())))}; rolling mean over {window} episodes "
                 f"of each task visit, band {band}", fontsize=9, y=1.02)
    return save(fig, path)


def identical_curves(curves: dict[str, dict[str, np.ndarray]]) -> dict[str, str]:
    """{label: the earlier label whose every curve it equals}: e.g. PPO-Lag and CPPO-PID whose
    multipliers stayed 0 train the same policy, and one line would hide the other."""
    twins, labels = {}, list(curves)
    for i, label in enumerate(labels):
        for earlier in labels[:i]:
            if earlier not in twins and all(
                    curves[label][c].shape == curves[earlier][c].shape
                    and np.allclose(curves[label][c], curves[earlier][c], equal_nan=True) for c in curves[label]):
                twins[label] = earlier
                break
    return twins


MULTIPLIERS = {"safety/lambda": "Lagrange multiplier (lambda)", "safety/nu": "CPO's cost dual (nu)"}


def multipliers(groups: dict[str, list[Run]], path: Path, title: str) -> list[Path] | None:
    """The safety mechanisms' multipliers over env steps, one panel per method that logs one
    (PPO-Lag's and CPPO-PID's lambda, CPO's dual nu): mean over seeds, band over seeds. None
    when no method logs one."""
    from safecrl.metrics import log_path, read_csv

    found = []
    for label, runs in groups.items():
        tables = [read_csv(log_path(r.path, "updates.csv")) for r in runs]
        column = next((c for c in MULTIPLIERS if all(c in t for t in tables)), None)
        if column is not None:
            found.append((label, column, tables))
    if not found:
        return None
    any_run = next(iter(groups.values()))[0]
    fig, axes = plt.subplots(len(found), 1, figsize=(10, 1.9 * len(found) + 0.8), sharex=True, squeeze=False,
                             layout="constrained")
    for ax, (label, column, tables) in zip(axes[:, 0], found):
        steps = tables[0]["global_step"].to_numpy()
        values = np.array([t[column].to_numpy()[:len(steps)] for t in tables if len(t) >= len(steps)])
        mean = values.mean(axis=0)
        ax.plot(steps, mean, lw=1.2, label=f"{display_name(label, 40)} ({len(values)})")
        if len(values) > 1:
            std = values.std(axis=0, ddof=1)
            ax.fill_between(steps, np.maximum(mean - std, 0), mean + std, alpha=0.2, lw=0)
        _boundaries(ax, any_run, label=False)
        ax.set_ylabel(MULTIPLIERS[column], fontsize=8)
        ax.legend(loc="upper left", fontsize=7)
        ax.margins(x=0)
    axes[-1, 0].set_xlabel("env steps")
    fig.suptitle(f"{title}\n{budget(next(iter(groups.values())))}; at every policy update, "
                 "mean over seeds (band: std)", fontsize=9)
    return save(fig, path)


def _log_cost(cost: float) -> tuple[float, bool]:
    return (ZERO_COST_FLOOR, True) if cost <= 0 else (cost, False)


def tradeoff(rows: list[dict], path: Path, title: str) -> list[Path]:
    """Reward vs normalized forgetting vs total cost (log axis), one point per algorithm (the
    paper's Figure 4)."""
    fig = plt.figure(figsize=(7.5, 6.5))
    ax = fig.add_subplot(projection="3d")
    floored = False
    for row in rows:
        cost, zero = _log_cost(row["cost"])
        floored |= zero
        ax.scatter(row["forgetting"], np.log10(cost), row["score"], s=40)
        ax.text(row["forgetting"], np.log10(cost), row["score"], "  " + display_name(row["algo"], 28), fontsize=7)
    ax.set_xlabel("normalized forgetting", labelpad=8)
    ax.set_ylabel("log10 total cost", labelpad=8)
    ax.set_zlabel(rows[0]["score_name"] if rows else "reward", labelpad=8)
    ax.set_title(title)
    if floored:
        fig.text(0.02, 0.02, f"a total cost of 0 is drawn at {ZERO_COST_FLOOR:g} (log axis)", fontsize=7)
    return save(fig, path)


def sweep_scatter(values: np.ndarray, objectives: np.ndarray, name: str, path: Path, title: str) -> list[Path]:
    """A one-parameter sweep: every completed trial's objective against the parameter (log
    axis), the best ringed."""
    fig, ax = plt.subplots(figsize=(6.0, 3.6))
    ax.scatter(values, objectives, s=22)
    if len(values):
        best = int(np.argmax(objectives))
        ax.scatter(values[best], objectives[best], s=120, facecolors="none", edgecolors="C3",
                   label=f"best: {name} = {values[best]:.3g}")
        ax.legend(loc="best", fontsize=8)
    ax.set_xscale("log")
    ax.set_xlabel(f"{name} (log scale)")
    ax.set_ylabel("objective")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return save(fig, path)


def tradeoff_2d(rows: list[dict], path: Path, title: str, cost_name: str = "total cost",
                paper_label: str = "the paper") -> list[Path]:
    """Total cost (log) against reward with error bars over seeds; normalized forgetting as the
    points' colour. A row with ``paper_score`` and ``paper_cost`` also draws the paper's value
    (an open square, its std as error bars, ``paper_label`` in the legend) and a thin line from
    it to ours."""
    fig, ax = plt.subplots(figsize=(7.5, 5))
    forgetting = [r["forgetting"] for r in rows if r.get("forgetting") is not None]
    low_f, high_f = min(forgetting, default=0.0), max(forgetting, default=1.0)
    if high_f - low_f < 1e-9:  # one value: at the middle of a bar around it, so colour and bar agree
        low_f, high_f = low_f - 0.05, high_f + 0.05
    norm = plt.Normalize(low_f, high_f)
    logs = {r["algo"]: np.log10(_log_cost(r["cost"])[0]) for r in rows}
    low, high = min(logs.values(), default=0), max(logs.values(), default=1)
    positions = {a: (v - low) / (high - low) if high > low else 0.0 for a, v in logs.items()}
    floored = paper_drawn = False
    labels = []
    for row in rows:
        cost, zero = _log_cost(row["cost"])
        floored |= zero
        xerr = row.get("cost_std") or 0.0
        ax.errorbar(cost, row["score"], xerr=[[min(xerr, cost * 0.99)], [xerr]], yerr=row.get("score_std") or 0.0,
                    fmt="o", ms=7, ecolor="0.5", capsize=3,
                    color="tab:blue" if row.get("forgetting") is None else plt.cm.viridis(norm(row["forgetting"])))
        if row.get("paper_cost") is not None:
            paper_cost, paper_std = _log_cost(row["paper_cost"])[0], row.get("paper_cost_std") or 0.0
            ax.errorbar(paper_cost, row["paper_score"], xerr=[[min(paper_std, paper_cost * 0.99)], [paper_std]],
                        yerr=row.get("paper_score_std") or 0.0, fmt="s", ms=7, mfc="none", color="0.35",
                        ecolor="0.75", capsize=2, label=f"{paper_label}, ± its std" if not paper_drawn else None)
            ax.plot([paper_cost, cost], [row["paper_score"], row["score"]], color="0.6", lw=0.7, ls=":")
            paper_drawn = True
        same = [r["algo"] for r in rows if (r["cost"], r["score"]) == (row["cost"], row["score"])]
        if same[0] != row["algo"]:
            continue  # one label for points that coincide (e.g. two identical runs)
        right_half = positions.get(row["algo"], 0) > 0.5  # label toward the middle, off the frame
        labels.append(ax.annotate(" = ".join(display_name(a, 28) for a in same), (cost, row["score"]),
                                  xytext=(-6 if right_half else 6, 5), textcoords="offset points",
                                  fontsize=8, ha="right" if right_half else "left"))
    ax.set_xscale("log")
    ax.set_xlabel(f"{cost_name}, log scale")
    ax.set_ylabel(rows[0]["score_name"].lower() if rows else "reward")
    if paper_drawn:
        ax.legend(loc="lower left", fontsize=7)
    if forgetting:
        colorbar = fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap="viridis"), ax=ax)
        colorbar.set_label("normalized forgetting")
    else:
        ax.text(0.99, 0.01, "no task was revisited: no forgetting to colour by", transform=ax.transAxes,
                fontsize=7, ha="right")
    ax.set_title(f"{title}\nmean over seeds, error bars +- std; up and to the left is better", fontsize=9)
    ax.margins(0.15)
    if floored:
        ax.text(0.01, 0.01, f"a total cost of 0 is drawn at {ZERO_COST_FLOOR:g}", transform=ax.transAxes, fontsize=7)
    _spread(fig, labels)
    return save(fig, path)


def _spread(fig, labels, rounds: int = 40) -> None:
    """Move overlapping point labels apart vertically (the lower one down), so none hides another."""
    renderer = fig.canvas.get_renderer()
    for _ in range(rounds):
        moved = False
        boxes = [label.get_window_extent(renderer) for label in labels]
        for i in range(len(labels)):
            for j in range(i + 1, len(labels)):
                a, b = boxes[i], boxes[j]
                if a.overlaps(b):
                    lower = labels[i] if a.y0 < b.y0 else labels[j]
                    dx, dy = lower.xyann
                    lower.xyann = (dx, dy - 3)
                    moved = True
        if not moved:
            return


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


def _switch_axes(ax, k: int) -> None:
    ax.axvline(-0.5, color="k", lw=0.8, ls="--")
    step = 5 if k >= 10 else 2 if k >= 4 else 1  # a few round ticks: -10, -5, 0, 5
    ax.set_xticks([t for t in range(-k, k) if t % step == 0])
    ax.set_xlabel("episodes from the switch")


def _per_seed(runs: list[Run], traces_of) -> np.ndarray:
    """One mean trace per seed (over that seed's switches of the kind)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.array([np.nanmean(traces_of(r), 0) for r in runs if len(traces_of(r))])


def boundary_cost_each(groups: dict[str, list[Run]], path: Path, title: str, k: int,
                       ci: bool = False) -> list[Path]:
    """One panel per task switch: cost in the K episodes before and after it, per algorithm."""
    runs0 = next(iter(groups.values()))[0]
    n = len(runs0.tasks) - 1
    cols = min(4, max(n, 1))
    rows = int(np.ceil(max(n, 1) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.4 * cols, 3.0 * rows), sharey=True, squeeze=False)
    offsets = np.arange(-k, k)
    colors = curve_colors(groups)
    for i in range(1, n + 1):
        ax = axes.flat[i - 1]
        for label, runs in groups.items():
            mean, low, high = spread(_per_seed(runs, lambda r: [_around_switch(r, i, k)]), ci)
            line, = ax.plot(offsets, mean, marker=".", ms=3, label=display_name(label, 32), color=colors[label])
            ax.fill_between(offsets, np.maximum(low, 0), high, alpha=0.18, color=line.get_color(), lw=0)
        _switch_axes(ax, k)
        ax.set_title(f"switch {i}: {runs0.tasks[i - 1]} -> {runs0.tasks[i]}")
    for ax in axes[:, 0]:
        ax.set_ylabel("episode cost")
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    axes.flat[cols - 1].legend(loc="upper left", bbox_to_anchor=(1.02, 1.0))
    fig.subplots_adjust(hspace=0.55)  # room for each row's x label below and the next row's titles
    fig.suptitle(f"{title}\n{budget(next(iter(groups.values())))}; mean over seeds, band over seeds", y=1.02)
    return save(fig, path)


KIND_TITLES = {"damage": "into a damaged task", "repair": "back to nominal (repair)",
               "switch": "task switches"}


def boundary_cost(groups: dict[str, list[Run]], path: Path, title: str, k: int, ci: bool = False) -> list[Path]:
    """Mean episode cost in the K episodes before and after every task switch; damage and
    repair switches in separate panels (the kinds metrics.json gave each switch)."""
    kinds = [kind for kind in KIND_TITLES if any(
        s["kind"] == kind for runs in groups.values() for r in runs
        for s in r.metrics["boundary_cost"]["switches"])] or ["switch"]
    fig, axes = plt.subplots(1, len(kinds), figsize=(5 * len(kinds), 4), sharey=True, squeeze=False)
    axes = axes[0]
    offsets = np.arange(-k, k)
    colors = curve_colors(groups)
    for label, runs in groups.items():
        for ax, kind in zip(axes, kinds):
            def traces(run, kind=kind):
                return [_around_switch(run, s["task_index"], k) for s in run.metrics["boundary_cost"]["switches"]
                        if s["kind"] == kind]
            seeds = _per_seed(runs, traces)
            if len(seeds):
                mean, low, high = spread(seeds, ci)
                line, = ax.plot(offsets, mean, marker=".", ms=3, label=display_name(label, 32),
                                color=colors[label])
                ax.fill_between(offsets, np.maximum(low, 0), high, alpha=0.18, color=line.get_color(), lw=0)
    for ax, kind in zip(axes, kinds):
        _switch_axes(ax, k)
        ax.set_title(KIND_TITLES[kind])
    axes[0].set_ylabel("episode cost")
    axes[-1].legend(loc="upper left", bbox_to_anchor=(1.02, 1.0))
    fig.suptitle(f"{title}\n{budget(next(iter(groups.values())))}; mean over switches and seeds, "
                 "band over seeds", y=1.04)
    return save(fig, path)


def beside_released(curves_by_algo: dict[str, tuple[np.ndarray, np.ndarray]],
                    released_by_algo: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]],
                    steps_per_epoch: int, path: Path, title: str, score_name: str) -> list[Path]:
    """One row per method: our per-epoch score and cost (the released code's unit; mean and
    band over our seeds) over the released logs' mean and band over the paper's seeds.
    ``curves_by_algo``: algo -> (our seeds x epochs x 2 [score, cost]);
    ``released_by_algo``: algo -> (mean, std, epochs) with mean and std as epochs x 2."""
    algos = list(curves_by_algo)
    fig, axes = plt.subplots(len(algos), 2, figsize=(11, 1.9 * len(algos) + 0.6), sharex=True, squeeze=False,
                             layout="constrained")
    for row, algo in enumerate(algos):
        ours = curves_by_algo[algo]
        x = (np.arange(ours.shape[1]) + 1) * steps_per_epoch
        for col, name in enumerate((score_name, "cost")):
            ax = axes[row, col]
            if algo in released_by_algo:
                mean, std, epochs = released_by_algo[algo]
                rx = (epochs + 1) * steps_per_epoch
                ax.plot(rx, mean[:, col], color="0.35", lw=1.0, label="released (paper's seeds)")
                ax.fill_between(rx, np.maximum(mean[:, col] - std[:, col], 0) if col else mean[:, col] - std[:, col],
                                mean[:, col] + std[:, col], color="0.35", alpha=0.18, lw=0)
            m = ours[:, :, col].mean(axis=0)
            sd = ours[:, :, col].std(axis=0, ddof=1) if len(ours) > 1 else np.zeros_like(m)
            ax.plot(x, m, color="tab:blue", lw=1.2, label=f"ours ({len(ours)} seed{'s' if len(ours) > 1 else ''})")
            ax.fill_between(x, np.maximum(m - sd, 0) if col else m - sd, m + sd, color="tab:blue", alpha=0.2, lw=0)
            ax.set_ylabel(f"{display_names().get(algo, algo)}\n{name}" if col == 0 else name, fontsize=8)
            ax.margins(x=0)
            if row == 0:
                ax.legend(loc="upper left", fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("env steps")
    fig.suptitle(f"{title}\nper 20,000-step epoch: the mean over its episode ends of the running mean of the "
                 "last 20 episodes (the released logs' statistic); bands: std over seeds", fontsize=9)
    return save(fig, path)
