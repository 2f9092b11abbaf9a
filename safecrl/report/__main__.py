"""``python -m safecrl.report RUN_OR_SWEEP_DIR... --out DIR``: tables and figures of many runs, in
the layout of the paper's (its Tables 1-3, appendix tables, Figures 4 and 6).

Groups runs by (env, algorithm), aggregates seeds as mean ± std, writes Markdown, CSV and
LaTeX tables, PNG figures and an index.md that embeds them. A caller may add its own sections
per env (``build_report(..., sections=...)``): the paper's study adds its numbers beside ours
(``python -m study report``, study/beside_paper.py).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from collections.abc import Callable

from safecrl.report import plots, tables
from safecrl.report.runs import Run, find_runs

# a caller's extra sections of one env: (env, {algorithm: runs}, the budgets' text, out) -> Markdown lines
Sections = Callable[[str, dict[str, list[Run]], str, Path], list[str]]


def _file_stem(*parts: str) -> str:
    return "".join(c if c.isalnum() or c in "._-" else "_" for c in "_".join(parts))


def _figure(path_md: str, alt: str) -> str:
    return f"![{alt}]({path_md}.png) ([PDF]({path_md}.pdf))"


def build_report(roots: list[str], out: Path, boundary_episodes: int = 10, window: int = 20, ci: bool = False,
                 sections: Sections | None = None) -> Path:
    for root in roots:
        if not Path(root).is_dir():
            raise SystemExit(f"safecrl.report: no such directory: {root}")
    runs, skipped = find_runs(roots)
    if not runs:
        raise SystemExit(f"safecrl.report: no finished runs under {', '.join(roots)}"
                         + (f" ({len(skipped)} skipped)" if skipped else ""))
    out.mkdir(parents=True, exist_ok=True)
    tables.SPREAD = "ci" if ci else "std"
    groups = tables.group_runs(runs)
    spread = "mean [95% bootstrap interval of the mean]" if ci else "mean ± sample std over seeds (n/a: one seed)"
    index = ["# safecrl report", "", f"{len(runs)} runs in {len(groups)} (env, algorithm) groups; {spread}.", ""]
    for env in sorted({env for env, _ in groups}):
        env_groups = {algo: rs for (e, algo), rs in groups.items() if e == env}
        budgets = sorted({plots.budget(rs) for rs in env_groups.values()})
        main = tables.main_table(env_groups)
        index += [f"## {env}", "", "Budgets: " + "; ".join(budgets) + ".", "",
                  "### Results (the paper's Tables 1-3 layout)", "",
                  tables.write_tables(main, out, f"{env}_results",
                                      f"{env} results ({'; '.join(budgets)}). {spread.capitalize()}."),
                  "### By task (the appendix tables)", "",
                  tables.write_tables(tables.per_task_table(env_groups), out, f"{env}_by_task",
                                      f"{env} results by task ({'; '.join(budgets)})."),
                  f"Tables as CSV and LaTeX: `{env}_results.csv`, `{env}_results.tex`, "
                  f"`{env}_by_task.csv`, `{env}_by_task.tex`.", ""]
        if sections is not None:
            index += sections(env, env_groups, "; ".join(budgets), out)
        index += ["### Training curves", ""]
        for n, sequence_groups in enumerate(plots.by_sequence(env_groups)):
            stem = f"{env}_curves" + (f"_{n + 1}" if n else "")
            limit = next(iter(sequence_groups.values()))[0].cost_limit
            plots.training_curves(sequence_groups, out / stem, f"{env}: all algorithms", window, ci, limit)
            index += [_figure(stem, f"{env} curves"), ""]
            for algo, rs in sequence_groups.items():
                name = _file_stem(env, algo, "curves")
                plots.training_curves({algo: rs}, out / name, f"{env}: {plots.display_name(algo)}", window, ci, limit)
                index += [_figure(name, f"{env} {algo}"), ""]
        stem = f"{env}_multipliers"
        if plots.multipliers(env_groups, out / stem, f"{env}: the safety mechanisms' multipliers"):
            index += ["### Multipliers", "", _figure(stem, "multipliers"), ""]
        rows = []
        for _, r in main.iterrows():  # a point per algorithm with a reward (or success) and a cost
            score_col = "Success" if isinstance(r.get("Success"), tuple) else "Reward"
            cells = (r.get(score_col), r["Normalized forgetting"], r["Total cost"])
            if isinstance(cells[0], tuple) and isinstance(cells[2], tuple):
                def std(cell):
                    return cell[1] if isinstance(cell[1], float) else None
                rows.append({"algo": r["algorithm"], "score": cells[0][0], "score_std": std(cells[0]),
                             "score_name": score_col, "cost": cells[2][0], "cost_std": std(cells[2]),
                             "forgetting": cells[1][0] if isinstance(cells[1], tuple) else None})
        index += ["### Trade-off (paper Figure 4)", ""]
        with_forgetting = [row for row in rows if row["forgetting"] is not None]
        if with_forgetting:
            plots.tradeoff(with_forgetting, out / f"{env}_tradeoff", f"{env}: reward, forgetting and cost")
            index += [_figure(f"{env}_tradeoff", "tradeoff"), ""]
        else:
            index += ["The paper's three-way figure (reward, forgetting, cost) is left out: no run revisits "
                      "a task, so there is no forgetting to place.", ""]
        if rows:
            plots.tradeoff_2d(rows, out / f"{env}_tradeoff_2d", f"{env}: reward against cost")
            index += [_figure(f"{env}_tradeoff_2d", "tradeoff, 2-D"), ""]
        first = plots.by_sequence(env_groups)[0]
        index += ["### Cost around task switches (paper Figure 6)", ""]
        if len(next(iter(first.values()))[0].tasks) > 1:
            plots.boundary_cost(first, out / f"{env}_boundary_cost", f"{env}: cost around task switches",
                                boundary_episodes, ci)
            plots.boundary_cost_each(first, out / f"{env}_boundary_cost_each",
                                     f"{env}: cost around each task switch", boundary_episodes, ci)
            index += ["Damage and repair switches, averaged over switches and seeds:", "",
                      _figure(f"{env}_boundary_cost", "boundary cost"), "", "Every switch:", "",
                      _figure(f"{env}_boundary_cost_each", "boundary cost, each switch"), ""]
        else:
            index += ["Left out: the runs have a single task, so no switch to look around.", ""]
    if skipped:
        index += ["## Skipped runs", ""] + [f"- `{path}`: {why}" for path, why in skipped] + [""]
    (out / "index.md").write_text("\n".join(index))
    for path, why in skipped:
        print(f"skipped {path}: {why}")
    return out / "index.md"


def parser(prog: str = "python -m safecrl.report") -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n")[0])
    parser.add_argument("dirs", nargs="+", help="run directories or folders that contain runs")
    parser.add_argument("--out", required=True, help="where the tables, figures and index.md go")
    parser.add_argument("--boundary-episodes", type=int, default=10,
                        help="episodes before/after each task switch in the boundary figure")
    parser.add_argument("--window", type=int, default=20, help="episodes in the curves' rolling mean")
    parser.add_argument("--ci", action="store_true",
                        help="95%% bootstrap intervals over seeds instead of ± std, in tables and figures")
    return parser


def main(argv=None) -> None:
    cli = parser()
    cli.add_argument("--paper", action="store_true", help=argparse.SUPPRESS)
    cli.add_argument("--paper-any-protocol", action="store_true", help=argparse.SUPPRESS)
    args = cli.parse_args(argv)
    if args.paper or args.paper_any_protocol:  # the paper's numbers belong to its study, not the library
        cli.error("--paper moved to the paper's study: python -m study report DIRS --out DIR [--any-protocol] "
                  "(from a checkout of the repository; docs/reproduction.md)")
    print(build_report(args.dirs, Path(args.out), args.boundary_episodes, args.window, args.ci))


if __name__ == "__main__":
    main()
