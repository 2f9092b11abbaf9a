"""Every option of every config group composes and passes the config check."""

from pathlib import Path

import pytest

from safecrl.config_check import check_config

from conftest import CONF_DIR

GROUPS = ["env", "task_sequence", "algo", "safety_mechanism", "continual_mechanism", "experiment"]
OPTIONS = [(g, p.stem) for g in GROUPS for p in sorted((Path(CONF_DIR) / g).glob("*.yaml"))]


def test_every_group_has_options():
    assert {g for g, _ in OPTIONS} == set(GROUPS)


@pytest.mark.parametrize("group,option", OPTIONS)
def test_option_composes(compose_cfg, group, option):
    cfg = compose_cfg([f"{group}={option}"])
    check_config(cfg)
    for key in ("env", "task_sequence", "algo", "safety_mechanism", "continual_mechanism"):
        assert key in cfg


def test_defaults_are_the_papers_protocol(compose_cfg):
    cfg = compose_cfg([])
    assert cfg.env.id == "safecrl/DamagedHalfCheetahVelocity-v0"
    assert list(cfg.task_sequence.tasks) == ["nominal", "back", "nominal", "front", "back",
                                             "nominal", "front", "nominal"]
    assert cfg.task_sequence.steps_per_task == 1_000_000
    assert cfg.algo.steps_per_epoch == 20000 and cfg.algo.update_iters == 40
    assert cfg.algo.batch_size == 64 and list(cfg.algo.hidden_sizes) == [64, 64]
    assert cfg.algo.target_kl == 0.02 and cfg.algo.lr_schedule == "constant"
    assert cfg.safety_mechanism.cost_limit == 25


def test_ant_brings_its_threshold_and_the_same_sequence(compose_cfg):
    cfg = compose_cfg(["env=ant"])
    assert cfg.env.velocity_threshold == 2.6222
    assert len(cfg.task_sequence.tasks) == 8


def test_documented_overrides_reach_the_config(compose_cfg):
    cfg = compose_cfg(["seed=3", "env.max_episode_steps=500", "env.velocity_threshold=2.0",
                       "task_sequence.tasks=[nominal,front]", "task_sequence.steps_per_task=1000",
                       "algo.steps_per_epoch=500", "algo.update_iters=5", "algo.batch_size=32",
                       "algo.hidden_sizes=[32,32]", "num_envs=2"])
    check_config(cfg)
    assert (cfg.seed, cfg.env.max_episode_steps, cfg.num_envs) == (3, 500, 2)
    assert list(cfg.task_sequence.tasks) == ["nominal", "front"]
    assert list(cfg.algo.hidden_sizes) == [32, 32]
