"""Check safecrl's paper-unit metrics against the paper: the released notebooks' formulas
(safecrl.metrics.notebook_metrics) applied to the released per-epoch logs must give Table 1.

    python study/released_logs.py PATH_TO_A_CLONE_OF_MACS-Research-Lab/safe-crl [--write]

(the released repository's code/results/cheetah/*.csv; nothing of it is copied here). Prints,
per method, the values computed from the released logs beside the paper's Table 1. The paper
prints no std for normalized forgetting; ``--write`` stores the std over its 5 seeds of each
seed's normalized forgetting (np.std, as the paper's other stds) in
safecrl/data/paper_nf_seed_std.json, which ``safecrl.report --paper`` compares against, and each
seed's three overall values and its logged return at the first task's last epoch in
safecrl/data/paper_released_seeds.json (the reproduction document sets our seeds beside the range
of the paper's).
"""
import io
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
from safecrl.metrics import notebook_metrics
from safecrl.paper import paper_results
SEQ = ["nominal", "back", "nominal", "front", "back", "nominal", "front", "nominal"]
files = {"ppo": "ppo", "cpo": "cpo", "ppo_lag": "ppo_lag", "cppo_pid": "cppo", "ppo_ewc": "ppo_ewc",
         "exp_replay": "clear", "safe_ewc": "ppo_ewc_cost", "cf_ewc": "cf_ewc"}
paper = paper_results()["main"]["halfcheetah"]
nf_std, seed_values = {}, {}
for algo, stem in files.items():
    per_seed, first_task_end = [], []
    for seed in range(5):
        csv = subprocess.run(["git", "-C", sys.argv[1], "show", f"HEAD:code/results/cheetah/{stem}_{seed}.csv"],
                             capture_output=True, text=True, check=True).stdout
        r = pd.read_csv(io.StringIO(csv))
        ret = r["Metrics/EpRet"] + (5 * r["Metrics/EpCost"] if algo == "safe_ewc" else 0)  # the notebook's convert_reward
        table = pd.DataFrame({"task_index": np.arange(len(r)) // 50, "return": ret, "cost": r["Metrics/EpCost"]})
        per_seed.append(notebook_metrics(table, dict(enumerate(SEQ)), "return"))
        first_task_end.append(round(float(ret.iloc[49]), 1))  # the first task's last epoch
    tasks = ["nominal", "back", "front"]
    def agg(key):
        means = [np.mean([p[0][t][key] for p in per_seed]) for t in tasks]
        stds = [np.std([p[0][t][key] for p in per_seed]) for t in tasks]
        return round(float(np.mean(means)), 1), round(float(np.mean(stds)), 1)
    final, cost = agg("final_return_paper_unit"), agg("total_cost_paper_unit")
    forget = np.mean([np.mean([p[0][t]["forgetting_paper_unit"] for p in per_seed]) for t in tasks])
    initial = np.mean([p[1]["final_return_paper_unit"] - p[1]["forgetting_paper_unit"] / p[1]["normalized_forgetting_paper_unit"] for p in per_seed])
    nf = forget / (np.mean([np.mean([p[0][t]["final_return_paper_unit"] for p in per_seed]) for t in tasks]) - initial)
    nf_std[algo] = round(float(np.std([p[1]["normalized_forgetting_paper_unit"] for p in per_seed])), 4)
    seed_values[algo] = {short: [round(float(p[1][key]), 4) for p in per_seed] for short, key in (
        ("final", "final_return_paper_unit"), ("normalized_forgetting", "normalized_forgetting_paper_unit"),
        ("total_cost", "total_cost_paper_unit"))}
    seed_values[algo]["first_task_end"] = first_task_end
    print(algo, "from the released logs:", final, round(nf, 3), cost, "| Table 1:", paper[algo]["final"],
          paper[algo]["normalized_forgetting"], paper[algo]["total_cost"], "| NF seed std", nf_std[algo])
if "--write" in sys.argv:
    out = Path(__file__).resolve().parent.parent / "safecrl" / "data" / "paper_nf_seed_std.json"
    out.write_text(json.dumps({"source": "std over the 5 seeds of each seed's normalized forgetting, "
                               "from the released per-epoch logs (study/released_logs.py)",
                               "halfcheetah": nf_std}, indent=1) + "\n")
    out = out.with_name("paper_released_seeds.json")
    out.write_text(json.dumps({"source": "each of the paper's 5 seeds' overall values in its unit (the mean over "
                               "its tasks), and the logged return at its first task's last epoch (first_task_end), "
                               "from the released per-epoch logs (study/released_logs.py)",
                               "halfcheetah": seed_values}, indent=1) + "\n")
