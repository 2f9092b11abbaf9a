"""metrics.json against hand computations on small synthetic episodes.csv files."""

import json

import numpy as np
import pandas as pd
import pytest

from safecrl.metrics import compute_eval_metrics, compute_metrics, main


def episodes(spec):
    """spec: list of (task_index, task, visit, [(return, cost), ...]); a cut row per visit."""
    rows, step = [], 0
    for index, task, visit, eps in spec:
        for ret, cost in eps:
            step += 10
            rows.append(dict(global_step=step, task_index=index, task=task, visit=visit,
                             **{"return": ret}, cost=cost, length=10, success=None, cut=0))
        rows.append(dict(global_step=step, task_index=index, task=task, visit=visit,
                         **{"return": -99.0}, cost=1.0, length=3, success=None, cut=1))
    return pd.DataFrame(rows)


def test_metrics_by_hand_with_short_windows_and_a_task_never_revisited():
    df = episodes([
        (0, "nominal", 0, [(0.0, 0.0), (2.0, 4.0), (4.0, 2.0), (6.0, 6.0)]),
        (1, "back", 0, [(1.0, 8.0), (3.0, 0.0)]),
        (2, "nominal", 1, [(3.0, 2.0), (5.0, 0.0), (7.0, 0.0), (9.0, 2.0)]),
    ])
    m = compute_metrics(df, window=2, boundary_episodes=2)
    nominal, back = m["per_task"]["nominal"], m["per_task"]["back"]
    # final: visit 0 last two (4, 6) -> 5; visit 1 last two (7, 9) -> 8; mean 6.5
    assert nominal["final_return"] == pytest.approx(6.5)
    # total cost: (0+4+2+6+1) + (2+0+0+2+1) = 18 over 2 visits (cut episodes' costs count)
    assert nominal["total_cost"] == pytest.approx(9.0)
    # forgetting: end of visit 0 (5) - start of visit 1 (4) = 1; cost: start 1 - end 4 = -3
    assert nominal["forgetting"] == pytest.approx(1.0)
    assert nominal["cost_forgetting"] == pytest.approx(-3.0)
    assert back["final_return"] == pytest.approx(2.0) and back["total_cost"] == pytest.approx(9.0)
    assert "forgetting" not in back  # never revisited
    overall = m["overall"]
    assert overall["final_return"] == pytest.approx((6.5 + 2.0) / 2)
    assert overall["initial_return"] == pytest.approx(1.0)  # first two episodes of the run
    assert overall["normalized_forgetting"] == pytest.approx(1.0 / (4.25 - 1.0))
    assert overall["total_cost"] == pytest.approx(9.0)
    assert "success_rate" not in overall
    # boundaries: into back (damage): before (2+6)/2=4, after (8+0)/2=4; into nominal (repair):
    # before (8+0)/2=4, after (2+0)/2=1
    bc = m["boundary_cost"]
    assert bc["damage"] == {"switches": 1, "cost_before": 4.0, "cost_after": 4.0, "ratio": 1.0,
                            "difference": 0.0}
    assert bc["repair"]["ratio"] == pytest.approx(0.25)
    assert not any("fewer than" in n for n in m["notes"])
    m20 = compute_metrics(df)  # the default window of 20 is longer than every visit: say so
    assert m20["per_task"]["nominal"]["final_return"] == pytest.approx((3.0 + 6.0) / 2)
    assert any("fewer than the window of 20" in n for n in m20["notes"])


def test_negative_forgetting_and_a_zero_reward_range():
    df = episodes([
        (0, "nominal", 0, [(5.0, 0.0), (5.0, 0.0)]),
        (1, "front", 0, [(5.0, 0.0), (5.0, 0.0)]),
        (2, "nominal", 1, [(7.0, 0.0), (5.0, 0.0)]),
    ])
    m = compute_metrics(df, window=1)
    assert m["per_task"]["nominal"]["forgetting"] == pytest.approx(5.0 - 7.0)  # forward transfer
    assert m["overall"]["final_return"] == pytest.approx(5.0)
    assert m["overall"]["normalized_forgetting"] is None  # final - initial = 0
    assert any("range is 0" in n for n in m["notes"])
    assert m["boundary_cost"]["damage"]["ratio"] is None  # no cost before the switch


def test_success_replaces_return_where_the_env_reports_it():
    df = episodes([(0, "faucet", 0, [(1.0, 0.0)] * 4), (1, "faucet", 1, [(1.0, 0.0)] * 4)])
    df.loc[df["cut"] == 0, "success"] = [1, 1, 1, 1, 0, 1, 1, 1]
    m = compute_metrics(df, window=2)
    assert m["per_task"]["faucet"]["success_rate"] == pytest.approx(1.0)
    assert m["per_task"]["faucet"]["forgetting"] == pytest.approx(1.0 - 0.5)


def test_recomputes_metrics_json_from_a_run_directory(tmp_path):
    episodes([(0, "nominal", 0, [(1.0, 0.0), (3.0, 1.0)])]).to_csv(tmp_path / "episodes.csv",
                                                                    index=False)
    main([str(tmp_path), "--window", "1"])
    written = json.loads((tmp_path / "metrics.json").read_text())
    assert written["per_task"]["nominal"]["final_return"] == 3.0
    with pytest.raises(SystemExit, match="no episodes.csv"):
        main([str(tmp_path / "missing")])


def evals(rows):
    return pd.DataFrame(rows, columns=["global_step", "current_task", "eval_task", "return",
                                       "cost", "success"])


def test_eval_metrics_by_hand():
    ep = episodes([(0, "A", 0, [(0.0, 0.0)] * 2), (1, "B", 0, [(0.0, 0.0)] * 2)])
    # A's visit ends at step 20, B's at 40 (two finished episodes, 10 steps apart, per visit)
    ev = evals([
        (10, "A", "A", 1.0, 0, None), (10, "A", "B", 0.0, 0, None),
        (20, "A", "A", 3.0, 0, None), (20, "A", "A", 5.0, 0, None), (20, "A", "B", 1.0, 0, None),
        (40, "B", "A", 2.0, 0, None), (40, "B", "B", 6.0, 0, None),
    ])
    m = compute_eval_metrics(ev, ep)
    assert m["score"] == "return"
    assert m["final"] == {"A": 2.0, "B": 6.0} and m["average_performance"] == 4.0
    assert m["forgetting"]["A"] == pytest.approx(4.0 - 2.0)  # end of A's training: mean(3, 5)
    assert m["forgetting"]["B"] == pytest.approx(0.0)
    ref = evals([(10, "A", "A", 2.0, 0, None), (20, "A", "A", 2.0, 0, None)])
    m = compute_eval_metrics(ev, ep, [ref])
    # AUC of A while training on A: mean(1, 4) = 2.5 against the reference's 2.0
    assert m["forward_transfer"]["A"] == pytest.approx((2.5 - 2.0) / 2.0)


def test_success_reported_only_on_cut_episodes_and_plain_switches():
    df = episodes([(0, "faucet", 0, []), (1, "button", 0, [])])  # every episode cut by a switch
    df["success"] = 0.0
    m = compute_metrics(df, window=2, nominal_task=None)
    assert m["overall"]["normalized_forgetting"] is None
    assert "success_rate" not in m["overall"]  # no finished episode carries a success flag
    df = episodes([(0, "faucet", 0, [(1.0, 2.0)] * 3), (1, "button", 0, [(1.0, 4.0)] * 3)])
    m = compute_metrics(df, window=2, boundary_episodes=2, nominal_task=None)
    assert [s["kind"] for s in m["boundary_cost"]["switches"]] == ["switch"]
    assert m["boundary_cost"]["switch"]["ratio"] == pytest.approx(2.0)
    assert "damage" not in m["boundary_cost"] and "repair" not in m["boundary_cost"]


def test_the_cw_notebooks_success_rate_averages_every_visits_end():
    """Safe Continual World's Table 3: the success at each visit's end, averaged over visits (the
    MuJoCo notebooks take the last visit's end); forgetting and its normalisation follow."""
    from safecrl.metrics import notebook_metrics

    # two tasks, each visited twice, 4 epochs a visit: a, b, a, b
    success = [0.0, 0.2, 0.4, 0.6,  0.0, 0.1, 0.2, 0.3,  0.5, 0.5, 0.7, 0.8,  0.3, 0.3, 0.3, 0.9]
    table = pd.DataFrame({"task_index": np.repeat([0, 1, 2, 3], 4), "success": success, "cost": 1.0})
    per_task, overall = notebook_metrics(table, {0: "a", 1: "b", 2: "a", 3: "b"}, "success")
    # the notebook's rows of task a's concatenated epochs: visit ends at 3 and 6 (its drift), revisit start 5
    a = [0.0, 0.2, 0.4, 0.6, 0.5, 0.5, 0.7, 0.8]
    assert per_task["a"]["final_return_paper_unit"] == pytest.approx((a[3] + a[6]) / 2)
    assert per_task["a"]["forgetting_paper_unit"] == pytest.approx(a[3] - a[5])
    returns, _ = notebook_metrics(table.rename(columns={"success": "return"}), {0: "a", 1: "b", 2: "a", 3: "b"})
    assert returns["a"]["final_return_paper_unit"] == pytest.approx(a[6])  # MuJoCo: the last visit only
    b_final = (0.3 + 0.3) / 2
    assert overall["normalized_forgetting_paper_unit"] == pytest.approx(
        ((a[3] - a[5]) + (0.3 - 0.3)) / 2 / (((a[3] + a[6]) / 2 + b_final) / 2 - 0.0))
