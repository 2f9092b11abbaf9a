"""Curves beside the released logs: the stored logs are the paper's (they give back its
tables), the distance is what its formula says, and it tells methods apart."""

import importlib.util
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from safecrl.metrics import notebook_metrics
from study.paper import paper_results
from study import curves
from study.pages import first_epoch_table, runs_by_set

ROOT = Path(__file__).resolve().parent.parent
SEQ = ["nominal", "back", "nominal", "front", "back", "nominal", "front", "nominal"]
CW = ["faucet-close", "button-press", "drawer-close"] * 2


@pytest.mark.parametrize("benchmark,algo,tasks,epochs_per_task", [
    ("halfcheetah", "ppo", SEQ, 50), ("halfcheetah", "safe_ewc", SEQ, 50),
    ("ant", "cpo", SEQ, 50), ("continual_world", "ppo_lag", CW, 100)])
def test_stored_released_logs_give_back_the_papers_table(benchmark, algo, tasks, epochs_per_task):
    """The notebook's formulas on the stored curves (Safe EWC's shaping added back) give the
    paper's final reward (success) and total cost cells: the data is the paper's own."""
    score = curves.score_name(benchmark)
    finals, costs = [], []
    for seed, curve in sorted(curves.released_curves(benchmark, algo).items()):
        if seed > 4:
            continue
        table = pd.DataFrame({"task_index": np.arange(len(curve)) // epochs_per_task,
                              score: curve["score"].to_numpy(), "cost": curve["cost"].to_numpy()})
        per_task, _ = notebook_metrics(table, dict(enumerate(tasks)), score)
        finals.append([per_task[t]["final_return_paper_unit"] for t in dict.fromkeys(tasks)])
        costs.append([per_task[t]["total_cost_paper_unit"] for t in dict.fromkeys(tasks)])
    paper = paper_results()["main"][benchmark][algo]
    assert np.mean(finals) == pytest.approx(paper["final"][0], rel=2e-3, abs=0.01)
    assert np.mean(costs) == pytest.approx(paper["total_cost"][0], rel=2e-3)


def test_the_appendixs_continual_world_button_and_drawer_columns_hold_each_others_values():
    """Recomputed from the released logs (task order faucet-close, button-press, drawer-close),
    the appendix's per-task table matches every cell of the seven methods once its Button and
    Drawer columns are swapped, and misses most of them as printed."""
    from study.paper import paper_per_task

    printed, corrected = paper_results()["per_task"]["continual_world"], paper_per_task("continual_world")
    keys = {"final": "final_return_paper_unit", "forgetting": "forgetting_paper_unit",
            "total_cost": "total_cost_paper_unit"}
    matches = {"printed": 0, "corrected": 0}
    cells = 0
    for algo in corrected["final"]:
        per_seed = []
        for seed, curve in sorted(curves.released_curves("continual_world", algo).items()):
            table = pd.DataFrame({"task_index": np.arange(len(curve)) // 100,
                                  "success": curve["score"].to_numpy(), "cost": curve["cost"].to_numpy()})
            per_seed.append(notebook_metrics(table, dict(enumerate(CW)), "success")[0])
        for metric, key in keys.items():
            for task in ("faucet-close", "button-press", "drawer-close"):
                ours = np.mean([p[task][key] for p in per_seed])
                close = (lambda cell: ours == pytest.approx(cell[0], rel=1e-4, abs=0.006))  # noqa: E731
                cells += 1
                matches["corrected"] += close(corrected[metric][algo][task])
                matches["printed"] += close(printed[metric][algo][task])
    assert cells == 7 * 3 * 3 and matches["corrected"] == cells
    assert matches["printed"] < cells / 2, matches


def test_distance_is_the_rms_of_the_scaled_differences_over_epochs_and_metrics():
    s_score, s_cost = curves.scales("ant")
    a = pd.DataFrame({"score": [0.0, 10.0, 20.0], "cost": [1.0, 2.0, 3.0]}).rename_axis("epoch")
    b = pd.DataFrame({"score": [5.0, 10.0, 30.0, 99.0], "cost": [1.0, 4.0, 3.0, 99.0]}).rename_axis("epoch")
    by_hand = math.sqrt(((5 / s_score) ** 2 + (2 / s_cost) ** 2 + (10 / s_score) ** 2) / 3 / 2)
    assert curves.distance(a, b, "ant") == pytest.approx(by_hand)  # epoch 3 is not in a: left out
    assert curves.distance(a, a, "ant") == 0.0


def test_reference_distances_compare_like_with_like():
    # HalfCheetah's PPO has seeds 5-9 beyond the paper's: n of them against the mean of 0-4
    seeds = curves.released_curves("halfcheetah", "ppo")
    refs = curves.reference_distances("halfcheetah", "ppo", 2)
    assert len(refs) == 10
    paper_mean = sum(seeds[s] for s in range(5)) / 5
    assert refs[0] == pytest.approx(curves.distance((seeds[5] + seeds[6]) / 2, paper_mean, "halfcheetah"))
    # Ant has 5 seeds: leave-one-out, scaled to a 1-seed-against-5 comparison
    ant = curves.released_curves("ant", "ppo")
    refs = curves.reference_distances("ant", "ppo", 1)
    others = sum(ant[s] for s in range(1, 5)) / 4
    like = math.sqrt((1 + 1 / 5) / (1 + 1 / 4))
    assert len(refs) == 5 and refs[0] == pytest.approx(like * curves.distance(ant[0], others, "ant"))
    # five of ours against the five released: no split of five gives two means of five, so four
    # against the one left out, scaled to a 5-against-5 comparison
    refs = curves.reference_distances("ant", "ppo", 5)
    like = math.sqrt((1 / 5 + 1 / 5) / (1 / 4 + 1))
    # HalfCheetah at five: one choice of five re-runs would be one draw, so every split of all
    # ten released seeds into two fives (126, each pair once) is the yardstick
    fives = curves.reference_distances("halfcheetah", "ppo", 5)
    assert len(fives) == 126 and fives[-1] == pytest.approx(curves.distance(
        (seeds[0] + seeds[6] + seeds[7] + seeds[8] + seeds[9]) / 5, sum(seeds[s] for s in range(1, 6)) / 5,
        "halfcheetah"))
    first_four = sum(ant[s] for s in range(4)) / 4
    assert len(refs) == 5 and refs[0] == pytest.approx(like * curves.distance(first_four, ant[4], "ant"))


def test_a_released_seed_sits_near_its_methods_own_noise_and_a_shifted_one_does_not():
    """The ratio can fail: the released re-runs (seeds 5-9) score 1 by construction (they are the
    reference), the same seed with its return raised by one scale of the benchmark (about 1,000)
    well above it."""
    seeds = curves.released_curves("halfcheetah", "cppo_pid")
    paper_mean = sum(seeds[s] for s in range(5)) / 5
    refs = np.mean(curves.reference_distances("halfcheetah", "cppo_pid", 1))
    own = np.mean([curves.distance(seeds[s], paper_mean, "halfcheetah") for s in range(5, 10)])
    assert own / refs == pytest.approx(1.0)
    shifted = seeds[5].assign(score=seeds[5]["score"] + 1.0 * curves.scales("halfcheetah")[0])
    assert curves.distance(shifted, paper_mean, "halfcheetah") / refs > 2


def test_set_p_methods_are_nearest_their_own_released_method_or_one_it_cannot_be_told_from():
    sets = runs_by_set(ROOT / "results" / "halfcheetah_paper")
    near = curves.nearest_table("halfcheetah", sets["P"]).set_index("method")
    for algo in ("cpo", "ppo_lag", "exp_replay", "safe_ewc"):
        assert near.loc[algo, "match"] == "same", algo
    # CPPO-PID's own released curve and Safe EWC's lie about as near it (0.127 and 0.127 at seeds 0-3)
    assert near.loc["cppo_pid", "match"] in ("same", "within released noise")
    assert near.loc["ppo", "match"] == "within released noise"  # PPO's nearest is CF-EWC (PPO in the released code)
    dist = curves.distance_table("halfcheetah", sets["P"]).set_index("method")
    assert (dist["ratio"] < 2).all()
    # like with like: the released seeds 5-9 (HalfCheetah's re-runs), n at a time, against 0-4;
    # at n = 5, every split of the ten into two fives; CF-EWC has no re-runs: leave-one-out
    def splits(algo, n):
        if algo == "cf_ewc":
            return math.comb(5, min(n, 4))
        return math.comb(5, n) if n < 5 else math.comb(9, 4)
    assert (dist["released splits"] == [splits(a, n) for a, n in zip(dist.index, dist["seeds"])]).all()


def test_identical_released_methods_are_named_the_same_computation():
    assert curves.same_computation("halfcheetah", "ppo_ewc", "safe_ewc_loss")
    assert curves.same_computation("ant", "cf_ewc", "ppo_ewc")
    assert not curves.same_computation("ant", "ppo", "ppo_ewc")
    table = curves.released("halfcheetah")
    loss = table[table["algo"] == "safe_ewc_loss"].set_index(["seed", "epoch"])
    ewc = table[table["algo"] == "ppo_ewc"].set_index(["seed", "epoch"])
    # the released Table 4 "loss" run equals PPO+EWC epoch for epoch (its penalty is a constant)
    assert np.allclose(loss["return"], ewc.loc[loss.index, "return"])


def test_released_first_epochs_group_the_methods_of_one_width():
    """The released scripts seed torch before building their networks, so the first epoch (the
    initial policy's) is a fingerprint of the width. It gives back the paper's tables' widths on
    HalfCheetah and Continual World, and on Ant puts CPPO-PID (128 in the table) with PPO-Lag (64)."""
    groups = {b: curves.first_epoch_groups(b) for b in ("halfcheetah", "ant", "continual_world")}

    def group_of(benchmark, algo):
        return next(members for members, _ in groups[benchmark] if algo in members)

    assert group_of("halfcheetah", "cpo") == ["cpo"]  # 128; every other method 32
    assert set(group_of("halfcheetah", "ppo")) >= {"ppo", "ppo_lag", "cppo_pid", "ppo_ewc", "safe_ewc", "cf_ewc"}
    assert set(group_of("continual_world", "ppo")) == {"ppo", "cppo_pid", "exp_replay"}  # 32
    assert set(group_of("continual_world", "ppo_lag")) == {"ppo_lag", "ppo_ewc", "safe_ewc", "cf_ewc"}  # 128
    assert set(group_of("ant", "ppo_lag")) == {"ppo_lag", "cppo_pid", "ppo_ewc", "safe_ewc", "cf_ewc"}
    assert set(group_of("ant", "ppo")) == {"ppo", "exp_replay"}  # 32, Exp. Replay on PPO's numbers
    values = dict(next(g for g in groups["ant"] if "ppo" in g[0])[1])
    assert values[3] == pytest.approx(-480.088, abs=1e-3) and len(values) == 5  # every seed, not Exp. Replay's one


def test_a_one_seed_method_cannot_make_full_runs_one_group(monkeypatch):
    """Exp. Replay's released log has one seed: two full methods that agree with it there but
    not on the other seeds must stay apart (a group is joined on every seed its methods hold)."""
    rows = [{"algo": "a_replay", "seed": 3, "epoch": 0, "return": 5.0}]
    rows += [{"algo": "b_full", "seed": s, "epoch": 0, "return": v} for s, v in enumerate([1.0, 2.0, 3.0, 5.0, 4.0])]
    rows += [{"algo": "c_full", "seed": s, "epoch": 0, "return": v} for s, v in enumerate([9.0, 8.0, 7.0, 5.0, 6.0])]
    rows += [{"algo": "d_same", "seed": s, "epoch": 0, "return": v} for s, v in enumerate([1.0, 2.0, 3.0, 5.0, 4.0])]
    monkeypatch.setattr(curves, "released", lambda benchmark: pd.DataFrame(rows))
    groups = [members for members, _ in curves.first_epoch_groups("toy")]
    assert ["b_full", "d_same"] in [[m for m in g if m != "a_replay"] for g in groups]
    assert not any({"b_full", "c_full"} <= set(g) for g in groups)


def test_first_epoch_table_marks_a_released_group_our_runs_split_by_width():
    sets = runs_by_set(ROOT / "results" / "ant_paper")
    table = first_epoch_table("ant", sets["P"]).splitlines()
    rows = [line for line in table if "PPO-Lag" in line]
    assert len(rows) == 1 and "CPPO-PID 128x128" in rows[0] and "PPO-Lag 64x64" in rows[0]
    assert "-248.7, -357.1, -411.8, -479.4, -488.9" in rows[0]  # the released first epochs, seeds 0-4
    assert rows[0].rstrip(" |").endswith("✗")
    cheetah = first_epoch_table("halfcheetah", runs_by_set(ROOT / "results" / "halfcheetah_paper")["P"])
    cpo_row = next(line for line in cheetah.splitlines() if line.startswith("| CPO "))
    assert "✗" not in cheetah and cheetah.count("✓") == 1 and cpo_row.rstrip(" |").endswith("-")


def test_released_exp_replay_attempts_are_kept_apart_from_the_logs_behind_the_tables():
    """Exp. Replay's Ant runs mostly ended early: code/results holds seed 3 (the one that finished,
    400 epochs), the released runs/ folder the others as far as they got. The tables' curves are
    code/results' alone; the attempts come only when asked for."""
    assert sorted(curves.released_curves("ant", "exp_replay")) == [3]
    attempts = curves.released_curves("ant", "exp_replay", attempts=True)
    assert {seed: len(c) for seed, c in attempts.items()} == {0: 123, 1: 104, 2: 147, 3: 400, 4: 281}
    assert attempts[3].equals(curves.released_curves("ant", "exp_replay")[3])
    assert set(curves.released("ant")["source"]) == {"results"}
    # a figure's band is the mean over the seeds that logged each epoch
    mean, std = curves.released_band("ant", "exp_replay")
    assert mean["score"].iloc[0] == pytest.approx(np.mean([c["score"].iloc[0] for c in attempts.values()]))
    assert mean["score"].iloc[399] == pytest.approx(attempts[3]["score"].iloc[399]) and std["score"].iloc[399] == 0


def test_released_ewc_consolidates_every_million_steps_twice_a_continual_world_task():
    """The released EWC scripts consolidate every ``--task-length`` steps (default 1,000,000, the
    MuJoCo tasks' length), whatever the env's own task length: on Continual World (2M-step tasks)
    the logged penalty starts mid-way through the first task, at epoch 50, not at its end (100)."""
    for benchmark in ("ant", "continual_world"):
        for algo in ("ppo_ewc", "cf_ewc", "safe_ewc"):
            for seed, log in curves.released_updates(benchmark, algo).items():
                penalty = log["ewc_penalty"].fillna(0).to_numpy()
                assert np.flatnonzero(penalty)[0] == 50, (benchmark, algo, seed)


def test_released_ppo_ewc_and_cf_ewc_part_only_once_a_cost_weighted_fisher_differs():
    """The released penalty's gradient is zero only up to rounding, and the rounding depends on
    the Fisher. CF-EWC's Fisher weights each sample by 1 / (1 + cost), so it equals PPO+EWC's
    until a consolidated epoch holds cost: the two logs are identical epoch for epoch until then
    (seed 0 on Continual World: 400 epochs), and part within two epochs after it."""
    for benchmark in ("ant", "continual_world"):
        ewc, cf = curves.released_updates(benchmark, "ppo_ewc"), curves.released_updates(benchmark, "cf_ewc")
        costs = {s: c["cost"].to_numpy() for s, c in curves.released_curves(benchmark, "ppo_ewc").items()}
        parted = []
        for seed in sorted(cf):
            a, b = ewc[seed]["kl"].to_numpy(), cf[seed]["kl"].to_numpy()
            first_cost = next(e for e in range(49, len(a), 50) if costs[seed][e] > 0)
            first_apart = int(np.flatnonzero(a != b)[0])
            assert first_cost + 1 <= first_apart <= first_cost + 2, (benchmark, seed, first_cost, first_apart)
            parted.append(first_apart)
        if benchmark == "continual_world":
            assert parted == [400, 100, 50, 50, 50]


def _study_module(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "study" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_released_seed_ranks_read_the_visit_ends_and_test_the_seeds_as_groups():
    """study/released_seed_ranks.py: a cell is the mean of the curve at the visits' last epochs,
    and the Friedman test asks whether the seeds rank alike across the methods (not the methods
    across the seeds)."""
    ranks = _study_module("released_seed_ranks")
    means = ranks.visit_end_means("ant", 5, 8)
    assert means.shape == (5, 7)
    curve = curves.released_curves("ant", "ppo")[2]["score"]
    assert means.loc[2, "ppo"] == pytest.approx(np.mean([curve.iloc[e] for e in (249, 299, 349, 399)]))
    # HalfCheetah's released re-runs (seeds 5-9) are not the paper's seeds and stay out
    assert list(ranks.visit_end_means("halfcheetah", 5, 8).index) == [0, 1, 2, 3, 4]
    assert len(curves.released_curves("halfcheetah", "ppo")) > 5
    # seeds ranked alike by every method, methods in a different order for every seed
    rng = np.random.default_rng(0)
    alike = pd.DataFrame([[10.0 * seed + rng.random() for _ in range(7)] for seed in range(5)])
    assert ranks.seed_rank_agreement(alike).pvalue < 0.001
    # the same table read the other way (methods as the groups) shows no agreement
    assert ranks.seed_rank_agreement(alike.T).pvalue > 0.05
