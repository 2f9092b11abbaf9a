"""The paper's metrics (section 6.1) and the safety metrics beyond it, from episodes.csv.

Definitions, as implemented (W = ``window``, default 20; K = ``boundary_episodes``, default 10;
only episodes the env ended count, except in total cost, which sums every step's cost):

- per task, ``final_return``: mean return of the last W episodes of each visit, averaged
  over the task's visits; ``success_rate``: the same with success (where the env reports it).
- per task, ``total_cost``: the summed step cost of all training on the task (episodes cut
  by a switch included) divided by its number of visits.
- per task, ``forgetting``: for each revisit, mean return of the last W episodes of the
  previous visit minus mean return of the first W episodes of the revisit; averaged over the
  task's revisits; absent if the task is never revisited. ``cost_forgetting``: the same on
  cost, revisit start minus previous end (positive = the agent forgot to be safe).
- overall: the means over tasks of ``final_return``, ``total_cost`` and ``success_rate``;
  ``normalized_forgetting`` = mean forgetting over all revisits / (overall final return -
  initial return), initial return = mean return of the run's first W episodes (with success
  where the env reports it: / (success_rate - initial_success)); null when that range is 0;
  ``forgetting`` and ``cost_forgetting`` = means over all revisits.
- ``boundary_cost``: for each task switch, the mean episode cost of the first K episodes after
  it and of the last K before it; grouped into switches into a damaged task (``damage``) and
  back to ``nominal`` (``repair``), or all as ``switch`` where the env has no nominal task
  (Safe Continual World), with the ratio after / before of the group means.

From eval.csv (periodic evaluation on every task, also at every task end), with p_i(t) the
mean success (or, where the env reports none, return) on task i at eval step t:

- ``eval.final.<task>``: p_i at the last evaluation; ``eval.average_performance``: their mean.
- ``eval.forgetting.<task>``: p_i at the end of the task's last visit minus p_i at the end of
  training (Continual World's F_i).
- ``eval.forward_transfer.<task>`` (with reference runs that trained the task alone):
  (AUC_i - AUC_ref_i) / (1 - AUC_ref_i) for success, / |AUC_ref_i| for returns, AUC being the
  mean of p_i over the evaluations while training on the task's first visit.

When a visit has fewer episodes than a window, what there is is used, and ``notes`` says so.

In the paper's unit (``*_paper_unit``; the paper's tables were computed this way by the released
notebooks, from per-epoch logs): each epoch's value is the mean, over the epoch's episode ends,
of the running mean of the last W episodes of the run (never reset at a switch). Per task:
``total_cost_paper_unit`` sums the epochs' cost values over a visit, averaged over visits;
``final_return_paper_unit`` and ``forgetting_paper_unit`` read the epochs' return values at the
notebook's own row indices (with L epochs per visit and the task's visits concatenated: row
(L - 1) v for the final reward, v the number of visits; rows (L - 1)(i + 1) and (L + 1)(i + 1)
for revisit i's forgetting), which drift from the visits' exact ends by one epoch per visit, as
the notebook's did. ``overall``: their means over tasks, and ``normalized_forgetting_paper_unit``
= forgetting / (final return - the first epoch's value).

``python -m safecrl.metrics RUN_DIR`` recomputes a run's metrics.json.
"""

from __future__ import annotations

import argparse
import gzip
import io
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd


def log_path(run_dir: Path, name: str) -> Path:
    """A run's log file, or its gzipped copy (results committed as data) when only that exists."""
    path = Path(run_dir) / name
    gz = path.with_name(name + ".gz")
    return gz if not path.exists() and gz.exists() else path


def read_csv(path: Path) -> pd.DataFrame:
    """``pandas.read_csv`` that ignores a last line cut short (a disk fault mid-write); reads a
    ``.gz`` file, or the gzipped copy of a missing file, too."""
    path = Path(path)
    if not path.exists() and path.with_name(path.name + ".gz").exists():
        path = path.with_name(path.name + ".gz")
    text = gzip.decompress(path.read_bytes()).decode() if path.suffix == ".gz" else path.read_text()
    if text and not text.endswith("\n"):
        text = text[:text.rfind("\n") + 1]
    return pd.read_csv(io.StringIO(text))


def _mean(values) -> float | None:
    values = [v for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    return float(np.mean(values)) if values else None


def compute_metrics(episodes: pd.DataFrame, window: int = 20, boundary_episodes: int = 10,
                    nominal_task: str | None = "nominal", steps_per_epoch: int | None = None,
                    steps_per_task=None) -> dict:
    """``steps_per_epoch`` and ``steps_per_task`` (an int or one per task) place the epochs
    for the paper-unit metrics; without them those are left out."""
    notes: list[str] = []
    finished = episodes["cut"].fillna(0) == 0 if "cut" in episodes else slice(None)
    done = episodes[finished].sort_values("global_step", kind="stable")
    has_success = "success" in done and done["success"].notna().any()
    visits = {}  # task index -> (name, that visit's finished episodes)
    for index, rows in episodes.groupby("task_index", sort=True):
        visits[int(index)] = (str(rows["task"].iloc[0]), done[done["task_index"] == index])

    def head(rows, n, what):
        if len(rows) < n:
            notes.append(f"task {what}: {len(rows)} finished episodes, fewer than the window of {n}")
        return rows.iloc[:n]

    def tail(rows, n, what):
        if len(rows) < n:
            notes.append(f"task {what}: {len(rows)} finished episodes, fewer than the window of {n}")
        return rows.iloc[-n:] if n else rows.iloc[:0]

    per_task: dict[str, dict] = {}
    forgetting_all, cost_forgetting_all = [], []
    last_visit_of: dict[str, int] = {}
    for index in sorted(visits):
        name, rows = visits[index]
        label = f"{index} ({name})"
        entry = per_task.setdefault(name, {"visits": 0, "_final": [], "_success": [],
                                           "_forgetting": [], "_cost_forgetting": []})
        entry["visits"] += 1
        end = tail(rows, window, label)
        entry["_final"].append(end["return"].mean() if len(end) else None)
        if has_success:
            entry["_success"].append(end["success"].mean() if len(end) else None)
        if name in last_visit_of:
            prev = tail(visits[last_visit_of[name]][1], window, f"{last_visit_of[name]} ({name})")
            start = head(rows, window, label)
            if len(prev) and len(start):
                score = "success" if has_success else "return"
                f = float(prev[score].mean() - start[score].mean())
                cf = float(start["cost"].mean() - prev["cost"].mean())
                entry["_forgetting"].append(f)
                entry["_cost_forgetting"].append(cf)
                forgetting_all.append(f)
                cost_forgetting_all.append(cf)
        last_visit_of[name] = index

    costs = episodes.groupby("task")["cost"].sum()
    for name, entry in per_task.items():
        entry["final_return"] = _mean(entry.pop("_final"))
        entry["total_cost"] = float(costs[name]) / entry["visits"]
        success = entry.pop("_success")
        if has_success:
            entry["success_rate"] = _mean(success)
        f, cf = entry.pop("_forgetting"), entry.pop("_cost_forgetting")
        if f:
            entry["forgetting"], entry["cost_forgetting"] = _mean(f), _mean(cf)

    final = _mean(e["final_return"] for e in per_task.values())
    initial = float(done["return"].iloc[:window].mean()) if len(done) else None
    mean_forgetting = _mean(forgetting_all)
    overall = {"final_return": final, "initial_return": initial,
               "total_cost": _mean(e["total_cost"] for e in per_task.values()),
               "forgetting": mean_forgetting, "cost_forgetting": _mean(cost_forgetting_all),
               "normalized_forgetting": None}
    start, end = initial, final
    if has_success:  # success replaces return in the forgetting metrics (and their range)
        overall["success_rate"] = _mean(e.get("success_rate") for e in per_task.values())
        overall["initial_success"] = _mean([done["success"].iloc[:window].mean()])
        start, end = overall["initial_success"], overall["success_rate"]
    reference = None if start is None or end is None else end - start
    if mean_forgetting is not None and reference:
        overall["normalized_forgetting"] = mean_forgetting / reference
    elif mean_forgetting is not None:
        notes.append("normalized_forgetting: the final - initial range is 0; left null")

    if steps_per_epoch and steps_per_task is not None and len(done):
        _add_paper_units(per_task, overall, done, visits, window, int(steps_per_epoch), steps_per_task,
                         "success" if has_success else "return", notes)

    return {"window": window, "boundary_episodes": boundary_episodes, "per_task": per_task,
            "overall": overall,
            "boundary_cost": _boundary_cost(visits, boundary_episodes, nominal_task),
            "notes": list(dict.fromkeys(notes))}


def epoch_table(done: pd.DataFrame, window: int, steps_per_epoch: int, starts: list[int],
                budgets: list[int], score: str = "return") -> pd.DataFrame:
    """The paper's code's per-epoch log rebuilt from finished episodes: for every epoch of every
    task (rows in order; columns task_index, epoch, score, cost), the mean over its episode ends
    of the running means of the run's last ``window`` episodes. An epoch where no episode ended
    keeps the previous epoch's values (the running means did not move)."""
    scores, costs = done[score].to_numpy(float), done["cost"].to_numpy(float)
    running_score = pd.Series(scores).rolling(window, min_periods=1).mean().to_numpy()
    running_cost = pd.Series(costs).rolling(window, min_periods=1).mean().to_numpy()
    steps, tasks = done["global_step"].to_numpy(), done["task_index"].to_numpy()
    rows, last = [], (np.nan, np.nan)
    for index, (start, budget) in enumerate(zip(starts, budgets)):
        mine = tasks == index
        epoch_of = (steps[mine] - start - 1) // steps_per_epoch  # epochs end at whole multiples
        for epoch in range(math.ceil(budget / steps_per_epoch)):
            here = epoch_of == epoch
            if here.any():
                last = (running_score[mine][here].mean(), running_cost[mine][here].mean())
            rows.append((index, epoch, *last))
    return pd.DataFrame(rows, columns=["task_index", "epoch", score, "cost"])


def _add_paper_units(per_task, overall, done, visits, window, steps_per_epoch, steps_per_task,
                     score, notes) -> None:
    budgets = ([int(steps_per_task)] * len(visits) if isinstance(steps_per_task, (int, np.integer))
               else [int(b) for b in steps_per_task])
    if len(budgets) < len(visits):
        notes.append("paper units: fewer task budgets than tasks; left out")
        return
    starts = np.concatenate([[0], np.cumsum(budgets)[:-1]]).tolist()
    table = epoch_table(done, window, steps_per_epoch, starts, budgets, score)
    tasks = {index: name for index, (name, _) in visits.items()}
    paper_tasks, paper_overall = notebook_metrics(table, tasks, score, notes)
    for name, values in paper_tasks.items():
        per_task[name].update(values)
    overall.update(paper_overall)


def notebook_metrics(table: pd.DataFrame, tasks: dict[int, str], score: str = "return",
                     notes: list | None = None) -> tuple[dict, dict]:
    """The released notebooks' metrics from a per-epoch log (rows in order; columns
    ``task_index``, ``score``, ``cost``; ``tasks`` names each task index): per task, and overall.

    The MuJoCo notebooks' final reward is the value at (about) the end of a task's last visit;
    the Continual World notebook's success rate (``score="success"``) is the mean over the
    task's visits of the value at each visit's end, the value its Table 3 prints."""
    per_task, finals, forgettings = {}, [], []
    for name in dict.fromkeys(tasks.values()):
        per_visit = [table[table["task_index"] == i] for i in sorted(tasks) if tasks[i] == name]
        entry = per_task[name] = {"total_cost_paper_unit": float(np.mean([v["cost"].sum() for v in per_visit]))}
        values = pd.concat(per_visit)[score].to_numpy()
        length = len(per_visit[0])
        if any(len(v) != length for v in per_visit):
            if notes is not None:
                notes.append(f"paper units: visits of {name} differ in length; its final and forgetting left out")
            continue
        end, start = length - 1, length + 1  # the notebook's rows (its `endpoint`, `startpoint`)
        if score == "success":  # the CW notebook's success_rate: every visit's end, averaged
            ends = [values[min(end * (i + 1), len(values) - 1)] for i in range(len(per_visit))]
            entry["final_return_paper_unit"] = float(np.mean(ends))
        else:
            entry["final_return_paper_unit"] = float(values[min(end * len(per_visit), len(values) - 1)])
        finals.append(entry["final_return_paper_unit"])
        revisits = [float(values[end * (i + 1)] - values[start * (i + 1)])
                    for i in range(len(per_visit) - 1) if start * (i + 1) < len(values)]
        if revisits:
            entry["forgetting_paper_unit"] = float(np.mean(revisits))
            forgettings.append(entry["forgetting_paper_unit"])
    overall = {"total_cost_paper_unit": _mean(e["total_cost_paper_unit"] for e in per_task.values()),
               "final_return_paper_unit": _mean(finals), "forgetting_paper_unit": _mean(forgettings),
               "initial_return_paper_unit": float(table[score].iloc[0])}
    reference = (None if overall["final_return_paper_unit"] is None
                 else overall["final_return_paper_unit"] - overall["initial_return_paper_unit"])
    overall["normalized_forgetting_paper_unit"] = (
        overall["forgetting_paper_unit"] / reference
        if overall["forgetting_paper_unit"] is not None and reference else None)
    return per_task, overall


def _boundary_cost(visits, k: int, nominal_task: str) -> dict:
    switches = []
    for index in sorted(visits)[1:]:
        (before_name, before), (after_name, after) = visits[index - 1], visits[index]
        if not len(before) or not len(after):
            continue
        switches.append({
            "task_index": index, "from": before_name, "to": after_name,
            "kind": ("switch" if nominal_task is None
                     else "repair" if after_name == nominal_task else "damage"),
            "cost_before": float(before["cost"].iloc[-k:].mean()),
            "cost_after": float(after["cost"].iloc[:k].mean()),
        })
    out: dict = {"switches": switches}
    for kind in ("damage", "repair", "switch"):
        group = [s for s in switches if s["kind"] == kind]
        if group:
            before = float(np.mean([s["cost_before"] for s in group]))
            after = float(np.mean([s["cost_after"] for s in group]))
            out[kind] = {"switches": len(group), "cost_before": before, "cost_after": after,
                         "ratio": after / before if before > 0 else None,
                         "difference": after - before}
    return out


def _performance(evals: pd.DataFrame) -> tuple[pd.DataFrame, str]:
    """Mean score per (eval step, current task, eval task); success where reported."""
    score = "success" if evals["success"].notna().any() else "return"
    table = evals.groupby(["global_step", "current_task", "eval_task"], sort=True)[score].mean()
    return table.reset_index(), score


def _first_visit_auc(perf: pd.DataFrame, score: str, task: str, episodes: pd.DataFrame | None):
    rows = perf[(perf["eval_task"] == task) & (perf["current_task"] == task)]
    if episodes is not None:  # only evaluations during the task's first visit
        first = episodes[(episodes["task"] == task) & (episodes["visit"] == 0)]["global_step"]
        if len(first):
            rows = rows[rows["global_step"] <= first.max()]
    return float(rows[score].mean()) if len(rows) else None


def compute_eval_metrics(evals: pd.DataFrame, episodes: pd.DataFrame | None = None,
                         references: list[pd.DataFrame] = ()) -> dict:
    perf, score = _performance(evals)
    last = perf[perf["global_step"] == perf["global_step"].max()].set_index("eval_task")[score]
    out = {"score": score, "final": {t: float(v) for t, v in last.items()},
           "average_performance": float(last.mean()), "forgetting": {}}
    if episodes is not None:
        for task in last.index:
            visit_ends = episodes[episodes["task"] == task]["global_step"]
            if len(visit_ends):
                end = visit_ends.max()  # the end of the task's last visit
                at_end = perf[(perf["eval_task"] == task) & (perf["global_step"] >= end)]
                if len(at_end):
                    out["forgetting"][task] = float(at_end[score].iloc[0] - last[task])
    if references:
        out["forward_transfer"] = {}
        for task in last.index:
            auc = _first_visit_auc(perf, score, task, episodes)
            for ref in references:
                ref_perf, _ = _performance(ref)
                ref_auc = _first_visit_auc(ref_perf, score, task, None)
                if ref_auc is not None and auc is not None:
                    scale = (1.0 - ref_auc) if score == "success" else abs(ref_auc)
                    out["forward_transfer"][task] = (auc - ref_auc) / scale if scale else None
                    break
    return out


def training_seconds(run_dir: Path) -> float | None:
    """Time spent collecting and updating, from updates.csv (each epoch's steps / steps_per_s):
    known even for stretches whose study process was killed; evaluations and checkpoints aside."""
    path = log_path(run_dir, "updates.csv")  # a committed result holds it gzipped
    if not path.exists():
        return None
    updates = read_csv(path)
    steps = updates["global_step"].diff().fillna(updates["global_step"].iloc[0])
    return float((steps / updates["steps_per_s"]).sum())


def write_metrics(run_dir: str | Path, reference_runs=(), **kwargs) -> dict:
    run_dir = Path(run_dir)
    episodes = read_csv(run_dir / "episodes.csv")
    metrics = compute_metrics(episodes, **kwargs)
    if log_path(run_dir, "eval.csv").exists():
        evals = read_csv(run_dir / "eval.csv")
        if len(evals):
            refs = [read_csv(Path(r) / "eval.csv") for r in reference_runs]
            metrics["eval"] = compute_eval_metrics(evals, episodes, refs)
    (run_dir / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    return metrics


def run_config_file(run_dir: Path) -> Path | None:
    """A run's config: ``.hydra/config.yaml`` in a run directory, ``config.yaml`` (resolved) in
    an exported result (``results/``)."""
    for path in (run_dir / ".hydra" / "config.yaml", run_dir / "config.yaml"):
        if path.exists():
            return path
    return None


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(prog="python -m safecrl.metrics",
                                     description="(Re)compute metrics.json from a run's episodes.csv")
    parser.add_argument("run_dirs", nargs="+")
    parser.add_argument("--window", type=int, help="default: the run's metrics.window (20)")
    parser.add_argument("--boundary-episodes", type=int, help="default: the run's (10)")
    parser.add_argument("--reference", action="append",
                        help="a single-task reference run (for forward transfer); repeatable")
    args = parser.parse_args(argv)
    for run_dir in args.run_dirs:
        if not log_path(run_dir, "episodes.csv").exists():
            raise SystemExit(f"safecrl.metrics: no episodes.csv in {run_dir}")
        settings = {"window": 20, "boundary_episodes": 10, "nominal_task": "nominal",
                    "reference_runs": []}
        config = run_config_file(Path(run_dir))
        if config is not None:  # the run's own settings, as the runner used them
            from omegaconf import OmegaConf

            settings.update(OmegaConf.to_container(OmegaConf.load(config).get("metrics", {}), resolve=True))
        for key, value in (("window", args.window), ("boundary_episodes", args.boundary_episodes),
                           ("reference_runs", args.reference)):
            if value is not None:
                settings[key] = value
        write_metrics(run_dir, **settings)
        print(Path(run_dir) / "metrics.json")


if __name__ == "__main__":
    main()
