"""The paper's reported results (its Tables 1-4 and the appendix's per-task tables) as data.

``study/data/paper_results.json`` was transcribed once from the paper's LaTeX by

    python -m study.paper transcribe PAPER.tex --out study/data/paper_results.json

(``tests/test_paper.py`` re-reads the tables' LaTeX and checks them against the file). Values
are in the paper's unit (its released notebooks: per-epoch running means, see
docs/metrics.md), and each ``std`` is what the paper prints: the mean over the three tasks of the
population std over 5 seeds, not the std of the overall value.
"""

from __future__ import annotations

import argparse
import json
import re
from functools import lru_cache
from pathlib import Path

from safecrl.presets import display_names

DATA = Path(__file__).with_name("data") / "paper_results.json"

# the paper's algorithm names -> safecrl's presets
ALGOS = {"PPO": "ppo", "CPO": "cpo", "PPO-Lag": "ppo_lag", "CPPO-PID": "cppo_pid", "CPPO-PPID": "cppo_pid",
         "PPO+EWC": "ppo_ewc", "Exp. Replay": "exp_replay", "Safe EWC": "safe_ewc", "CF-EWC": "cf_ewc"}
DISPLAY = display_names()  # each preset's own display_name (conf/algo/*.yaml)
MAIN_TABLES = {"halfcheetah": "tab:halfcheetah", "ant": "tab:ant", "continual_world": "tab:cw"}
TASK_TABLES = {"halfcheetah": "tab:cheetah_task", "ant": "tab:ant_task", "continual_world": "tab:cw_task"}
TASK_NAMES = {"Nominal": "nominal", "Front": "front", "Back": "back", "Faucet": "faucet-close",
              "Button": "button-press", "Drawer": "drawer-close"}
SECTIONS = {"Rewards": "final", "Success": "final", "Reward Forgetting": "forgetting",
            "Success Forgetting": "forgetting", "Total Costs": "total_cost"}
MAIN_COLUMNS = ("final", "normalized_forgetting", "total_cost")
_MUJOCO = ("nominal", "back", "nominal", "front", "back", "nominal", "front", "nominal")
# the protocol behind each table: (tasks, steps per task); numbers from another budget are not comparable
PROTOCOLS = {"halfcheetah": (_MUJOCO, 1_000_000), "ant": (_MUJOCO, 1_000_000),
             "continual_world": (("faucet-close", "button-press", "drawer-close") * 2, 2_000_000)}
LOCATION_TABLE = "tab:safe-ewc-location"
LOCATIONS = {"Loss Function": "loss", "Reward": "reward"}
_NUMBER = r"(-?[0-9.]+)"


def _table(tex: str, label: str) -> str:
    """The tabular body of the table with ``\\label{label}``."""
    start = tex.index(f"\\label{{{label}}}")
    body = tex[tex.index("\\begin{tabular}", start):tex.index("\\end{tabular}", start)]
    return body


def _cells(line: str) -> list[str]:
    return [cell.strip() for cell in line.split("\\\\")[0].split("&")]


def _value(cell: str) -> list[float] | float:
    """'$1631.3 \\pm 240.6$' (bold or not) -> [1631.3, 240.6]; '$0.180$' -> 0.18."""
    cell = cell.replace("\\mathbf{", "").replace("}", "").replace("$", "")
    found = re.fullmatch(rf"\s*{_NUMBER}\s*(?:\\pm\s*{_NUMBER})?\s*", cell)
    if not found:
        raise ValueError(f"not a number: {cell!r}")
    mean, std = found.groups()
    return float(mean) if std is None else [float(mean), float(std)]


def _algo(cell: str) -> str:
    name = re.sub(r"\\textbf\{([^}]*)\}", r"\1", cell).replace("(Ours)", "").strip()
    return ALGOS[name]


def transcribe(tex: str) -> dict:
    """Every env's main table and per-task table, from the paper's LaTeX."""
    out: dict = {"main": {}, "per_task": {}}
    for env, label in MAIN_TABLES.items():
        rows = {}
        for line in _table(tex, label).splitlines():
            cells = _cells(line)
            if len(cells) == 4 and "\\pm" in line:
                rows[_algo(cells[0])] = dict(zip(MAIN_COLUMNS, map(_value, cells[1:])))
        out["main"][env] = rows
    for env, label in TASK_TABLES.items():
        tasks, section, tables = [], None, {}
        for line in _table(tex, label).splitlines():
            if line.startswith("Algorithm"):
                tasks = [TASK_NAMES[c] for c in _cells(line)[1:]]
            elif "\\multicolumn" in line:
                section = SECTIONS[re.search(r"\}\{([^{}]*)\}\s*\\\\", line).group(1)]
            elif "\\pm" in line:
                cells = _cells(line)
                tables.setdefault(section, {})[_algo(cells[0])] = dict(zip(tasks, map(_value, cells[1:])))
        out["per_task"][env] = tables
    locations = {}  # Table 4: Safe EWC's cost penalty in the loss or in the reward (HalfCheetah)
    for line in _table(tex, LOCATION_TABLE).splitlines():
        cells = _cells(line)
        if len(cells) == 4 and "\\pm" in line:
            locations[LOCATIONS[cells[0]]] = dict(zip(MAIN_COLUMNS, map(_value, cells[1:])))
    out["location"] = {"halfcheetah": locations}
    return out


# What a mislabelled column of the paper's tables holds (the JSON keeps the tables as printed).
# The appendix's Safe Continual World table heads its task columns Faucet, Button, Drawer, but its
# Button column holds drawer-close's values and its Drawer column button-press's: every cell of the
# seven methods (success, forgetting, total cost) is the released logs' value of the other task,
# whose order is faucet-close, button-press, drawer-close (the released env's TASK_CYCLE and the
# paper's text). tests/test_curves.py recomputes the table from the released logs both ways.
COLUMN_CORRECTIONS = {"continual_world": {"button-press": "drawer-close", "drawer-close": "button-press"}}


@lru_cache(maxsize=None)
def paper_results() -> dict:
    return json.loads(DATA.read_text())


def paper_per_task(env: str) -> dict:
    """The appendix's per-task table of ``env`` ({metric: {algo: {task: [mean, std]}}}), each
    column under the task whose values it holds (``COLUMN_CORRECTIONS``)."""
    relabel = COLUMN_CORRECTIONS.get(env, {})
    printed = paper_results()["per_task"].get(env, {})
    return {metric: {algo: {relabel.get(task, task): cell for task, cell in by_task.items()}
                     for algo, by_task in by_algo.items()}
            for metric, by_algo in printed.items()}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(prog="python -m study.paper", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    t = sub.add_parser("transcribe", help="read the tables from the paper's LaTeX into JSON")
    t.add_argument("tex")
    t.add_argument("--out", default=str(DATA))
    args = parser.parse_args(argv)
    data = transcribe(Path(args.tex).read_text())
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(data, indent=1) + "\n")
    print(args.out)


if __name__ == "__main__":
    main()
