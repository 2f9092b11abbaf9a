"""The paper's results as package data: equal to the tables of the paper's LaTeX."""

from pathlib import Path

import pytest

from safecrl.paper import paper_results, transcribe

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
