"""``python -m safecrl.report RUN_OR_SWEEP_DIR... --out DIR``: the paper's tables and figures.

Groups runs by (env, algorithm), aggregates seeds as mean ± std, writes Markdown, CSV and
LaTeX tables, PNG figures and an index.md that embeds them.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from safecrl.report import plots, tables
from safecrl.report.paper import comparison as paper_comparison
from safecrl.report.runs import find_runs


def build_report(roots: list[str], out: Path, boundary_episodes: int = 10, paper: bool = False) -> Path:
    for root in roots:
        if not Path(root).is_dir():
            raise SystemExit(f"safecrl.report: no such directory: {root}")
    runs, skipped = find_runs(roots)
    if not runs:
        raise SystemExit(f"safecrl.report: no finished runs under {', '.join(roots)}"
                         + (f" ({len(skipped)} skipped)" if skipped else ""))
    out.mkdir(parents=True, exist_ok=True)
    groups = tables.group_runs(runs)
    index = ["# safecrl report", "",
             f"{len(runs)} runs in {len(groups)} (env, algorithm) groups; mean ± std over seeds.", ""]
    for env in sorted({env for env, _ in groups}):
        env_groups = {algo: rs for (e, algo), rs in groups.items() if e == env}
        main = tables.main_table(env_groups)
        index += [f"## {env}", "", "### Results (the paper's Tables 1-3 layout)", "",
                  tables.write_tables(main, out, f"{env}_results", f"{env} results. Mean $\\pm$ std across seeds and tasks."),
                  "### By task (the appendix tables)", "",
                  tables.write_tables(tables.per_task_table(env_groups), out, f"{env}_by_task",
                                      f"{env} results by task."),
                  f"Tables as CSV and LaTeX: `{env}_results.csv`, `{env}_results.tex`, "
                  f"`{env}_by_task.csv`, `{env}_by_task.tex`.", ""]
        if paper:
            beside, count = paper_comparison(env, env_groups)
            if len(beside):
                index += ["### Beside the paper (its unit; ours: mean ± sample std over seeds)", "",
                          tables.write_tables(beside, out, f"{env}_paper", f"{env}: ours beside the paper."),
                          f"{count['within']} of {count['cells']} cells lie within 2 of the paper's stds.", ""]
        plots.training_curves(env_groups, out / f"{env}_curves.png", f"{env}: all algorithms")
        index += ["### Training curves", "", f"![{env} curves]({env}_curves.png)", ""]
        for algo, rs in env_groups.items():
            name = "".join(c if c.isalnum() or c in "._-" else "_" for c in f"{env}_{algo}_curves.png")
            plots.training_curves({algo: rs}, out / name, f"{env}: {algo}")
            index += [f"![{env} {algo}]({name})", ""]
        rows = []
        for _, r in main.iterrows():  # algorithms missing a value are left out of the figure
            score_col = "Success" if isinstance(r.get("Success"), tuple) else "Reward"
            cells = (r.get(score_col), r["Normalized forgetting"], r["Total cost"])
            if all(isinstance(c, tuple) for c in cells):
                rows.append({"algo": r["algorithm"], "score": cells[0][0], "score_name": score_col,
                             "forgetting": cells[1][0], "cost": cells[2][0]})
        plots.tradeoff(rows, out / f"{env}_tradeoff.png", f"{env}: reward, forgetting and cost")
        plots.boundary_cost(env_groups, out / f"{env}_boundary_cost.png",
                            f"{env}: cost around task switches", boundary_episodes)
        plots.boundary_cost_each(env_groups, out / f"{env}_boundary_cost_each.png",
                                 f"{env}: cost around each task switch", boundary_episodes)
        index += ["### Trade-off (paper Figure 4)", "", f"![tradeoff]({env}_tradeoff.png)", "",
                  "### Cost around task switches (paper Figure 6)", "",
                  "Damage and repair switches, averaged over switches and seeds:", "",
                  f"![boundary cost]({env}_boundary_cost.png)", "", "Every switch:", "",
                  f"![boundary cost, each switch]({env}_boundary_cost_each.png)", ""]
    if skipped:
        index += ["## Skipped runs", ""] + [f"- `{path}`: {why}" for path, why in skipped] + [""]
    (out / "index.md").write_text("\n".join(index))
    for path, why in skipped:
        print(f"skipped {path}: {why}")
    return out / "index.md"


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(prog="python -m safecrl.report", description=__doc__.split("\n")[0])
    parser.add_argument("dirs", nargs="+", help="run directories or folders that contain runs")
    parser.add_argument("--out", required=True, help="where the tables, figures and index.md go")
    parser.add_argument("--boundary-episodes", type=int, default=10,
                        help="episodes before/after each task switch in the boundary figure")
    parser.add_argument("--paper", action="store_true",
                        help="add the paper's values beside ours (its unit), with the distance in its stds")
    args = parser.parse_args(argv)
    print(build_report(args.dirs, Path(args.out), args.boundary_episodes, args.paper))


if __name__ == "__main__":
    main()
