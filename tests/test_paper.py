"""The paper's results as package data: equal to the tables of the paper's LaTeX."""

from pathlib import Path

import pytest

from study.paper import paper_results, transcribe

TEX = (Path(__file__).parent / "data" / "paper_tables.tex").read_text()


def test_the_package_data_is_the_papers_tables():
    assert transcribe(TEX) == paper_results()


@pytest.mark.parametrize("path,expected", [
    (("main", "halfcheetah", "safe_ewc", "final"), [1631.3, 240.6]),   # Table 1, bold row
    (("main", "halfcheetah", "exp_replay", "total_cost"), [666.7, 1181.9]),
    (("main", "ant", "cf_ewc", "normalized_forgetting"), 0.006),        # Table 2
    (("main", "continual_world", "cppo_pid", "normalized_forgetting"), -0.618),  # Table 3
    (("per_task", "halfcheetah", "total_cost", "ppo", "nominal"), [20006.78, 7114.96]),
    (("per_task", "ant", "forgetting", "ppo", "front"), [602.20, 310.25]),
    (("per_task", "continual_world", "final", "cppo_pid", "faucet-close"), [0.0, 0.0]),  # "CPPO-PPID"
    (("location", "halfcheetah", "loss", "total_cost"), [6422.6, 3476.4]),  # Table 4: PPO+EWC's row
])
def test_cells_read_by_hand(path, expected):
    value = paper_results()
    for key in path:
        value = value[key]
    assert value == expected


def test_replay_has_no_ant_or_continual_world_rows():  # out of memory in the paper
    assert "exp_replay" in paper_results()["main"]["halfcheetah"]
    assert "exp_replay" not in paper_results()["main"]["ant"]
    assert "exp_replay" not in paper_results()["main"]["continual_world"]


def test_the_released_seeds_give_back_table_1():
    """The per-seed values derived from the released logs (study/released_logs.py) aggregate to
    the paper's Table 1 (final reward and total cost: the mean over seeds; the std of each seed's
    normalized forgetting is the one the comparison uses)."""
    import json

    import numpy as np

    data = Path(__file__).resolve().parent.parent / "study" / "data"
    seeds = json.loads((data / "paper_released_seeds.json").read_text())["halfcheetah"]
    nf_std = json.loads((data / "paper_nf_seed_std.json").read_text())["halfcheetah"]
    table = paper_results()["main"]["halfcheetah"]
    assert set(seeds) == set(table)
    for algo, values in seeds.items():
        assert all(len(v) == 5 for v in values.values())
        assert np.mean(values["final"]) == pytest.approx(table[algo]["final"][0], abs=0.1)
        assert np.mean(values["total_cost"]) == pytest.approx(table[algo]["total_cost"][0], abs=0.1)
        assert np.std(values["normalized_forgetting"]) == pytest.approx(nf_std[algo], abs=1e-3)
