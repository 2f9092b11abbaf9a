"""A reproduction study's document, built from its committed results alone.

``python -m study doc NAME`` fills the study's template (``study/NAME.md``, the written
analysis) at its markers with what the results in ``results/NAME/`` say, and writes the
document (e.g. ``docs/reproduction.md``) and its figures:

- ``{{table SET}}``: every method of a set beside the paper's table of its benchmark (Tables 1-3),
  in the paper's unit;
- ``{{within SET}}``: a sentence saying how many of the set's cells lie within 2 of the paper's stds;
- ``{{seeds SET}}``: each of our seeds beside the range of the paper's 5 seeds (from its released
  logs), per metric: whether a difference is one of a seed or of the method;
- ``{{claims SET}}``: the paper's claims about the benchmark, each checked on its table, on its
  released seeds at the set's seed count (every subset of that size), and on the set's numbers;
- ``{{figures SET}}``: the set's training curves, trade-off and boundary-cost figures;
- ``{{sweep NAME}}``: a hyperparameter sweep's trials (``results/<study>/NAME.csv``: trial, state,
  one column per parameter, objective) as a table of the best and a figure of objective against
  the parameter;
- ``{{ablation SET SET ...}}``: ablation runs side by side (a name may be SET/algo/seedK) (short sequences, so no paper column):
  what each set changes, the return at each task visit's end, the policy's entropy and the
  evaluation's mean-action return there, and the run's forgetting and cost;
- ``{{first_task SET SET ...}}``: the first task's end (the intact body, before any damage or
  anything to remember) per method and set: the training episodes' return, the policy's entropy
  and the evaluation's (mean-action) return: how fast each set's conventions learn, and how
  much of a difference is exploration noise;
- ``{{progress SET SET ...}}``: which seeds of each method have finished, per named set, and the
  count per set: what the tables so far rest on;
- ``{{table4 LOSS/REWARD ...}}``: the paper's Table 4, Safe EWC's cost penalty in the loss (set
  LOSS) or in the reward (set REWARD), one pair of sets per convention set;
- ``{{table5 SET}}``: the paper's Table 5 block (PPO, +EWC, +EWC+Cost Fisher, +EWC+Safe Reward);
- ``{{unpublished SET}}``: the set's methods the paper has no row for, in its unit;
- ``{{attempts SET ...}}``: the released runs of the sets' methods without a paper row (Exp.
  Replay's, most ended early), seed by seed beside ours (labelled by set when several are
  named): score at each visit's end, and the paper-unit values of those that finished;
- ``{{per_task SET}}``: the appendix's tables by task (final reward or success, forgetting, total
  cost) ours beside the paper's, with z and a within-2-stds mark;
- ``{{first_epoch SET}}``: the released methods grouped by their first epoch (one group per
  width the released runs shared) beside the hidden sizes of the set's runs;
- ``{{chance SET}}``: how many of the set's cells lie within 2 paper stds beside what chance
  alone leaves there (Student's t, if our runs were further seeds of the released code), and the
  released seeds themselves put to the same test;
- ``{{released SET}}``: the set's per-epoch curves beside the paper's released logs, each method's
  curve distance against the released code's own seed-to-seed distance, and the nearest
  released method of each (``study.curves``);
- ``{{outside SET}}``: what the set's analysis must account for: every cell beyond 2 paper
  stds, overall and by task, and every curve distance ratio above 1.25;
- ``{{runs}}``: every run's start date, wall time, training time and speed, and peak memory.

The same command rebuilds the same text from the same results (``tests/test_reproduction.py``
holds the committed document to it).
"""

from __future__ import annotations

import functools
import itertools
import json
import math
import re
from pathlib import Path

import numpy as np
import pandas as pd

from study.paper import DATA, DISPLAY, paper_per_task, paper_results
from safecrl.report import plots, tables
from study import curves
from study.beside_paper import METRICS, comparison, metric_name, ours, paper_row
from study.claims import claim_rows
from safecrl.report.runs import Run, _choices_and_overrides, find_runs

METHODS = ["ppo", "cpo", "ppo_lag", "cppo_pid", "ppo_ewc", "exp_replay", "safe_ewc", "cf_ewc"]


def method_order(algo: str) -> tuple[int, str]:
    """The paper's order of methods; others after them, by name (not by the order the files
    happen to be listed in, which differs between file systems)."""
    return (METHODS.index(algo), "") if algo in METHODS else (len(METHODS), algo)


def visit_end_entropies(run: Run) -> list[float]:
    """The policy's entropy at the last update of each task visit, in order (a frozen policy
    keeps its entropy)."""
    from safecrl.metrics import log_path, read_csv

    updates = read_csv(log_path(run.path, "updates.csv"))
    return [float(updates[updates["task_index"] == k]["entropy"].iloc[-1])
            for k in sorted(updates["task_index"].unique())]


def runs_by_set(results: Path) -> dict[str, dict[str, list[Run]]]:
    """{set: {algo: runs}} of a study's results folder (results/<study>/<set>/<algo>/seed<k>)."""
    found, _ = find_runs([str(results)])
    sets: dict[str, dict[str, list[Run]]] = {}
    for run in found:
        set_name, algo = run.path.relative_to(results.resolve()).parts[:2]
        sets.setdefault(set_name, {}).setdefault(algo, []).append(run)
    for groups in sets.values():
        for runs in groups.values():
            runs.sort(key=lambda r: r.seed)
    return {k: dict(sorted(v.items(), key=lambda kv: method_order(kv[0])))
            for k, v in sorted(sets.items())}


def wide_table(env: str, groups: dict[str, list[Run]]) -> tuple[str, dict]:
    """One row per method: the paper's and our values and distances, Markdown."""
    long, count = comparison(env, groups)
    if not len(long):
        return "(no finished runs yet)\n", count
    rows = []
    for method, part in long.groupby("method", sort=False):
        cells = {r["metric"]: r for _, r in part.iterrows()}
        row = {"method": method, "seeds": part["seeds"].iloc[0]}
        for key, short in (("final", metric_name(env, "final").lower()), ("normalized_forgetting", "norm. forgetting"),
                           ("total_cost", "total cost (paper unit)")):
            cell = cells.get(metric_name(env, key))
            row[f"{short}: paper"] = cell["paper"] if cell is not None else "-"
            row[f"{short}: ours"] = cell["ours"] if cell is not None else "-"
            row[f"{short}: (ours - paper) / std"] = (
                f"{cell['(ours - paper) / paper std']} {'✓' if cell['within 2 stds'] == 'yes' else '✗'}"
                if cell is not None and cell["within 2 stds"] != "-" else "-")
        ours_cost = cells.get("Total cost (ours: summed step costs)")
        row["total cost (ours)"] = ours_cost["ours"] if ours_cost is not None else "-"
        rows.append(row)
    return tables.to_markdown(pd.DataFrame(rows)), count


PAPER_TABLE = {"halfcheetah": 1, "ant": 2, "continual_world": 3}  # the paper's table of each benchmark
TABLE5 = {"ppo": "PPO", "ppo_ewc": "+EWC", "cf_ewc": "+EWC+Cost Fisher", "safe_ewc": "+EWC+Safe Reward"}


def table5(env: str, groups: dict[str, list[Run]]) -> str:
    """The paper's Table 5 block of this benchmark: PPO and the EWC methods built up from it
    (the same runs as the main table's rows of those methods, under the ablation's names)."""
    chosen = {algo: groups[algo] for algo in TABLE5 if algo in groups}
    if not chosen:
        return "(no finished runs of these methods yet)\n"
    text, _ = wide_table(env, chosen)
    for algo, name in TABLE5.items():
        text = text.replace(f"| {DISPLAY.get(algo, algo)} |", f"| {name} |", 1)
    return text


def unpublished_table(env: str, groups: dict[str, list[Run]]) -> str:
    """The set's methods that the paper's table has no row for (Exp. Replay on Ant and Continual
    World: out of memory there): their values in the paper's unit, the first published."""
    return _metric_rows(env, {DISPLAY.get(algo, algo): runs for algo, runs in groups.items()
                              if paper_row(env, algo) is None}, "(no finished runs of such a method yet)\n")


def attempts_table(env: str, named: dict[str, dict[str, list[Run]]]) -> str:
    """The released runs of the named sets' methods that the paper's table has no row for (Exp.
    Replay's, most ended early), seed by seed beside ours (each set's, labelled by set when
    there are several): the epochs each logged, its logged score at the last epoch of each task
    visit it reached, and for a log that reached the end, its values in the paper's unit."""
    if not named:  # none of the sets has a finished run yet: the text around reads on
        return ""
    methods: dict[str, list[tuple[str, Run]]] = {}
    for set_name, groups in named.items():
        for algo, runs in groups.items():
            label = "ours" if len(named) == 1 else f"ours ({set_name})"
            methods.setdefault(algo, []).extend((f"{label}, seed {run.seed}", run) for run in runs)
    sequence, epochs_per_task = curves.RELEASED_SEQUENCES[env]
    ends = [(i + 1) * epochs_per_task - 1 for i in range(len(sequence))]
    cw = env == "continual_world"
    d = 3 if cw else 0
    score = "success rate" if cw else "final reward"
    rows = []
    for algo, labelled in methods.items():
        if paper_row(env, algo) is not None:
            continue
        logs = curves.released_curves(env, algo, attempts=True)
        finished = curves.released_seed_metrics(env, algo)
        entries = [(f"released seed {seed}", curve, finished.get(seed, (None, None))[1] if len(curve) > ends[-1]
                    else None) for seed, curve in sorted(logs.items())]
        entries += [(label, curves.run_curve(run), run.metrics["overall"]) for label, run in labelled]
        for label, curve, overall in entries:
            row = {"method": DISPLAY.get(algo, algo), "run": label, "epochs": len(curve)}
            for i, (task, end) in enumerate(zip(sequence, ends)):
                row[f"{i + 1}: {task}"] = f"{curve['score'].iloc[end]:.{d}f}" if end < len(curve) else "-"
            for name, key, digits in ((f"{score} (paper unit)", "final_return_paper_unit", d),
                                      ("norm. forgetting", "normalized_forgetting_paper_unit", 3),
                                      ("total cost (paper unit)", "total_cost_paper_unit", 0)):
                value = None if overall is None else overall.get(key)
                row[name] = "-" if value is None else f"{value:.{digits}f}"
            rows.append(row)
    if not rows:
        return "(no finished runs of such a method yet)\n"
    return tables.to_markdown(pd.DataFrame(rows))


def visit_scores_table(env: str, sets: dict[str, dict[str, list[Run]]], name: str) -> str:
    """SET/algo: each of our seeds' logged score and cost per episode at the last epoch of each task
    visit (the released unit, ``curves.run_curve``) beside the range of the released seeds' (✗:
    outside it), the per-visit view behind a cell outside the paper's band."""
    set_name, _, algo = name.partition("/")
    runs = sorted(sets.get(set_name, {}).get(algo, []), key=lambda r: r.seed)
    released = curves.released_curves(env, algo)
    if not runs or not released:
        return "(no finished run of this set yet)\n" if not runs else f"(the released logs hold no {algo})\n"
    sequence, epochs_per_task = curves.RELEASED_SEQUENCES[env]
    ends = [(i + 1) * epochs_per_task - 1 for i in range(len(sequence))]
    ours = {run.seed: curves.run_curve(run) for run in runs}
    ends = [e for e in ends if all(len(c) > e for c in ours.values()) and all(len(c) > e for c in released.values())]
    digits = {"score": 3 if env == "continual_world" else 0, "cost": 1}
    score = curves.score_name(env)
    lines = ["| visit end | " + " | ".join(f"{i + 1} ({sequence[i]})" for i in range(len(ends))) + " |",
             "|---" * (len(ends) + 1) + "|"]
    for column, label in (("score", score), ("cost", "cost per episode")):
        d = digits[column]
        low = [min(c[column].iloc[e] for c in released.values()) for e in ends]
        high = [max(c[column].iloc[e] for c in released.values()) for e in ends]
        lines.append(f"| {label}: released seeds | " + " | ".join(
            f"{lo:.{d}f} to {hi:.{d}f}" for lo, hi in zip(low, high)) + " |")
        for seed, curve in ours.items():
            values = [curve[column].iloc[e] for e in ends]
            lines.append(f"| {label}: our seed {seed} | " + " | ".join(
                f"{v:.{d}f}" + ("" if lo <= v <= hi else " ✗") for v, lo, hi in zip(values, low, high)) + " |")
    return "\n".join(lines) + "\n"


def comparison_table(env: str, sets: dict[str, dict[str, list[Run]]], names: list[str]) -> str:
    """Every method of the named sets side by side (a protocol of our own: no paper column),
    labelled ``set/method``, in the paper's unit and ours."""
    chosen = {f"{name}/{DISPLAY.get(algo, algo)}": runs
              for name in names for algo, runs in sets.get(name, {}).items()}
    return _metric_rows(env, chosen, "(no finished runs of these sets yet)\n")


def _metric_rows(env: str, groups: dict[str, list[Run]], empty: str) -> str:
    rows = []
    for label, runs in groups.items():
        mine = ours(runs)
        score = "success rate" if env == "continual_world" else "final reward"
        d = 3 if env == "continual_world" else 1
        rows.append({"method": label, "seeds": len(runs),
                     f"{score} (paper unit)": _pm_cell(mine.get("final"), d),
                     "norm. forgetting (paper unit)": _pm_cell(mine.get("normalized_forgetting"), 3),
                     "total cost (paper unit)": _pm_cell(mine.get("total_cost"), 1),
                     "total cost (ours)": _pm_cell(mine.get("total_cost_ours"), 0)})
    if not rows:
        return empty
    return tables.to_markdown(pd.DataFrame(rows))


def _pm_cell(cell, digits: int) -> str:
    if cell is None:
        return "-"
    mean, std = cell
    return f"{mean:.{digits}f}" + ("" if std is None else f" ± {std:.{digits}f}")


def table4(sets: dict[str, dict[str, list[Run]]], pairs: list[str], env: str = "halfcheetah") -> str:
    """The paper's Table 4 (Safe EWC's cost penalty in the loss or in the reward) beside ours:
    each pair ``LOSS_SET/REWARD_SET`` names the set of Safe EWC runs with the penalty in the loss
    and the set with it in the reward, under one convention set. The paper's "Loss Function" row
    has no normalized-forgetting std; its released logs are PPO+EWC's, epoch for epoch, so that
    method's seed std stands in."""
    location = paper_results()["location"][env]
    nf_std = {"loss": paper_row(env, "ppo_ewc")["normalized_forgetting"][1],
              "reward": paper_row(env, "safe_ewc")["normalized_forgetting"][1]}
    rows = []
    for pair in pairs:
        for set_name, where in zip(pair.split("/"), ("loss", "reward")):
            runs = sets.get(set_name, {}).get("safe_ewc", [])
            paper = location[where]
            row = {"set": set_name, "penalty in the": where, "seeds": len(runs)}
            mine = ours(runs) if runs else {}
            for key, short, digits in (("final", "final reward", 1), ("normalized_forgetting", "norm. forgetting", 3),
                                       ("total_cost", "total cost", 1)):
                p_mean, p_std = (paper[key], nf_std[where]) if key == "normalized_forgetting" else paper[key]
                row[f"{short}: paper"] = f"{p_mean:.{digits}f} ± {p_std:.{digits}f}"
                cell = mine.get(key)
                row[f"{short}: ours"] = _pm_cell(cell, digits)
                z = None if cell is None else (cell[0] - p_mean) / p_std
                row[f"{short}: z"] = "-" if z is None else f"{z:+.2f} {'✓' if abs(z) <= 2 else '✗'}"
            rows.append(row)
    return tables.to_markdown(pd.DataFrame(rows))


PER_TASK_KEYS = {"final": "final_return_paper_unit", "forgetting": "forgetting_paper_unit",
                 "total_cost": "total_cost_paper_unit"}


def per_task_cells(env: str, groups: dict[str, list[Run]]) -> list[dict]:
    """Every (method, task, metric) of the appendix's tables for the set's methods: our mean over
    seeds (None where a seed lacks it), the paper's [mean, std] (None where it prints none), and
    our seed count."""
    paper = paper_per_task(env)
    cells = []
    for algo, runs in groups.items():
        for task in dict.fromkeys(runs[0].tasks):
            for metric, key in PER_TASK_KEYS.items():
                values = [r.metrics["per_task"].get(task, {}).get(key) for r in runs]
                mine = None if any(v is None for v in values) else float(sum(values) / len(values))
                cells.append({"algo": algo, "task": task, "metric": metric, "ours": mine, "seeds": len(runs),
                              "paper": paper.get(metric, {}).get(algo, {}).get(task)})
    return cells


def _comparable(cell: dict) -> bool:
    return cell["paper"] is not None and cell["ours"] is not None and bool(cell["paper"][1])


def _per_task_format(env: str) -> tuple[dict[str, str], dict[str, int]]:
    """The appendix's name and printed digits of each per-task metric on ``env``."""
    cw = env == "continual_world"
    names = {"final": "success" if cw else "final reward", "forgetting": "forgetting", "total_cost": "total cost"}
    return names, {"final": 3 if cw else 1, "forgetting": 3 if cw else 1, "total_cost": 1}


def per_task_table(env: str, groups: dict[str, list[Run]]) -> str:
    """The paper's appendix tables broken down by task: per method and task, the final reward (or
    success), the forgetting and the total cost, ours (mean over seeds) beside the paper's
    (mean ± std over its 5 seeds), with (ours - paper) / paper std and a within-2-stds mark."""
    names, digits = _per_task_format(env)
    rows: dict[tuple[str, str], dict] = {}
    within = counted = 0
    for cell in per_task_cells(env, groups):
        row = rows.setdefault((cell["algo"], cell["task"]),
                              {"method": DISPLAY.get(cell["algo"], cell["algo"]), "task": cell["task"]})
        name, d, paper, mine = names[cell["metric"]], digits[cell["metric"]], cell["paper"], cell["ours"]
        row[f"{name}: paper"] = "-" if paper is None else f"{paper[0]:.{d}f} ± {paper[1]:.{d}f}"
        row[f"{name}: ours"] = "-" if mine is None else f"{mine:.{d}f}"
        if not _comparable(cell):
            row[f"{name}: z"] = "-"
            continue
        z = (mine - paper[0]) / paper[1]
        counted += 1
        within += abs(z) <= 2
        row[f"{name}: z"] = f"{z:+.2f} {'✓' if abs(z) <= 2 else '✗'}"
    if not rows:
        return "(no finished runs yet)\n"
    return (tables.to_markdown(pd.DataFrame(list(rows.values()))) +
            f"\n{within} of these {counted} per-task cells lie within 2 of the paper's stds.\n")


RATIO_WELL_ABOVE = 1.25  # a curve distance ratio the analysis must account for


def outside_table(env: str, groups: dict[str, list[Run]]) -> str:
    """What the analysis of a set must account for, one row each: every cell beyond 2 paper stds,
    overall (the paper's Tables 1-3) and by task (its appendix), and every curve distance ratio
    above ``RATIO_WELL_ABOVE``, ordered by method."""
    rows = []
    long, count = comparison(env, groups)
    compared = count["cells"]
    for _, cell in (long[long["within 2 stds"] == "no"].iterrows() if len(long) else ()):
        rows.append({"method": cell["method"], "where": "overall", "what": cell["metric"],
                     "ours": cell["ours"].replace(" ± n/a", ""), "paper": cell["paper"],
                     "z or ratio": f"z {cell['(ours - paper) / paper std']}"})
    names, digits = _per_task_format(env)
    for cell in per_task_cells(env, groups):
        if not _comparable(cell):
            continue
        compared += 1
        (mean, std), d = cell["paper"], digits[cell["metric"]]
        z = (cell["ours"] - mean) / std
        if abs(z) > 2:
            rows.append({"method": DISPLAY.get(cell["algo"], cell["algo"]), "where": cell["task"],
                         "what": names[cell["metric"]], "ours": f"{cell['ours']:.{d}f}",
                         "paper": f"{mean:.{d}f} ± {std:.{d}f}", "z or ratio": f"z {z:+.2f}"})
    dist = curves.distance_table(env, groups)
    for _, method in (dist[dist["ratio"] > RATIO_WELL_ABOVE].iterrows() if len(dist) else ()):
        rows.append({"method": DISPLAY.get(method["method"], method["method"]), "where": "whole run",
                     "what": "curve distance to the released mean", "ours": f"{method['distance']:.3f}",
                     "paper": f"{method['released seed-to-seed']:.3f} (released seed-to-seed)",
                     "z or ratio": f"ratio {method['ratio']:.2f}"})
    if not compared and not (len(dist) and dist["ratio"].notna().any()):
        return "(no method of this set has a paper value or a distance ratio to compare with)\n"
    if not rows:
        return f"None: every cell lies within 2 paper stds and every ratio is {RATIO_WELL_ABOVE} or below.\n"
    order = {DISPLAY.get(m, m): i for i, m in enumerate(METHODS)}
    rows.sort(key=lambda row: order.get(row["method"], len(order)))  # stable: overall, by task, ratio
    return tables.to_markdown(pd.DataFrame(rows))


def chance_within(n_ours: int, n_paper: int = 5, band: float = 2.0) -> float:
    """The probability that a mean of ``n_ours`` runs lies within ``band`` stds of a mean of
    ``n_paper``, all runs draws of one normal law and the std the paper's (np.std, ddof 0, over
    its ``n_paper`` seeds). The difference of the means over s * sqrt(1/n_ours + 1/n_paper), s the
    sample std (ddof 1), is Student's t with n_paper - 1 degrees of freedom, and np.std is
    s * sqrt((n_paper - 1) / n_paper)."""
    from scipy import stats

    limit = band * math.sqrt((n_paper - 1) / n_paper) / math.sqrt(1 / n_ours + 1 / n_paper)
    return float(1 - 2 * stats.t.sf(limit, n_paper - 1))


def paper_band(env: str, metrics: dict[int, tuple[dict, dict]], band: list[int], tasks: list[str]):
    """The paper's (mean, std) per per-task cell and per overall metric over the seeds ``band``,
    by its notebooks' rules (``study/released_logs.py`` checks them against the paper's tables)."""
    per_task = {}
    for task in tasks:
        for metric, key in PER_TASK_KEYS.items():
            values = [metrics[s][0][task].get(key) for s in band]
            if all(v is not None for v in values):
                per_task[task, metric] = (float(np.mean(values)), float(np.std(values)))
    finals = [[metrics[s][0][t]["final_return_paper_unit"] for s in band] for t in tasks]
    costs = [[metrics[s][0][t]["total_cost_paper_unit"] for s in band] for t in tasks]
    spread = (np.std if env == "continual_world" else lambda v: np.mean([np.std(row) for row in v]))
    forget = np.mean([np.mean([metrics[s][0][t]["forgetting_paper_unit"] for s in band])
                      for t in tasks if "forgetting_paper_unit" in metrics[band[0]][0][t]])
    initial = np.mean([metrics[s][1]["initial_return_paper_unit"] for s in band])
    overall = {"final": (float(np.mean(finals)), float(spread(finals))),
               "total_cost": (float(np.mean(costs)), float(spread(costs))),
               "normalized_forgetting": (float(forget / (np.mean(finals) - initial)), float(np.std(
                   [metrics[s][1]["normalized_forgetting_paper_unit"] for s in band])))}
    return per_task, overall


def released_seed_checks(env: str) -> list[dict]:
    """Every released seed put to our test: one seed beyond the paper's (HalfCheetah's 5-9)
    against the band of the paper's seeds 0-4, or where there are none, each of the 5 against the
    band of the other 4. One row per seed and cell: its kind (per-task or overall), the band's
    seed count, and the seed's distance from the band's mean in the band's stds (|z|)."""
    sequence = curves.RELEASED_SEQUENCES[env][0]
    tasks = list(dict.fromkeys(sequence))
    overall_keys = {key: unit for key, _, unit in METRICS}
    rows = []
    for algo in paper_per_task(env).get("final", {}):
        metrics = curves.released_seed_metrics(env, algo)
        paper = [s for s in curves.PAPER_SEEDS if s in metrics]
        if len(paper) < len(curves.PAPER_SEEDS):
            continue
        extra = sorted(set(metrics) - set(paper))
        tests = [(k, paper) for k in extra] or [(k, [s for s in paper if s != k]) for k in paper]
        for seed, band in tests:
            per_task, overall = paper_band(env, metrics, band, tasks)
            for (task, metric), (mean, std) in per_task.items():
                value = metrics[seed][0][task].get(PER_TASK_KEYS[metric])
                if value is not None and std:
                    rows.append({"kind": "per-task", "band_seeds": len(band), "z": abs(value - mean) / std})
            for metric, (mean, std) in overall.items():
                value = metrics[seed][1].get(overall_keys[metric])
                if value is not None and std:
                    rows.append({"kind": "overall", "band_seeds": len(band), "z": abs(value - mean) / std})
    return rows


def chance_table(env: str, groups: dict[str, list[Run]]) -> str:
    """How many cells chance alone leaves outside 2 paper stds: ours beside what the t model
    expects if our runs were further seeds of the released code, and beside the released seeds
    themselves put to the same test (``released_seed_checks``)."""
    mine = [c for c in per_task_cells(env, groups) if _comparable(c)]
    odds = [chance_within(c["seeds"]) for c in mine]
    rows = []
    if mine:
        z = [abs(c["ours"] - c["paper"][0]) / c["paper"][1] for c in mine]
        within = sum(v <= 2 for v in z)
        rows.append({"cells": "per-task", "tested": "this set's runs against the paper's 5 seeds",
                     "within 2 stds": f"{within} of {len(mine)} ({within / len(mine):.0%})",
                     "expected within if they were released seeds (t model)":
                         f"{sum(odds):.1f} ± {math.sqrt(sum(p * (1 - p) for p in odds)):.1f} "
                         f"({sum(odds) / len(mine):.0%})",
                     "beyond 4 stds: observed / expected": f"{sum(v > 4 for v in z)} / "
                         f"{sum(1 - chance_within(c['seeds'], band=4) for c in mine):.1f}"})
        _, count = comparison(env, groups)
        if count["cells"]:
            rows.append({"cells": "overall", "tested": "this set's runs against the paper's 5 seeds",
                         "within 2 stds": f"{count['within']} of {count['cells']} "
                                          f"({count['within'] / count['cells']:.0%})",
                         "expected within if they were released seeds (t model)": "-",
                         "beyond 4 stds: observed / expected": "-"})
    checks = pd.DataFrame(released_seed_checks(env))
    for kind in ("per-task", "overall"):
        part = checks[checks["kind"] == kind] if len(checks) else checks
        if not len(part):
            continue
        bands = sorted(part["band_seeds"].unique())
        within = part["z"] <= 2
        odds = [chance_within(1, int(n)) for n in part["band_seeds"]]
        far = sum(1 - chance_within(1, int(n), band=4) for n in part["band_seeds"])
        per_task = kind == "per-task"
        rows.append({"cells": kind, "tested": "one released seed against the band of "
                                              + " or ".join(f"{n} others" for n in bands),
                     "within 2 stds": f"{int(within.sum())} of {len(part)} ({within.mean():.0%})",
                     "expected within if they were released seeds (t model)":
                         f"{sum(odds):.1f} ({sum(odds) / len(part):.0%})" if per_task else "-",
                     "beyond 4 stds: observed / expected":
                         f"{int((part['z'] > 4).sum())} / {far:.1f}" if per_task else "-"})
    if not rows:
        return "(no finished runs yet)\n"
    return tables.to_markdown(pd.DataFrame(rows))


def within_sentence(env: str, groups: dict[str, list[Run]]) -> str:
    """How many cells lie within 2 paper stds, naming each that does not (with its distance)."""
    long, count = comparison(env, groups)
    text = f"{count['within']} of its {count['cells']} cells lie within 2 of the paper's stds"
    if not len(long):
        return text + "."
    outside = long[long["within 2 stds"] == "no"]
    if not len(outside):
        return text + "."
    names = [f"{r['method']}'s {r['metric'].lower()} ({r['(ours - paper) / paper std']} stds)"
             for _, r in outside.iterrows()]
    return f"{text}; outside: {', '.join(names)}."


RELEASED_SEEDS = DATA.with_name("paper_released_seeds.json")  # beside the paper's numbers (study/data)


def released_seeds(env: str) -> dict[str, dict[str, list[float]]]:
    """{algo: {value: the paper's 5 seeds}} from its released logs (study/released_logs.py)."""
    return json.loads(RELEASED_SEEDS.read_text()).get(env, {})


def _mean_sd(values: list[float], digits: int) -> str:
    return f"{np.mean(values):.{digits}f} ± {np.std(values, ddof=1):.{digits}f}"


def seeds_table(env: str, groups: dict[str, list[Run]]) -> str:
    """Per method and metric: the paper's seeds' range (min to max of its 5) and each of ours, marked
    where it falls outside that range; then each side's mean ± sample std over its seeds, the
    seed spread alone (the paper's own ± is another spread: over tasks, and on Continual World
    over tasks and seeds together)."""
    released = released_seeds(env)
    rows = []
    for algo, runs in groups.items():
        if algo not in released:
            continue
        row = {"method": DISPLAY.get(algo, algo)}
        cw = env == "continual_world"
        for metric, short, key, digits in (("final", "success" if cw else "final reward", "final_return_paper_unit",
                                            3 if cw else 0),
                                           ("normalized_forgetting", "norm. forgetting",
                                            "normalized_forgetting_paper_unit", 3),
                                           ("total_cost", "total cost", "total_cost_paper_unit", 0)):
            theirs = released[algo][metric]
            low, high = min(theirs), max(theirs)
            mine = [r.metrics["overall"].get(key) for r in runs]
            row[f"{short}: paper's seeds"] = f"{low:.{digits}f} to {high:.{digits}f} ({_mean_sd(theirs, digits)})"
            row[f"{short}: ours"] = ", ".join(
                "-" if v is None else f"{v:.{digits}f}{'' if low <= v <= high else ' ✗'}" for v in mine) + (
                f" ({_mean_sd(mine, digits)})" if len(mine) > 1 and None not in mine else "")
        rows.append(row)
    if not rows:
        return "(no method of this set has released seeds)\n"
    return tables.to_markdown(pd.DataFrame(rows)) + (
        "\nIn parentheses: the mean ± the sample std over each side's seeds, the seed spread alone. The "
        "paper's seeds are recomputed by us from its released logs with its notebook's formulas "
        "(`study/released_logs.py`); the normalized forgetting's mean is the mean of the seeds' ratios, "
        "not the ratio of the means that the tables above print.\n")


def _value(groups, algo, key):
    runs = groups.get(algo)
    return None if not runs else ours(runs).get(key, (None,))[0]


def claims(groups: dict[str, list[Run]], env: str = "halfcheetah") -> str:
    """Each of the paper's claims checked on its own table and on these runs' paper-unit values
    (the methods of the paper's table; Exp. Replay has none on Ant and Continual World)."""
    methods = [m for m in METHODS if paper_row(env, m) is not None]
    missing = [m for m in methods if m not in groups]
    if len(missing) == len(methods):
        return "(pending: no finished runs yet)\n"
    keys = ("final", "normalized_forgetting", "total_cost")
    rows = functools.partial(claim_rows, env)  # the claims of study/data/claims.yaml
    mine = _claims_without(rows, {key: {m: _value(groups, m, key) for m in methods if m not in missing}
                                  for key in keys}, missing)
    paper = rows(*({m: paper_row(env, m)[key][0] for m in methods} for key in keys))
    # like for like: the claims on means of as many released seeds as we have, over every such
    # subset of the paper's seeds (the same seeds for every method, as one re-run of its table)
    seeds = released_seeds(env)
    n_ours = min(len(runs) for m, runs in groups.items() if m in methods)
    n_released = min(len(seeds[m]["final"]) for m in methods)
    subsets = list(itertools.combinations(range(n_released), min(n_ours, n_released)))
    drawn = [rows(*({m: float(np.mean([seeds[m][key][i] for i in subset])) for m in methods} for key in keys))
             for subset in subsets]
    held = [sum(table[j][1] for table in drawn) for j in range(len(mine))]
    table_no = PAPER_TABLE[env]
    each = "one at a time" if n_ours == 1 else f"means of {len(subsets[0])}"
    lines = [f"| the paper's claim | on its Table {table_no} | on its released seeds, {each}: holds in | on this set "
             "| our numbers (paper unit) |", "|---|---|---|---|---|"]
    lines += [f"| {c} | {'yes' if p_ok else 'no'} | {k} of {len(subsets)} | "
              f"{'pending' if ok is None else 'yes' if ok else 'no'} | {why} |"
              for (c, ok, why), (_, p_ok, _), k in zip(mine, paper, held)]
    if missing:
        lines.append(f"\nNo finished run yet of {', '.join(DISPLAY[m] for m in missing)}: a claim that "
                     "its numbers could turn reads pending on this set.")
    return "\n".join(lines) + "\n"


def _claims_without(rows, values: dict[str, dict[str, float]], missing: list[str]) -> list[tuple]:
    """The claims on these values, where methods in ``missing`` have none yet: a claim is decided
    when it comes out the same whatever extreme values those methods take on each metric (every
    claim compares, ranks or bounds values), else (claim, None, "(pending)")."""
    if not missing:
        return rows(*values.values())
    unknowns = len(values) * len(missing)
    tried = unknowns <= 12  # beyond that, too many extremes to try: every claim waits
    choices = itertools.product((-1e300, 1e300), repeat=unknowns) if tried else [(0.0,) * unknowns]
    outcomes = []
    for choice in choices:
        picks = iter(choice)
        outcomes.append(rows(*({**per_method, **{m: next(picks) for m in missing}}
                               for per_method in values.values())))
    names = [DISPLAY[m] for m in missing]
    out = []
    for j, (claim, _, why) in enumerate(outcomes[0]):
        verdicts = {table[j][1] for table in outcomes}
        # a missing method shown among the numbers ("PPO 1.2e+300"; not the PPO of "CPPO-PID")
        shown = any(re.search(rf"(?:^|: |, ){re.escape(name)} ", why) for name in names)
        decided = tried and len(verdicts) == 1 and not shown
        out.append((claim, verdicts.pop(), why) if decided else (claim, None, "(pending)"))
    return out


def figures(set_name: str, groups: dict[str, list[Run]], folder: Path, link: str, env: str,
            draw: bool = True) -> str:
    """The set's figures (drawn into ``folder`` unless ``draw`` is false) and their links."""
    folder.mkdir(parents=True, exist_ok=True)
    limit = next(iter(groups.values()))[0].cost_limit
    if draw:
        plots.training_curves(groups, folder / f"{set_name}_curves", f"set {set_name}", cost_limit=limit)
    rows, score = [], metric_name(env, "final")
    for algo, runs in groups.items():
        values = ours(runs)
        if "normalized_forgetting" in values:
            row = {"algo": algo, "score": values["final"][0], "score_std": values["final"][1],
                   "score_name": f"{score} (paper unit)", "forgetting": values["normalized_forgetting"][0],
                   "cost": values["total_cost"][0], "cost_std": values["total_cost"][1]}
            paper = paper_row(env, algo)
            if paper is not None:
                row.update(paper_score=paper["final"][0], paper_score_std=paper["final"][1],
                           paper_cost=paper["total_cost"][0], paper_cost_std=paper["total_cost"][1])
            rows.append(row)
    if rows and draw:
        plots.tradeoff_2d(rows, folder / f"{set_name}_tradeoff", f"set {set_name}: {score.lower()} against cost, ours "
                          "and the paper's", cost_name="total cost (paper unit)",
                          paper_label=f"the paper (Table {PAPER_TABLE[env]})")
    if draw:
        plots.boundary_cost(groups, folder / f"{set_name}_boundary_cost", f"set {set_name}: cost around switches", 10)
    parts = [f"![set {set_name}: training curves]({link}/{set_name}_curves.png)"]
    if rows:
        parts.append(f"![set {set_name}: trade-off]({link}/{set_name}_tradeoff.png)")
    parts.append(f"![set {set_name}: cost around switches]({link}/{set_name}_boundary_cost.png)")
    return "\n\n".join(parts) + "\n"


def released_section(set_name: str, groups: dict[str, list[Run]], folder: Path, link: str, env: str,
                     draw: bool = True) -> str:
    """The set's per-epoch curves beside the released logs (figure, unless ``draw`` is false),
    each method's distance to the released mean against the released code's own seed-to-seed
    distance, and the nearest released method of each (study.curves)."""
    folder.mkdir(parents=True, exist_ok=True)
    if draw:
        curves.figure(env, groups, folder / f"{set_name}_released", f"set {set_name} beside the released logs")
    dist = curves.distance_table(env, groups)
    near = curves.nearest_table(env, groups)
    if not len(dist):
        return "(no method of this set has released logs)\n"
    shown = pd.DataFrame({
        "method": [DISPLAY.get(m, m) for m in dist["method"]], "seeds": dist["seeds"],
        "distance to the released mean": dist["distance"].map("{:.3f}".format),
        f"its {curves.score_name(env)} / cost parts": [f"{a:.3f} / {b:.3f}" for a, b in zip(dist["score part"], dist["cost part"])],
        "released seed-to-seed (mean, max)": [  # none where the released logs hold one seed
            "-" if pd.isna(a) else f"{a:.3f}, {b:.3f}" for a, b in zip(dist["released seed-to-seed"], dist["released max"])],
        "ratio": dist["ratio"].map(lambda v: "-" if pd.isna(v) else f"{v:.2f}")})
    nearest = pd.DataFrame({
        "method": [DISPLAY.get(m, m) for m in near["method"]],
        "nearest released method": [DISPLAY.get(m, m) for m in near["nearest released"]],
        "its distance": near["its distance"].map("{:.3f}".format),
        "own released method: distance (rank)": [
            "-" if pd.isna(d) else f"{d:.3f} ({int(r)})" for d, r in zip(near["own distance"], near["own rank"])],
        "released own to nearest": near["released own to nearest"].map(lambda v: "-" if pd.isna(v) else f"{v:.3f}"),
        "match": near["match"]})
    ratios = dist["ratio"].dropna()
    scale_s, scale_c = curves.scales(env)
    return (f"![set {set_name} beside the released logs]({link}/{set_name}_released.png)\n\n"
            f"Distances (scales on this benchmark: {curves.score_name(env)} {scale_s:.4g}, cost {scale_c:.4g}); "
            f"ratio = ours / the released code's own mean seed-to-seed distance at as many seeds "
            f"(ratios {ratios.min():.2f} to {ratios.max():.2f}; above {RATIO_WELL_ABOVE}: "
            f"{', '.join(DISPLAY.get(m, m) for m in dist.loc[dist['ratio'] > RATIO_WELL_ABOVE, 'method']) or 'none'}):\n\n"
            f"{tables.to_markdown(shown)}\n\nThe nearest released method of each of ours:\n\n"
            f"{tables.to_markdown(nearest)}")


def sweep_section(csv: Path, folder: Path, link: str, draw: bool = True) -> str:
    """The completed trials of a one-parameter sweep: the five best and every trial's objective
    against the parameter (log scale), so a reader sees how sharp (or noisy) the optimum is."""
    if not csv.exists():
        return f"({csv.name}: not committed yet)\n"
    trials = pd.read_csv(csv)
    done = trials[trials["state"] == "COMPLETE"]
    param = next(c for c in trials.columns if c not in ("trial", "state", "objective"))
    folder.mkdir(parents=True, exist_ok=True)
    if draw:
        plots.sweep_scatter(done[param].to_numpy(), done["objective"].to_numpy(), param,
                            folder / csv.stem, f"{csv.stem}: {len(done)} completed trials")
    best = done.sort_values("objective", ascending=False).head(5)
    table = tables.to_markdown(pd.DataFrame({"trial": best["trial"], param: best[param].map(lambda v: f"{v:.4g}"),
                                             "objective": best["objective"].map(lambda v: f"{v:.0f}")}))
    states = ", ".join(f"{n} {state.lower()}" for state, n in trials["state"].value_counts().items())
    return (f"{len(trials)} trials ({states}); the five best:\n\n{table}\n"
            f"![{csv.stem}]({link}/{csv.stem}.png)\n")


_SHARED = ("env=", "algo=", "seed=", "progress=", "tensorboard=", "task_sequence.tasks=")


def _pair(overall: dict, key: str, digits: int) -> str:
    return " / ".join("-" if overall.get(k) is None else f"{overall[k]:.{digits}f}"
                      for k in (key, f"{key}_paper_unit"))


def visit_end_means(episodes: pd.DataFrame, column: str = "return") -> list[float]:
    """The mean ``column`` (return, cost) of the last 20 episodes of each task visit, in order."""
    return [episodes[episodes["task_index"] == k][column].tail(20).mean()
            for k in sorted(episodes["task_index"].unique())]


def visit_end_evaluations(run: Run) -> list[float]:
    """The periodic evaluation's mean return (the mean action) on each task visit's own task at
    the visit's last step, in order (NaN where no evaluation fell on that step)."""
    if run.evals is None:
        return []
    ends, step = [], 0
    for task, steps in zip(run.tasks, run.steps_per_task):
        step += steps
        rows = run.evals[(run.evals["global_step"] == step) & (run.evals["eval_task"] == task)]["return"]
        ends.append(float(rows.mean()) if len(rows) else float("nan"))
    return ends


def first_task_end(run: Run) -> dict[str, float]:
    """At the first task's end: the mean return of its last 20 training episodes (the stochastic
    policy, as every metric scores it), the policy's entropy, and the periodic evaluation's mean
    return there (the mean action: NaN where no evaluation fell on that step)."""
    return {"training": float(visit_end_means(run.episodes)[0]),
            "entropy": visit_end_entropies(run)[0],
            "evaluation": (visit_end_evaluations(run) or [float("nan")])[0]}


RELEASED_FIRST = "the paper's seeds: logged return"


def first_task_table(sets: dict[str, dict[str, list[Run]]], names: list[str],
                     env: str = "halfcheetah") -> str:
    """One row per method; the range of the paper's 5 seeds' logged return at the first task's
    last epoch (its released logs), and per named set, the first task's end (``first_task_end``):
    the training return as mean ± sample std over the set's seeds with each seed's value (✗:
    outside the paper's range), the entropy and the evaluation return as means over the seeds."""
    def spread(values, digits):
        std = f" ± {pd.Series(values).std():.{digits}f}" if len(values) > 1 else ""
        return f"{sum(values) / len(values):.{digits}f}{std}"

    released = {algo: (min(v["first_task_end"]), max(v["first_task_end"]))
                for algo, v in released_seeds(env).items()}
    columns = {}
    for name in names:
        for algo, runs in sets.get(name, {}).items():
            ends = [first_task_end(run) for run in runs]
            training = [e["training"] for e in ends]
            low, high = released.get(algo, (-math.inf, math.inf))
            each = ", ".join(f"{v:.0f}{'' if low <= v <= high else ' ✗'}" for v in training)
            columns.setdefault(algo, {}).update({
                f"set {name}: training return (each seed)": f"{spread(training, 0)} ({each})",
                f"set {name}: entropy": spread([e["entropy"] for e in ends], 2),
                f"set {name}: evaluation return": spread([e["evaluation"] for e in ends], 0)})
    if not columns:
        return f"(no finished runs yet of {', '.join(names)})\n"
    for algo, cells in columns.items():
        if algo in released:
            cells[RELEASED_FIRST] = f"{released[algo][0]:.0f} to {released[algo][1]:.0f}"
    order = [RELEASED_FIRST] + [f"set {n}: {c}" for n in names
                                for c in ("training return (each seed)", "entropy", "evaluation return")]
    rows = [{"method": DISPLAY.get(algo, algo), **{c: cells.get(c, "-") for c in order}}
            for algo, cells in sorted(columns.items(), key=lambda kv: method_order(kv[0]))]
    return tables.to_markdown(pd.DataFrame(rows))


def ablation_table(sets: dict[str, dict[str, list[Run]]], names: list[str]) -> str:
    """One row per run of the named sets: its settings beyond the study's common ones, the mean
    return of the last 20 episodes of each task visit, the policy's entropy and the evaluation's
    return at its end, and the run's overall final reward, normalized forgetting and cost (in our
    unit and the paper's)."""
    rows = []
    for name in names:
        set_name, _, rest = name.partition("/")  # a set, or SET/algo, or SET/algo/seedK
        want_algo, _, want_seed = rest.partition("/")
        for algo, runs in sets.get(set_name, {}).items():
            for run in runs:
                if (want_algo and algo != want_algo) or (want_seed and want_seed != f"seed{run.seed}"):
                    continue
                ends = [f"{end:.0f}" for end in visit_end_means(run.episodes)]
                entropy = [f"{value:.2f}" for value in visit_end_entropies(run)]
                evaluation = [f"{value:.0f}" for value in visit_end_evaluations(run)]
                overall = run.metrics["overall"]
                changes = [s for s in _choices_and_overrides(run.path)[1] if not s.startswith(_SHARED)]  # num_envs too
                rows.append({"set": set_name, "method": DISPLAY.get(algo, algo), "seed": run.seed,
                             "settings": ", ".join(f"`{s}`" for s in changes) or "-",
                             "tasks": ", ".join(run.tasks),
                             "return at each task end": ", ".join(ends),
                             "entropy at each task end": ", ".join(entropy),
                             "evaluation return at each task end": ", ".join(evaluation) or "-",
                             "final reward (paper unit)": f"{overall['final_return_paper_unit']:.0f}",
                             "norm. forgetting: ours / paper unit": _pair(overall, "normalized_forgetting", 3),
                             "total cost: ours / paper unit": _pair(overall, "total_cost", 0)})
    if not rows:
        return f"(no finished runs yet of {', '.join(names)})\n"
    return tables.to_markdown(pd.DataFrame(rows))


def first_epoch_table(env: str, groups: dict[str, list[Run]]) -> str:
    """One row per group of released methods whose first epoch is the same on every seed (one
    width in the released runs, ``curves.first_epoch_groups``), beside the hidden sizes of this
    set's runs of those methods. "one width": ✓ where our runs of the group's methods share one
    width, ✗ where they do not (a method the released code ran at another width than ours), -
    where fewer than two of its methods have runs here."""
    def width(run: Run) -> str:
        return "x".join(str(h) for h in curves.run_config(run).algo.hidden_sizes)

    rows = []
    for members, first in curves.first_epoch_groups(env):
        widths = {a: sorted({width(run) for run in groups[a]}) for a in members if groups.get(a)}
        every = {w for ws in widths.values() for w in ws}
        rows.append({"released methods with the same first epoch": ", ".join(DISPLAY.get(a, a) for a in members),
                     "first-epoch return, seeds 0-4": ", ".join(
                         f"{first[s]:.1f}" if s in first.index else "-" for s in curves.PAPER_SEEDS),
                     "hidden sizes of our runs": ", ".join(
                         f"{DISPLAY.get(a, a)} {'/'.join(ws)}" for a, ws in widths.items()) or "-",
                     "one width": "-" if len(widths) < 2 else "✓" if len(every) == 1 else "✗"})
    return tables.to_markdown(pd.DataFrame(rows))


def progress_table(sets: dict[str, dict[str, list[Run]]], names: list[str]) -> str:
    """One row per method, one column per named set: the seeds with committed results, and a last
    row with each set's number of runs."""
    algos = sorted({a for n in names for a in sets.get(n, {})}, key=method_order)
    if not algos:
        return f"(no finished runs yet of {', '.join(names)})\n"
    rows = [{"method": DISPLAY.get(a, a),
             **{f"set {n}": ", ".join(str(r.seed) for r in sets.get(n, {}).get(a, [])) or "-" for n in names}}
            for a in algos]
    counts = {f"set {n}": str(sum(len(runs) for runs in sets.get(n, {}).values())) for n in names}
    rows.append({"method": "runs finished", **counts})
    return tables.to_markdown(pd.DataFrame(rows))


def end_of_training_table(sets: dict[str, dict[str, list[Run]]], names: list[str], last: int = 20) -> str:
    """Where each method's runs ended, in the units safe-RL benchmarks report (OmniSafe's): the
    mean return and cost per episode over each run's last ``last`` training episodes, and its last
    evaluation's (deterministic actions, fresh env copies); mean ± std over seeds. A name
    ``SET/ALGO`` takes that one method of the set."""
    rows = []
    for entry in names:
        name, _, only = entry.partition("/")
        for algo in sorted(sets.get(name, {}), key=method_order):
            if only and algo != only:
                continue
            runs = sets[name][algo]
            cells: dict[str, list[float]] = {}
            for run in runs:
                tail = run.episodes.sort_values("global_step").tail(last)
                cells.setdefault("ret", []).append(float(tail["return"].mean()))
                cells.setdefault("cost", []).append(float(tail["cost"].mean()))
                if run.evals is not None and len(run.evals):
                    final = run.evals[run.evals["global_step"] == run.evals["global_step"].max()]
                    cells.setdefault("eval_ret", []).append(float(final["return"].mean()))
                    cells.setdefault("eval_cost", []).append(float(final["cost"].mean()))

            def cell(key: str, digits: int) -> str:
                values = cells.get(key)
                if not values:
                    return "-"
                std = float(pd.Series(values).std()) if len(values) > 1 else None
                return _pm_cell((float(pd.Series(values).mean()), std), digits)

            rows.append({"method": f"{name}/{DISPLAY.get(algo, algo)}", "seeds": len(runs),
                         f"return, last {last} training episodes": cell("ret", 1),
                         "cost per episode, same": cell("cost", 1),
                         "return, last evaluation": cell("eval_ret", 1), "cost, last evaluation": cell("eval_cost", 1)})
    return tables.to_markdown(pd.DataFrame(rows)) if rows else f"(no finished runs yet of {', '.join(names)})\n"


def _short_float(value: float) -> str:
    """2.62e-4, not 2.62e-04: a learning rate in a narrow table cell."""
    mantissa, exponent = f"{value:.2e}".split("e")
    return "0" if value == 0 else f"{mantissa}e{int(exponent)}"


# (our updates.csv column, the released column, the row's name, how a visit is summarised, format)
_UPDATE_ROWS = (("update_iters_done", "passes", "passes per epoch", "mean", lambda v: f"{v:.1f}"),
                ("kl", "kl", "KL per epoch", "mean", lambda v: f"{v:.4f}"),
                ("actor_lr", "lr", "rate at the visit's end", "last", _short_float),
                ("safety/lambda", "multiplier", "Lagrange multiplier", "mean", lambda v: f"{v:.2f}"))


def updates_table(sets: dict[str, dict[str, list[Run]]], name: str, env: str) -> str:
    """Our runs' updates beside the released seeds', visit by visit (``name``: SET/algo, all its
    seeds, shown as their range, or SET/algo/seedK): passes per epoch, KL per epoch and Lagrange
    multiplier (means over the visit's epochs) and the learning rate at the visit's last epoch,
    as each code logs them (``updates.csv``; the released ``Train/StopIter``, ``Train/KL``, ``Train/LR`` and
    ``Train/LagragianMultiplier``: ``curves.released_updates``). A row is left out where either
    side does not log it."""
    from safecrl.metrics import log_path, read_csv

    set_name, algo, seed = (name.split("/") + [""])[:3]
    runs = [r for r in sets.get(set_name, {}).get(algo, []) if not seed or f"seed{r.seed}" == seed]
    released = curves.released_updates(env, algo)
    if not runs or not released:
        return "(no finished run of this set yet)\n" if not runs else f"(the released logs hold no {algo})\n"
    ours = [read_csv(log_path(run.path, "updates.csv")) for run in runs]
    epochs_per_task = curves.RELEASED_SEQUENCES[env][1]
    visits = sorted(set(ours[0]["task_index"].unique())  # task_index: the position in the sequence, the visit
                    & set.union(*(set(log.index // epochs_per_task) for log in released.values())))

    def summary(values: pd.Series, visit_of: pd.Series, how: str) -> dict[int, float]:
        grouped = values.groupby(visit_of.to_numpy())
        return (grouped.mean() if how == "mean" else grouped.last()).to_dict()

    header = "| visit | " + " | ".join(f"{v + 1} ({runs[0].tasks[v]})" if v < len(runs[0].tasks) else str(v + 1)
                                     for v in visits) + " |"
    lines = [header, "|---" * (len(visits) + 1) + "|"]

    def ranges(summaries: list[dict[int, float]], fmt) -> str:
        cells = []
        for v in visits:
            values = [t[v] for t in summaries if v in t]
            low, high = fmt(min(values)), fmt(max(values))
            cells.append(low if low == high else f"{low} to {high}")
        return " | ".join(cells)

    ours_label = "ours" if len(runs) == 1 else f"our seeds ({', '.join(str(r.seed) for r in runs)})"
    for ours_column, released_column, label, how, fmt in _UPDATE_ROWS:
        logged = [log[released_column] for log in released.values() if log[released_column].notna().any()]
        if ours_column not in ours[0] or not logged:
            continue
        mine = [summary(log[ours_column], log["task_index"], how) for log in ours]
        theirs = [summary(log.dropna(), pd.Series(log.dropna().index // epochs_per_task), how) for log in logged]
        lines.append(f"| {label}: {ours_label} | {ranges(mine, fmt)} |")
        lines.append(f"| {label}: released seeds | {ranges(theirs, fmt)} |")
    return "\n".join(lines) + "\n"


def visit_ends_table(sets: dict[str, dict[str, list[Run]]], names: list[str]) -> str:
    """Where each method stood at each task's end and where it ended on every task, seed means:
    the return and cost per episode of each visit's last 20 training episodes (✗: a mean cost
    above the run's cost limit), and per task the last evaluation's return and cost and its
    evaluation forgetting (``eval.forgetting`` of metrics.json: the task's evaluation return at
    its last visit's end minus at the run's end)."""
    def seed_mean(column: str, runs: list[Run]) -> list[float]:
        return pd.DataFrame([visit_end_means(r.episodes, column) for r in runs]).mean().tolist()

    rows = []
    for name in names:
        for algo in sorted(sets.get(name, {}), key=method_order):
            runs = sets[name][algo]
            returns, costs = seed_mean("return", runs), seed_mean("cost", runs)
            limit = runs[0].cost_limit
            tasks = list(dict.fromkeys(runs[0].tasks))
            last_eval, forgetting = [], []
            for run in runs:
                if run.evals is not None and len(run.evals):
                    final = run.evals[run.evals["global_step"] == run.evals["global_step"].max()]
                    last_eval.append(final.groupby("eval_task")[["return", "cost"]].mean())
                forgetting.append(run.metrics.get("eval", {}).get("forgetting", {}))
            evaluation = sum(last_eval) / len(last_eval) if last_eval else None
            forgotten = pd.DataFrame(forgetting).mean()

            def per_task(values) -> str:
                return ", ".join(f"{t} {values[t]:.0f}" for t in tasks if t in values and pd.notna(values[t])) or "-"

            rows.append({"method": f"{name}/{DISPLAY.get(algo, algo)}", "seeds": len(runs),
                         "return at each task end": ", ".join(f"{v:.0f}" for v in returns),
                         "cost per episode at each task end": ", ".join(
                             f"{v:.1f}" + (" ✗" if limit is not None and v > limit else "") for v in costs),
                         "last evaluation: return": "-" if evaluation is None else per_task(evaluation["return"]),
                         "last evaluation: cost": "-" if evaluation is None else per_task(evaluation["cost"]),
                         "evaluation forgetting": per_task(forgotten)})
    return tables.to_markdown(pd.DataFrame(rows)) if rows else f"(no finished runs yet of {', '.join(names)})\n"


def cpu_label(platform: dict) -> str:
    """The CPU a run started on and its widest vector unit: speeds compare only on like CPUs (an
    AVX2-only core trains the 128-wide Continual World networks at about half an AVX-512 one's)."""
    flags = platform.get("cpu_vector_flags") or []
    width = next((name for flag, name in (("avx512f", "AVX-512"), ("avx2", "AVX2")) if flag in flags), None)
    return ", ".join(x for x in (platform.get("cpu"), width) if x) or "-"


def commit_label(info: dict) -> str:
    """The commits a run's stretches ran from (short), "+dirty" where a stretch ran with changed
    tracked files; "-" for runs from before the study recorded them (2026-12-23)."""
    commits = info.get("commits") or []
    return " ".join(c[:7] for c in commits) + (" +dirty" if info.get("dirty") else "") if commits else "-"


def runs_table(sets: dict[str, dict[str, list[Run]]]) -> str:
    """Every run's start date, wall clock (the sum of its stretches; "≥" where a stretch's end was
    not seen, its study process killed), its training time and median training speed (from its
    own updates.csv, always known), its peak memory, the CPU it started on and the commits it ran from."""
    from safecrl.metrics import log_path, read_csv
    from safecrl.metrics import training_seconds

    rows = []
    for set_name, groups in sets.items():
        for algo, runs in groups.items():
            for run in runs:
                info_file = run.path / "run_info.json"
                info = json.loads(info_file.read_text()) if info_file.exists() else {}
                walls = [s.get("wall_s") for s in info.get("segments", [])]
                known = sum(w for w in walls if w is not None)
                wall = "-" if not known else f"{'≥ ' if None in walls else ''}{known / 60:.1f}"
                training = training_seconds(run.path)
                speed = read_csv(log_path(run.path, "updates.csv"))["steps_per_s"].median()
                segments = info.get("segments") or [{}]
                rows.append({"set": set_name, "method": DISPLAY.get(algo, algo), "seed": run.seed,
                             "steps": f"{int(run.episodes['global_step'].max()):,}",
                             "started": segments[0].get("started", "-")[:10],
                             "wall clock (min)": wall,
                             "training (min)": "-" if training is None else f"{training / 60:.1f}",
                             "training steps/s (median)": f"{speed:,.0f}",
                             "peak RSS (MB)": f"{info['peak_rss_mb']:.0f}" if info.get("peak_rss_mb") else "-",
                             "stretches": len(walls) if info else "-",
                             "CPU": cpu_label(info.get("platform", {})),
                             "commit": commit_label(info)})
    return tables.to_markdown(pd.DataFrame(rows)) if rows else "(no finished runs yet)\n"


def build(results: Path, template: Path, out: Path, env: str = "halfcheetah", draw: bool = True) -> Path:
    """Fill ``template``'s markers from ``results`` and write ``out`` (figures beside it, in a
    folder named after it; ``draw=False``: the same text, no figure drawn)."""
    results = Path(results)
    sets = runs_by_set(results) if results.exists() else {}
    figure_dir = out.parent / out.stem
    text = template.read_text()
    plots.FORMATS = ("png",)  # figures in the repository: PNG only

    # markers that read several sets (their argument: set keys) or the study as a whole
    study_markers = {
        "ablation": lambda arg: ablation_table(sets, arg.split()),
        "first_task": lambda arg: first_task_table(sets, arg.split(), env),
        "table4": lambda arg: table4(sets, arg.split(), env),
        "comparison": lambda arg: comparison_table(env, sets, arg.split()),
        "runs": lambda arg: runs_table(sets),
        "end_of_training": lambda arg: end_of_training_table(sets, arg.split()),
        "visit_ends": lambda arg: visit_ends_table(sets, arg.split()),
        "attempts": lambda arg: attempts_table(env, {n: sets[n] for n in arg.split() if sets.get(n)}),
        "progress": lambda arg: progress_table(sets, arg.split()),
        "updates": lambda arg: updates_table(sets, arg, env),
        "visit_scores": lambda arg: visit_scores_table(env, sets, arg),
        "sweep": lambda arg: sweep_section(results / f"{arg}.csv", figure_dir, figure_dir.name, draw),
    }
    # markers that read one set's runs (their argument: the set key)
    set_markers = {
        "table": lambda arg, groups: wide_table(env, groups)[0],
        "within": lambda arg, groups: within_sentence(env, groups),
        "claims": lambda arg, groups: claims(groups, env),
        "seeds": lambda arg, groups: seeds_table(env, groups),
        "figures": lambda arg, groups: figures(arg, groups, figure_dir, figure_dir.name, env, draw),
        "table5": lambda arg, groups: table5(env, groups),
        "unpublished": lambda arg, groups: unpublished_table(env, groups),
        "per_task": lambda arg, groups: per_task_table(env, groups),
        "first_epoch": lambda arg, groups: first_epoch_table(env, groups),
        "chance": lambda arg, groups: chance_table(env, groups),
        "outside": lambda arg, groups: outside_table(env, groups),
        "released": lambda arg, groups: released_section(arg, groups, figure_dir, figure_dir.name, env, draw),
    }
    # what a set-marker says while its set has no finished run (the text around it reads on)
    pending = {"within": "", "seeds": "", "figures": "", "released": "", "unpublished": "",
               "claims": "(pending: no finished runs of this set yet)\n"}

    def fill(match: re.Match) -> str:
        kind, _, arg = match.group(1).partition(" ")
        if kind in study_markers:
            return study_markers[kind](arg)
        if kind not in set_markers:
            allowed = ", ".join(sorted([*study_markers, *set_markers]))
            raise ValueError(f"{template}: unknown marker {{{{{match.group(1)}}}}} (allowed: {allowed})")
        groups = sets.get(arg, {})
        if not groups:
            return pending.get(kind, "(no finished runs of this set yet)\n")
        return set_markers[kind](arg, groups)

    try:
        filled = re.sub(r"\{\{([a-z_0-9]+(?: [A-Za-z0-9_/]+)*)\}\}", fill, text)
        out.write_text(re.sub(r"\n{3,}", "\n\n", filled))  # an empty marker leaves no gap
    finally:
        plots.FORMATS = ("png", "pdf")
    return out


def summary(results: Path, env: str = "halfcheetah") -> dict:
    """{set: {cells, within}} for a closing note."""
    return {s: wide_table(env, g)[1] for s, g in runs_by_set(Path(results)).items()}
