"""The reproduction study's committed data and document agree: the document rebuilds from the
results to the same text, and every run's metrics.json is what its own episodes give."""

import re
import shutil
from pathlib import Path

import pytest

from safecrl.metrics import main as metrics_main
from study.pages import build

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "results" / "halfcheetah_paper"
RUNS = sorted(p.parent for p in RESULTS.glob("*/*/seed*/metrics.json"))


# the text is what is compared; one study also draws its figures (the sweep's: the test below)
@pytest.mark.parametrize("study,env,doc,draw", [("halfcheetah_paper", "halfcheetah", "reproduction.md", False),
                                               ("ant_paper", "ant", "reproduction_ant.md", False),
                                               ("cw_paper", "continual_world", "reproduction_cw.md", True),
                                               ("methods_halfcheetah", "halfcheetah", "methods_comparison.md", False)])
def test_the_document_is_what_its_data_says(tmp_path, study, env, doc, draw):
    rebuilt = build(ROOT / "results" / study, ROOT / "study" / f"{study}.md", tmp_path / doc, env=env, draw=draw)
    assert rebuilt.read_text() == (ROOT / "docs" / doc).read_text(), (
        f"docs/{doc} drifts from results/: rebuild it with python -m study doc {study}")
    drawn = sorted(p.name for p in (tmp_path / rebuilt.stem).glob("*.png"))
    linked = sorted(set(re.findall(r"\]\([a-z_]+/([A-Za-z0-9_]+\.png)\)", rebuilt.read_text())))
    assert drawn == (linked if draw else [])  # every figure the text links, and only those
    for name in drawn:
        assert (tmp_path / rebuilt.stem / name).stat().st_size > 10_000, name


@pytest.mark.parametrize("study", sorted(p.stem for p in (ROOT / "study").glob("*.yaml")))
def test_every_set_of_a_study_has_a_place_in_its_document(study):
    """A set added to a study's YAML whose results no directive of its template names would run
    and be committed, yet never reach the document."""
    import yaml

    spec = yaml.safe_load((ROOT / "study" / f"{study}.yaml").read_text())
    template = (ROOT / spec["doc"]["template"]).read_text()
    named = {token.split("/")[0] for directive in re.findall(r"{{(.*?)}}", template)
             for token in directive.split()[1:]}
    missing = sorted(set(spec["sets"]) - named)
    assert not missing, f"study/{study}.md: no directive names the sets {', '.join(missing)}"


def test_a_misspelt_marker_is_an_error_that_lists_the_markers_allowed(tmp_path):
    """A typo in a template must not silently leave a section out of the document."""
    template = tmp_path / "t.md"
    template.write_text("# t\n\n{{per_tsak P}}\n")
    with pytest.raises(ValueError, match=r"unknown marker \{\{per_tsak P\}\} \(allowed: .*per_task"):
        build(tmp_path / "no_results", template, tmp_path / "out.md", draw=False)
    template.write_text("# t\n\n{{per_task P}}\n\n{{claims P}}\n\n{{seeds P}}\n")
    text = build(tmp_path / "no_results", template, tmp_path / "out.md", draw=False).read_text()
    assert text == "# t\n\n(no finished runs of this set yet)\n\n(pending: no finished runs of this set yet)\n\n"


def test_the_updates_table_sets_each_visits_means_beside_the_released_seeds_range():
    """Ant's PPO-Lag: its second visit's KL (epochs 50-99, from updates.csv) and the released
    seeds' range of the same mean (Train/KL), and the multiplier row that only a Lagrangian logs."""
    import pandas as pd

    from study import curves
    from study.pages import runs_by_set, updates_table

    sets = runs_by_set(ROOT / "results" / "ant_paper")
    text = updates_table(sets, "P/ppo_lag/seed0", "ant")
    rows = {line.split("|")[1].strip(): [c.strip() for c in line.split("|")[2:-1]] for line in text.splitlines()[2:]}
    seed0 = next(r for r in sets["P"]["ppo_lag"] if r.seed == 0)
    ours = pd.read_csv(seed0.path / "updates.csv.gz")
    assert rows["KL per epoch: ours"][1] == f"{ours['kl'].iloc[50:100].mean():.4f}"
    released = [log["kl"].loc[50:99].mean() for log in curves.released_updates("ant", "ppo_lag").values()]
    assert rows["KL per epoch: released seeds"][1] == f"{min(released):.4f} to {max(released):.4f}"
    assert rows["rate at the visit's end: ours"][-1] == "0" and len(rows["passes per epoch: ours"]) == 8
    assert "Lagrange multiplier: ours" in rows
    assert "Lagrange multiplier: ours" not in updates_table(sets, "P/ppo/seed0", "ant")

    # all of a set's seeds: their range, beside the released seeds'
    runs = sorted(sets["P"]["ppo_lag"], key=lambda r: r.seed)
    label = f"our seeds ({', '.join(str(r.seed) for r in runs)})"
    rows = {line.split("|")[1].strip(): [c.strip() for c in line.split("|")[2:-1]]
            for line in updates_table(sets, "P/ppo_lag", "ant").splitlines()[2:]}
    kl = [pd.read_csv(r.path / "updates.csv.gz")["kl"].iloc[50:100].mean() for r in runs]
    assert len(runs) >= 2 and rows[f"KL per epoch: {label}"][1] == f"{min(kl):.4f} to {max(kl):.4f}"


def test_the_sweep_section_draws_its_trials_and_links_the_figure(tmp_path):
    from study.pages import sweep_section

    csv = ROOT / "results" / "halfcheetah_paper" / "lambda_sweep.csv"
    text = sweep_section(csv, tmp_path / "figures", "figures")
    assert "](figures/lambda_sweep.png)" in text and "the five best" in text
    assert (tmp_path / "figures" / "lambda_sweep.png").stat().st_size > 10_000


@pytest.mark.parametrize("run", RUNS, ids=[str(r.relative_to(RESULTS)) for r in RUNS])
def test_each_runs_metrics_are_recomputed_from_its_committed_episodes(run, tmp_path):
    copy = tmp_path / "run"
    shutil.copytree(run, copy)
    metrics_main([str(copy)])
    assert (copy / "metrics.json").read_text() == (run / "metrics.json").read_text()


def test_ablation_rows_and_outside_cells_are_read_from_the_runs(tmp_path):
    from safecrl.metrics import read_csv
    from study.pages import ablation_table, runs_by_set, runs_table, within_sentence

    source = RESULTS / "L" / "safe_ewc" / "seed0"  # a working penalty at the paper's lambda
    shutil.copytree(source, tmp_path / "A_x" / "safe_ewc" / "seed0")
    sets = runs_by_set(tmp_path)
    row = ablation_table(sets, ["A_x"]).splitlines()[2].split(" | ")
    episodes = read_csv(source / "episodes.csv")
    by_hand = [f"{episodes[episodes['task_index'] == k]['return'].tail(20).mean():.0f}" for k in range(8)]
    assert row[5] == ", ".join(by_hand)
    assert len(row[6].split(", ")) == 8  # an entropy per task end
    evals = read_csv(source / "eval.csv")
    tasks = ["nominal", "back", "nominal", "front", "back", "nominal", "front", "nominal"]
    by_hand = [evals[(evals["global_step"] == (k + 1) * 1_000_000) & (evals["eval_task"] == task)]["return"].mean()
               for k, task in enumerate(tasks)]  # the evaluation on the visit's own task at its last step
    assert row[7] == ", ".join(f"{v:.0f}" for v in by_hand)
    assert row[8] == "358" and row[10].startswith("768 / 39")  # final reward (paper unit), total cost
    runs = runs_table(sets).splitlines()
    assert runs[0].split(" | ")[7] == "training steps/s (median)"
    speed = read_csv(source / "updates.csv")["steps_per_s"].median()
    assert runs[2].split(" | ")[4:8:3] == ["2026-12-15", f"{speed:,.0f}"]  # start date, speed
    assert runs[0].rstrip(" |").split(" | ")[-2:] == ["CPU", "commit"]
    assert runs[2].rstrip(" |").split(" | ")[-2:] == ["-", "-"]  # it ran before runs recorded their CPU and commit
    # its final reward is 5.3 paper stds below Safe EWC's: the sentence names that cell
    assert "outside: Safe EWC's final reward (-5.29 stds)" in within_sentence("halfcheetah", sets["A_x"])


def test_each_run_names_the_commits_it_ran_from():
    from study.pages import commit_label

    assert commit_label({"commits": ["8c325e9aaaaaaaaa"], "dirty": False}) == "8c325e9"
    assert commit_label({"commits": ["8c325e9aaaa", "b3f1a47bbbb"], "dirty": True}) == "8c325e9 b3f1a47 +dirty"
    assert commit_label({}) == "-" and commit_label({"commits": [], "dirty": None}) == "-"


def test_each_run_names_the_cpu_it_ran_on_and_its_widest_vector_unit():
    from study.pages import cpu_label

    assert cpu_label({"cpu": "AMD EPYC", "cpu_vector_flags": ["sse4_2", "avx2", "fma", "avx512f"]}) == "AMD EPYC, AVX-512"
    assert cpu_label({"cpu": "AMD EPYC", "cpu_vector_flags": ["sse4_2", "avx", "avx2", "fma"]}) == "AMD EPYC, AVX2"
    assert cpu_label({"cpu": "Neoverse-N1", "cpu_vector_flags": []}) == "Neoverse-N1"
    assert cpu_label({}) == "-"


def test_first_task_returns_are_each_seeds_last_20_episodes_of_task_0(tmp_path):
    from safecrl.metrics import read_csv
    from study.pages import first_task_table, runs_by_set

    for seed in (0, 1):  # set P's PPO seeds, and one run of set S
        shutil.copytree(RESULTS / "P" / "ppo" / f"seed{seed}", tmp_path / "P" / "ppo" / f"seed{seed}")
    shutil.copytree(RESULTS / "S" / "ppo" / "seed0", tmp_path / "S" / "ppo" / "seed0")
    shutil.copytree(RESULTS / "P" / "exp_replay" / "seed1", tmp_path / "P" / "exp_replay" / "seed1")
    by_hand, entropy, evaluation = [], [], []
    for seed in (0, 1):
        run = RESULTS / "P" / "ppo" / f"seed{seed}"
        episodes = read_csv(run / "episodes.csv")
        by_hand.append(episodes[episodes["global_step"] <= 1_000_000]["return"].tail(20).mean())
        updates = read_csv(run / "updates.csv")
        entropy.append(updates[updates["global_step"] <= 1_000_000]["entropy"].iloc[-1])
        evals = read_csv(run / "eval.csv")
        evaluation.append(evals[(evals["global_step"] == 1_000_000) & (evals["eval_task"] == "nominal")]["return"].mean())
    table = first_task_table(runs_by_set(tmp_path), ["P", "S"]).splitlines()
    assert table[0].split(" | ")[1:5] == ["the paper's seeds: logged return", "set P: training return (each seed)",
                                          "set P: entropy", "set P: evaluation return"]
    row = table[2].strip("| ").split(" | ")
    # the released PPO logs' Metrics/EpRet at epoch 50 (code/results/cheetah/ppo_{0..4}.csv): 2921.2,
    # 1624.0, 1869.5, 1057.6, 1506.6
    assert row[1] == "1058 to 2921"
    mean, std = sum(by_hand) / 2, abs(by_hand[0] - by_hand[1]) / 2 ** 0.5
    assert row[2] == f"{mean:.0f} ± {std:.0f} ({by_hand[0]:.0f}, {by_hand[1]:.0f})"
    assert row[3] == f"{sum(entropy) / 2:.2f} ± {abs(entropy[0] - entropy[1]) / 2 ** 0.5:.2f}"
    assert row[4].startswith(f"{sum(evaluation) / 2:.0f} ± ")
    assert row[5] == "1407 (1407)"  # one seed: no spread
    assert float(row[7]) > 2000  # set S's mean action at 1M steps: far above its training episodes
    replay = table[3].strip("| ").split(" | ")  # its seed 1 ends the first task at 23, the released ones at most -128
    assert replay[:3] == ["Exp. Replay", "-242 to -128", "23 (23 ✗)"]


def test_progress_lists_each_methods_finished_seeds_per_set(tmp_path):
    from study.pages import progress_table, runs_by_set

    for seed in (0, 2):
        shutil.copytree(RESULTS / "P" / "ppo" / f"seed{seed}", tmp_path / "P" / "ppo" / f"seed{seed}")
    shutil.copytree(RESULTS / "S" / "ppo_lag" / "seed0", tmp_path / "S" / "ppo_lag" / "seed0")
    lines = progress_table(runs_by_set(tmp_path), ["P", "S", "L"]).splitlines()
    assert lines[0].split("|")[1:-1] == [" method ", " set P ", " set S ", " set L "]
    assert lines[2] == "| PPO | 0, 2 | - | - |"
    assert lines[3] == "| PPO-Lag | - | 0 | - |"
    assert lines[4] == "| runs finished | 2 | 1 | 0 |"


def test_end_of_training_cells_are_each_seeds_last_20_episodes_and_last_evaluation(tmp_path):
    from safecrl.metrics import read_csv
    from study.pages import end_of_training_table, runs_by_set

    for seed in (0, 1):
        shutil.copytree(RESULTS / "P" / "ppo_lag" / f"seed{seed}", tmp_path / "O" / "ppo_lag" / f"seed{seed}")
    rets, costs, eval_costs = [], [], []
    for seed in (0, 1):
        run = RESULTS / "P" / "ppo_lag" / f"seed{seed}"
        tail = read_csv(run / "episodes.csv").sort_values("global_step").tail(20)
        rets.append(tail["return"].mean())
        costs.append(tail["cost"].mean())
        evals = read_csv(run / "eval.csv")
        eval_costs.append(evals[evals["global_step"] == evals["global_step"].max()]["cost"].mean())
    lines = end_of_training_table(runs_by_set(tmp_path), ["O"]).splitlines()
    row = lines[2].strip("| ").split(" | ")
    spread = lambda v: abs(v[0] - v[1]) / 2 ** 0.5  # noqa: E731  (two seeds' sample std)
    assert row[:2] == ["O/PPO-Lag", "2"]
    assert row[2] == f"{sum(rets) / 2:.1f} ± {spread(rets):.1f}"
    assert row[3] == f"{sum(costs) / 2:.1f} ± {spread(costs):.1f}"
    assert row[5] == f"{sum(eval_costs) / 2:.1f} ± {spread(eval_costs):.1f}"
    shutil.copytree(RESULTS / "P" / "ppo" / "seed0", tmp_path / "O" / "ppo" / "seed0")
    only = end_of_training_table(runs_by_set(tmp_path), ["O/ppo_lag"]).splitlines()
    assert len(only) == 3 and only[2] == lines[2]  # SET/ALGO: that method alone


def test_visit_end_cells_are_each_visits_last_20_episodes_and_the_last_evaluation_per_task(tmp_path):
    import json

    from safecrl.metrics import read_csv
    from study.pages import runs_by_set, visit_ends_table

    methods = ROOT / "results" / "methods_halfcheetah"
    for seed in (0, 1):
        shutil.copytree(methods / "M" / "ppo_lag" / f"seed{seed}", tmp_path / "M" / "ppo_lag" / f"seed{seed}")
    costs, eval_back, forgetting = [], [], []
    for seed in (0, 1):
        run = methods / "M" / "ppo_lag" / f"seed{seed}"
        episodes = read_csv(run / "episodes.csv")
        costs.append([episodes[episodes["task_index"] == k]["cost"].tail(20).mean() for k in (0, 1, 2)])
        evals = read_csv(run / "eval.csv")
        final = evals[evals["global_step"] == evals["global_step"].max()]
        eval_back.append(final[final["eval_task"] == "back"]["return"].mean())
        forgetting.append(json.loads((run / "metrics.json").read_text())["eval"]["forgetting"]["back"])
    row = visit_ends_table(runs_by_set(tmp_path), ["M"]).splitlines()[2].strip("| ").split(" | ")
    assert row[:2] == ["M/PPO-Lag", "2"]
    mean_costs = [(a + b) / 2 for a, b in zip(*costs)]
    assert row[3] == ", ".join(f"{c:.1f}" + (" ✗" if c > 25 else "") for c in mean_costs)  # the limit: 25
    assert any(c > 25 for c in mean_costs)  # a mark is shown, so the check above checks it
    assert row[4].endswith(f"back {sum(eval_back) / 2:.0f}")
    assert row[6] == f"nominal 0, back {sum(forgetting) / 2:.0f}"


def test_the_papers_claims_checked_on_its_own_table_1():
    """Read by hand from Table 1: PPO-Lag's cost (830.6) is above replay's (666.7), and CPPO-PID's
    forgetting ties PPO+EWC's (0.242), so two claims of the text do not hold on its own table."""
    from study.beside_paper import paper_row
    from study.claims import claim_rows
    from study.pages import METHODS

    values = ({m: paper_row("halfcheetah", m)[key][0] for m in METHODS}
              for key in ("final", "normalized_forgetting", "total_cost"))
    rows = claim_rows("halfcheetah", *values)
    assert [ok for _, ok, _ in rows] == [True, False, False, True, True, True, True, True]
    assert rows[1][2] == ("cost: CPO 496, PPO-Lag 831, CPPO-PID 576, PPO 7.37e+03, PPO+EWC 6.42e+03, "
                          "Exp. Replay 667")  # the numbers the test compared, each method once


def test_each_claims_tests_are_the_vocabularys_on_known_methods():
    """study/data/claims.yaml: every test names methods of the paper's tables or a group of them, and
    decides its claim on hand-made values the way its sentence reads."""
    from study.claims import _spec, _test, claim_rows, envs
    from study.pages import METHODS

    spec = _spec()
    known = set(METHODS) | set(spec["groups"])
    for env in envs():
        for entry in spec[env]:
            for test in entry["tests"]:
                named = [v for k, v in test.items() if k not in ("value", "at_most", "under", "within", "under_share")]
                flat = [n for v in named for n in (v if isinstance(v, list) else [v])]
                assert set(flat) <= known, (env, entry["claim"], set(flat) - known)
    ranks = {m: float(i) for i, m in enumerate(METHODS)}  # ppo 0 ... cf_ewc 7
    groups = spec["groups"]
    assert _test({"value": "cost", "highest": "cf_ewc"}, ranks, "cost", groups)[0]
    assert not _test({"value": "cost", "lowest": "cf_ewc"}, ranks, "cost", groups)[0]
    assert _test({"value": "cost", "below": ["safe"], "all_of": ["continual"]}, ranks, "cost", groups)[0]
    assert not _test({"value": "cost", "above": ["safe"], "all_of": ["ppo", "continual"]}, ranks, "cost", groups)[0]
    assert _test({"value": "cost", "top": ["safe_ewc", "cf_ewc"]}, ranks, "cost", groups)[0]
    assert _test({"value": "cost", "under_share": 0.5, "of": "cf_ewc", "methods": ["cpo", "ppo_lag"]},
                 ranks, "cost", groups)[0]
    with pytest.raises(ValueError, match="unknown test"):
        _test({"value": "cost", "tallest": "ppo"}, ranks, "cost", groups)
    assert len(claim_rows("ant", ranks, ranks, ranks)) == len(spec["ant"])


def test_each_claim_is_also_counted_on_the_released_seeds_at_our_seed_count():
    """Ant's set P at one seed (its seed 0 alone: its other seeds land over time): the count is of
    released seeds on which the claim holds, read by hand for CF-EWC's highest reward. HalfCheetah's set P has three: means of 3 of 5, ten of them (Safe EWC's lowest cost)."""
    from itertools import combinations

    from study.pages import claims, released_seeds, runs_by_set

    seeds = released_seeds("ant")
    by_hand = sum(max(seeds, key=lambda m: seeds[m]["final"][i]) == "cf_ewc" for i in range(5))
    seed0 = {m: [r for r in runs if r.seed == 0] for m, runs in runs_by_set(ROOT / "results" / "ant_paper")["P"].items()}
    text = claims(seed0, "ant")
    row = next(line for line in text.splitlines() if line.startswith("| CF-EWC has the highest final reward"))
    assert row.split(" | ")[2] == f"{by_hand} of 5" and "one at a time" in text.splitlines()[0]
    seeds = released_seeds("halfcheetah")
    means = [{m: sum(seeds[m]["total_cost"][i] for i in c) / 3 for m in seeds} for c in combinations(range(5), 3)]
    by_hand = sum(min(cost, key=cost.get) == "safe_ewc" for cost in means)
    first_three = {m: [r for r in runs if r.seed < 3] for m, runs in runs_by_set(RESULTS)["P"].items()}
    text = claims(first_three)
    row = next(line for line in text.splitlines() if line.startswith("| Safe EWC has the lowest total cost"))
    assert row.split(" | ")[2] == f"{by_hand} of 10" and 0 < by_hand < 10 and "means of 3" in text.splitlines()[0]


def test_a_claim_waits_for_a_missing_method_only_where_its_numbers_could_turn_it():
    """Ant's set P without CF-EWC: only "the safe methods cut cost below PPO's and PPO+EWC's"
    names no CF-EWC value and cannot be turned by one; the other five read pending, and the
    decided one keeps the whole set's verdict."""
    from study.pages import claims, runs_by_set

    whole = runs_by_set(ROOT / "results" / "ant_paper")["P"]
    full = [line.split(" | ") for line in claims(whole, "ant").splitlines()[2:8]]
    part = claims({m: runs for m, runs in whole.items() if m != "cf_ewc"}, "ant").splitlines()
    rows = [line.split(" | ") for line in part[2:8]]
    assert [r[3] for r in rows] == ["pending", "pending", full[2][3], "pending", "pending", "pending"]
    # the decided claim keeps its verdict and numbers, every claim its verdict on the paper's table
    # (the released seeds' column follows the fewest seeds a method has, which CF-EWC's absence may change)
    assert rows[2][3:] == full[2][3:] and [r[1] for r in rows] == [r[1] for r in full]
    assert part[-1] == ("No finished run yet of CF-EWC: a claim that its numbers could turn reads "
                        "pending on this set.")
    few = claims({m: whole[m] for m in ("ppo", "cpo")}, "ant").splitlines()  # 15 unknowns: too many to try
    assert [line.split(" | ")[3] for line in few[2:8]] == ["pending"] * 6


def test_per_task_cells_are_the_seed_mean_of_each_runs_metrics_beside_the_appendix():
    from study.paper import paper_results
    from study.pages import per_task_table, runs_by_set, table5

    groups = runs_by_set(RESULTS)["P"]
    text = per_task_table("halfcheetah", groups)
    row = next(line for line in text.splitlines() if line.startswith("| PPO | nominal |")).split(" | ")
    mine = sum(r.metrics["per_task"]["nominal"]["final_return_paper_unit"] for r in groups["ppo"]) / len(groups["ppo"])
    paper = paper_results()["per_task"]["halfcheetah"]["final"]["ppo"]["nominal"]
    assert row[2] == f"{paper[0]:.1f} ± {paper[1]:.1f}" and row[3] == f"{mine:.1f}"
    assert row[4] == f"{(mine - paper[0]) / paper[1]:+.2f} {'✓' if abs(mine - paper[0]) <= 2 * paper[1] else '✗'}"
    assert len([line for line in text.splitlines() if line.startswith("| ")]) == 1 + 8 * 3  # the header, then methods x tasks
    block = table5("halfcheetah", groups).splitlines()
    assert [line.split(" | ")[0] for line in block[2:]] == ["| PPO", "| +EWC", "| +EWC+Cost Fisher", "| +EWC+Safe Reward"]


def test_the_outside_list_holds_every_cell_the_tables_mark_and_every_ratio_above_its_bar():
    """HalfCheetah's set S: each ✗ of the overall and per-task tables is one row of the list, each
    method whose curve distance ratio passes RATIO_WELL_ABOVE one more, and nothing else is."""
    from study import curves
    from study.paper import DISPLAY
    from study.pages import RATIO_WELL_ABOVE, outside_table, per_task_table, runs_by_set, wide_table

    groups = runs_by_set(RESULTS)["S"]
    rows = [[c.strip() for c in line.split("|")[1:-1]] for line in outside_table("halfcheetah", groups).splitlines()[2:]]
    per_task = [[c.strip() for c in line.split("|")[1:-1]] for line in per_task_table("halfcheetah", groups).splitlines()[2:]
                if line.startswith("| ")]
    marked = {(r[0], r[1], name) for r in per_task
              for name, z in (("final reward", r[4]), ("forgetting", r[7]), ("total cost", r[10])) if z.endswith("✗")}
    assert {(r[0], r[1], r[2]) for r in rows if r[1] not in ("overall", "whole run")} == marked
    wide = [[c.strip() for c in line.split("|")[1:-1]] for line in wide_table("halfcheetah", groups)[0].splitlines()[2:]]
    overall = {(r[0], name) for r in wide for name, z in (("Final reward", r[4]), ("Normalized forgetting", r[7]),
                                                           ("Total cost (paper unit)", r[10])) if z.endswith("✗")}
    assert {(r[0], r[2]) for r in rows if r[1] == "overall"} == overall and overall
    dist = curves.distance_table("halfcheetah", groups)
    above = {DISPLAY[m] for m in dist.loc[dist["ratio"] > RATIO_WELL_ABOVE, "method"]}
    assert {r[0] for r in rows if r[1] == "whole run"} == above and above
    order = [r[0] for r in rows]
    assert order == sorted(order, key=[DISPLAY[m] for m in groups].index)  # grouped by method, in the tables' order
    assert outside_table("halfcheetah", {}).startswith("(no method")


def test_table4_sets_each_location_beside_the_papers_row():
    from study.pages import runs_by_set, table4

    sets = runs_by_set(RESULTS)
    rows = [line.split(" | ") for line in table4(sets, ["L/P"]).splitlines()[2:]]
    assert rows[0][:3] == ["| L", "loss", "2"] and rows[0][3] == "2036.6 ± 555.9"  # the paper's "Loss Function" row
    safe_ewc = [r.metrics["overall"]["final_return_paper_unit"] for r in sets["P"]["safe_ewc"]]
    assert rows[1][:3] == ["| P", "reward", str(len(safe_ewc))] and rows[1][3] == "1631.3 ± 240.6"
    assert rows[1][4].startswith(f"{sum(safe_ewc) / len(safe_ewc):.1f} ± ")


@pytest.mark.parametrize("n_ours", [1, 3])
def test_chance_within_is_the_rate_simulated_seeds_of_one_law_fall_within_2_paper_stds(n_ours):
    """The t model against a simulation: n runs and the paper's 5 seeds drawn from one normal law,
    the band the paper's np.std (ddof 0) of its 5."""
    import numpy as np

    from study.pages import chance_within

    draws = np.random.default_rng(0).normal(size=(400_000, 5 + n_ours))
    paper, ours = draws[:, :5], draws[:, 5:].mean(axis=1)
    simulated = np.mean(np.abs(ours - paper.mean(axis=1)) <= 2 * paper.std(axis=1))
    assert chance_within(n_ours) == pytest.approx(simulated, abs=0.003)
    assert chance_within(1) == pytest.approx(0.822, abs=0.001)  # one seed: 18% outside by chance alone


def test_continual_worlds_outside_list_and_sentence_name_the_success_rate_as_table_3_does():
    """Table 3 prints the success rate where Tables 1-2 print the final reward: an overall
    success cell outside the band is named so in the outside list and the sentence."""
    from study.pages import outside_table, runs_by_set, within_sentence

    groups = runs_by_set(ROOT / "results" / "cw_paper")["P"]
    success = {"safe_ewc": groups["safe_ewc"]}  # its success rate lies beyond 2 stds on three seeds
    rows = [[c.strip() for c in line.split("|")[1:-1]] for line in outside_table("continual_world", success).splitlines()[2:]]
    assert ["Safe EWC", "overall", "Success rate"] in [r[:3] for r in rows]
    assert "Safe EWC's success rate (+" in within_sentence("continual_world", success)
    assert "final reward" not in within_sentence("continual_world", success).lower()
    assert "Final reward" not in outside_table("continual_world", success)


@pytest.mark.parametrize("env", ["halfcheetah", "ant", "continual_world"])
def test_the_released_band_over_the_papers_5_seeds_gives_back_its_tables(env):
    """The band rule the released seeds are tested against is the paper's: over seeds 0-4 it gives
    Table 1-3's overall cells (the normalized forgetting's std: the per-seed std the comparison
    uses) and every per-task cell of the appendix."""
    from study.paper import paper_per_task
    from study import curves
    from study.beside_paper import paper_row
    from study.pages import paper_band

    tasks = list(dict.fromkeys(curves.RELEASED_SEQUENCES[env][0]))
    printed = 5e-3 if env == "continual_world" else 2e-3  # Table 3 prints two decimals
    appendix = paper_per_task(env)
    for algo in ("ppo", "safe_ewc"):
        per_task, overall = paper_band(env, curves.released_seed_metrics(env, algo), [0, 1, 2, 3, 4], tasks)
        table = paper_row(env, algo)
        for metric in ("final", "total_cost", "normalized_forgetting"):
            assert overall[metric] == pytest.approx(table[metric], rel=3e-3, abs=printed), (algo, metric)
        for (task, metric), cell in per_task.items():
            assert cell == pytest.approx(appendix[metric][algo][task], rel=2e-3, abs=6e-3), (algo, task, metric)


def test_chance_table_sets_our_count_beside_the_t_model_and_the_released_seeds():
    from study.pages import chance_table, chance_within, per_task_cells, runs_by_set

    groups = runs_by_set(RESULTS)["P"]
    rows = [line.split(" | ") for line in chance_table("halfcheetah", groups).splitlines()[2:]]
    cells = [c for c in per_task_cells("halfcheetah", groups) if c["paper"] and c["paper"][1] and c["ours"] is not None]
    within = sum(abs(c["ours"] - c["paper"][0]) <= 2 * c["paper"][1] for c in cells)
    assert rows[0][2].startswith(f"{within} of {len(cells)} ")
    assert rows[0][3].startswith(f"{sum(chance_within(c['seeds']) for c in cells):.1f} ± ")
    assert rows[1][2].startswith("24 of 24 ")  # the overall cells, as the within sentence counts them
    # HalfCheetah's released seeds 5-9 against the band of 0-4, and leave-one-out where a method has no more
    assert rows[2][1].endswith("the band of 4 others or 5 others")


def test_attempts_table_sets_each_released_exp_replay_seed_beside_ours_at_its_visit_ends():
    from study import curves
    from study.pages import attempts_table, runs_by_set

    # seed 0 alone (the set's other seeds land over time; each adds a row of its own)
    groups = {m: [r for r in runs if r.seed == 0] for m, runs in runs_by_set(ROOT / "results" / "ant_paper")["P"].items()}
    rows = {r[1]: r for r in (line.split(" | ") for line in attempts_table("ant", {"P": groups}).splitlines()[2:])}
    assert list(rows) == [f"released seed {s}" for s in range(5)] + ["ours, seed 0"]  # only the method without a paper row
    logs = curves.released_curves("ant", "exp_replay", attempts=True)
    assert rows["released seed 1"][2:6] == ["104", f"{logs[1]['score'].iloc[49]:.0f}", f"{logs[1]['score'].iloc[99]:.0f}", "-"]
    finished = curves.released_seed_metrics("ant", "exp_replay")[3][1]
    assert rows["released seed 3"][-3] == f"{finished['final_return_paper_unit']:.0f}"
    ours = groups["exp_replay"][0]
    assert rows["ours, seed 0"][10] == f"{curves.run_curve(ours)['score'].iloc[399]:.0f}"
    assert rows["ours, seed 0"][-3] == f"{ours.metrics['overall']['final_return_paper_unit']:.0f}"
    # two sets named: the released seeds once, each of ours labelled by its set
    both = attempts_table("ant", {"P": groups, "A": groups}).splitlines()[2:]
    assert [r.split(" | ")[1] for r in both][-7:] == [f"released seed {s}" for s in range(5)] + [
        "ours (P), seed 0", "ours (A), seed 0"]


def test_the_seed_table_sets_each_sides_seed_spread_alone_beside_the_other():
    """Continual World's paper ± runs over tasks and seeds together; the seed table gives each
    side's mean ± sample std over its seeds alone, by hand here."""
    import numpy as np

    from study.pages import released_seeds, runs_by_set, seeds_table

    groups = runs_by_set(ROOT / "results" / "halfcheetah_paper")["P"]
    text = seeds_table("halfcheetah", groups)
    header = [c.strip() for c in text.splitlines()[0].split("|")[1:-1]]
    row = next([c.strip() for c in line.split("|")[1:-1]] for line in text.splitlines() if line.startswith("| PPO |"))
    cells = dict(zip(header, row))
    theirs = released_seeds("halfcheetah")["ppo"]["final"]
    assert cells["final reward: paper's seeds"] == (f"{min(theirs):.0f} to {max(theirs):.0f} "
                                                    f"({np.mean(theirs):.0f} ± {np.std(theirs, ddof=1):.0f})")
    mine = [r.metrics["overall"]["final_return_paper_unit"] for r in groups["ppo"]]
    assert cells["final reward: ours"].endswith(f"({np.mean(mine):.0f} ± {np.std(mine, ddof=1):.0f})")
    assert "the seed spread alone" in text


def test_the_visit_scores_table_sets_each_seeds_visit_ends_beside_the_released_range():
    """Ant's PPO-Lag: each seed's logged return at the last epoch of each visit (run_curve) and the
    released seeds' range there, ✗ where a seed lies outside it."""
    from study import curves
    from study.pages import runs_by_set, visit_scores_table

    sets = runs_by_set(ROOT / "results" / "ant_paper")
    rows = {line.split("|")[1].strip(): [c.strip() for c in line.split("|")[2:-1]]
            for line in visit_scores_table("ant", sets, "P/ppo_lag").splitlines()[2:]}
    seed0 = next(r for r in sets["P"]["ppo_lag"] if r.seed == 0)
    third = curves.run_curve(seed0)["score"].iloc[149]
    released = [c["score"].iloc[149] for c in curves.released_curves("ant", "ppo_lag").values()]
    assert rows["return: released seeds"][2] == f"{min(released):.0f} to {max(released):.0f}"
    mark = "" if min(released) <= third <= max(released) else " ✗"
    assert rows["return: our seed 0"][2] == f"{third:.0f}{mark}" and len(rows["return: our seed 0"]) == 8
    assert "(no finished run" in visit_scores_table("ant", sets, "P/nope")
