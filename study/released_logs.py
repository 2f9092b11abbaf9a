"""Check safecrl's paper-unit metrics against the paper: the released notebooks' formulas
(safecrl.metrics.notebook_metrics) applied to the released per-epoch logs must give its Tables 1-3.

    python -m study.released_logs [--write]      (from the checkout's root)

reads the released logs as stored in study/data/released_curves.csv.gz (written from the
released repository by study/released_curves.py) and prints, per benchmark and method, the
values computed from them beside the paper's table. The paper prints no std for normalized
forgetting; ``--write`` stores the std over its 5 seeds of each seed's normalized forgetting
(np.std, as the paper's other stds) in study/data/paper_nf_seed_std.json, which
``python -m study report`` compares against, and each seed's three overall values and its
logged score at the first task's last epoch in study/data/paper_released_seeds.json (the
reproduction documents set our seeds beside the range of the paper's).
"""
import json
import sys
from pathlib import Path

from study.paper import paper_results
from study.curves import RELEASED_SEQUENCES, released_curves, released_seed_metrics
from study.pages import paper_band
nf_std = {"source": "std over the 5 seeds of each seed's normalized forgetting, from the released "
                    "per-epoch logs (study/released_logs.py)"}
seed_values = {"source": "each of the paper's 5 seeds' overall values in its unit (the mean over its tasks), "
                         "and the logged score at its first task's last epoch (first_task_end), from the "
                         "released per-epoch logs (study/released_logs.py)"}
for env, (sequence, epochs_per_task) in RELEASED_SEQUENCES.items():
    paper = paper_results()["main"][env]
    tasks = list(dict.fromkeys(sequence))
    nf_std[env], seed_values[env] = {}, {}
    for algo in paper:
        curves, metrics = released_curves(env, algo), released_seed_metrics(env, algo)
        per_seed, first_task_end = [], []
        for seed in range(5):
            curve = curves[seed]
            per_seed.append(metrics[seed])
            first_task_end.append(round(float(curve["score"].iloc[epochs_per_task - 1]), 4 if env == "continual_world" else 1))

        _, overall = paper_band(env, dict(enumerate(per_seed)), list(range(5)), tasks)
        final, cost = (tuple(round(v, 3) for v in overall[key]) for key in ("final", "total_cost"))
        nf = overall["normalized_forgetting"][0]
        nf_std[env][algo] = round(overall["normalized_forgetting"][1], 4)
        seed_values[env][algo] = {short: [round(float(p[1][key]), 4) for p in per_seed] for short, key in (
            ("final", "final_return_paper_unit"), ("normalized_forgetting", "normalized_forgetting_paper_unit"),
            ("total_cost", "total_cost_paper_unit"))}
        seed_values[env][algo]["first_task_end"] = first_task_end
        print(env, algo, "from the released logs:", final, round(nf, 3), cost, "| paper:", paper[algo]["final"],
              paper[algo]["normalized_forgetting"], paper[algo]["total_cost"], "| NF seed std", nf_std[env][algo])
if "--write" in sys.argv:
    out = Path(__file__).resolve().parent / "data" / "paper_nf_seed_std.json"
    out.write_text(json.dumps(nf_std, indent=1) + "\n")
    out.with_name("paper_released_seeds.json").write_text(json.dumps(seed_values, indent=1) + "\n")
