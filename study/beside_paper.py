"""``python -m study report DIRS --out DIR``: safecrl's report of many runs with, per env, every
group of runs beside the paper's row for its method.

Ours is computed in the paper's unit (``*_paper_unit`` in metrics.json: the released
notebooks' formulas) and aggregated over seeds as the paper did: final reward and total cost
as the mean over seeds, normalized forgetting as mean forgetting / (mean final - mean
initial). Our spread is the sample std over seeds of each seed's value. The paper's std is
what it prints (the mean over tasks of the std over its 5 seeds); for normalized forgetting,
which it prints without one, the std over its seeds computed from its released logs
(``study/data/paper_nf_seed_std.json``). A cell is "within" when |ours - paper| <= 2 paper
stds.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from safecrl.report import tables
from safecrl.report.__main__ import Sections, build_report, parser
from safecrl.report.runs import Run
from study.paper import DISPLAY, PROTOCOLS, paper_results

NF_STD = Path(__file__).resolve().parent / "data" / "paper_nf_seed_std.json"
METRICS = (("final", "Final reward", "final_return_paper_unit"),
           ("normalized_forgetting", "Normalized forgetting", "normalized_forgetting_paper_unit"),
           ("total_cost", "Total cost (paper unit)", "total_cost_paper_unit"))


def metric_name(env: str, key: str) -> str:
    """An overall metric as the benchmark's table heads it: Table 3 (Continual World) prints the
    success rate where Tables 1 and 2 print the final reward."""
    if key == "final" and env == "continual_world":
        return "Success rate"
    return next(name for k, name, _ in METRICS if k == key)


def _sample_std(values) -> float | None:
    return float(np.std(values, ddof=1)) if len(values) > 1 else None


def ours(runs: list[Run]) -> dict:
    """Our paper-unit values over a group's seeds: {metric: (mean, sample std or None)};
    a metric some seed lacks (e.g. forgetting without a revisit) is left out."""
    overall = [r.metrics["overall"] for r in runs]

    def column(key):
        values = [o.get(key) for o in overall]
        return None if any(v is None for v in values) else values

    out = {}
    for key, name in (("final", "final_return_paper_unit"), ("total_cost", "total_cost_paper_unit"),
                      ("total_cost_ours", "total_cost")):
        values = column(name)
        if values is not None:
            out[key] = (float(np.mean(values)), _sample_std(values))
    forgetting, final, initial = (column(k) for k in ("forgetting_paper_unit", "final_return_paper_unit",
                                                      "initial_return_paper_unit"))
    per_seed = column("normalized_forgetting_paper_unit")
    if forgetting and final and initial and per_seed:  # as the paper: the ratio of the means
        out["normalized_forgetting"] = (float(np.mean(forgetting) / (np.mean(final) - np.mean(initial))),
                                        _sample_std(per_seed))
    return out


def paper_row(env: str, preset: str) -> dict | None:
    """The paper's (mean, std) per metric for a preset, or None when it reports none."""
    row = paper_results()["main"].get(env, {}).get(preset)
    if row is None:
        return None
    nf_std = json.loads(NF_STD.read_text()).get(env, {}).get(preset) if NF_STD.exists() else None
    return {"final": tuple(row["final"]), "normalized_forgetting": (row["normalized_forgetting"], nf_std),
            "total_cost": tuple(row["total_cost"])}


def _pm(cell, digits: int) -> str:
    if cell is None:
        return "-"
    mean, std = cell
    return f"{mean:.{digits}f} ± {'n/a' if std is None else f'{std:.{digits}f}'}"


def comparison(env: str, groups: dict[str, list[Run]]) -> tuple[pd.DataFrame, dict]:
    """One row per group (label) and metric; and the count of cells within 2 paper stds."""
    rows, counted, within = [], 0, 0
    for label, runs in groups.items():
        preset = label.split(" ")[0].split("+")[0]
        paper, mine = paper_row(env, preset), ours(runs)
        if paper is None or not mine:
            continue
        for key, _, _ in METRICS:
            name = metric_name(env, key)
            if key not in mine:
                continue
            digits = 3 if key == "normalized_forgetting" or (key == "final" and env == "continual_world") else 1
            (p_mean, p_std), (o_mean, o_std) = paper[key], mine[key]
            z = (o_mean - p_mean) / p_std if p_std else None
            ok = None if z is None else abs(z) <= 2
            counted += ok is not None
            within += bool(ok)
            rows.append({"method": DISPLAY.get(preset, preset) + label[len(preset):], "seeds": len(runs),
                         "metric": name, "paper": _pm(paper[key], digits), "ours": _pm(mine[key], digits),
                         "(ours - paper) / paper std": "-" if z is None else f"{z:+.2f}",
                         "within 2 stds": "-" if ok is None else ("yes" if ok else "no")})
        rows.append({"method": DISPLAY.get(preset, preset) + label[len(preset):], "seeds": len(runs),
                     "metric": "Total cost (ours: summed step costs)", "paper": "-",
                     "ours": _pm(mine.get("total_cost_ours"), 0), "(ours - paper) / paper std": "-",
                     "within 2 stds": "-"})
    return pd.DataFrame(rows), {"cells": counted, "within": within}


def on_paper_protocol(env: str, runs: list[Run]) -> bool:
    """Whether every run follows the protocol behind the paper's table of this env."""
    tasks, steps = PROTOCOLS.get(env, ((), 0))
    return all(tuple(r.tasks) == tuple(tasks) and set(r.steps_per_task) == {steps} for r in runs)


def paper_section(any_protocol: bool = False) -> Sections:
    """The report's "Beside the paper" section of each env (runs of another protocol are left out
    unless ``any_protocol``: the paper's numbers depend on the budget)."""
    def section(env: str, groups: dict[str, list[Run]], budgets: str, out: Path) -> list[str]:
        off_protocol = [algo for algo, rs in groups.items() if not on_paper_protocol(env, rs)]
        if off_protocol and not any_protocol:
            tasks, steps = PROTOCOLS.get(env, ((), 0))
            note = (f"Not set beside the paper: the runs of {', '.join(off_protocol)} follow another protocol "
                    f"({budgets}) than its table's ({len(tasks)} tasks x {steps:,} steps), and its "
                    "numbers depend on the budget. `--any-protocol` sets them beside it anyway.")
            print(f"study report: {env}: {note}")
            return ["### Beside the paper", "", note, ""]
        beside, count = comparison(env, groups)
        if not len(beside):
            return []
        return ["### Beside the paper (its unit; ours: mean ± sample std over seeds)", "",
                tables.write_tables(beside, out, f"{env}_paper", f"{env}: ours beside the paper."),
                f"{count['within']} of {count['cells']} cells lie within 2 of the paper's stds.", ""]
    return section


def main(argv=None) -> None:
    cli = parser("python -m study report")
    cli.description = "safecrl's report of many runs, with the paper's numbers beside ours (its unit)"
    cli.add_argument("--any-protocol", action="store_true",
                     help="compare runs of another protocol (task sequence, steps) with the paper too")
    args = cli.parse_args(argv)
    print(build_report(args.dirs, Path(args.out), args.boundary_episodes, args.window, args.ci,
                       sections=paper_section(args.any_protocol)))
