"""Every option of every config group composes and passes the config check."""

from pathlib import Path

import pytest
from omegaconf import OmegaConf

from safecrl.config_check import check_config

from conftest import CONF_DIR

GROUPS = ["env", "task_sequence", "algo", "safety_mechanism", "continual_mechanism", "experiment",
          "logger"]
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
    cfg = compose_cfg([])  # PPO with the paper's tuned HalfCheetah numbers
    assert (list(cfg.algo.hidden_sizes), cfg.algo.batch_size, cfg.algo.update_iters) == ([32, 32], 256, 44)
    cfg = compose_cfg(["tuned=none"])  # without them: the reference library's defaults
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


PRESETS = ["ppo", "cpo", "ppo_lag", "cppo_pid", "ppo_ewc", "exp_replay", "safe_ewc", "cf_ewc"]
MECHANISMS = {  # preset -> (base, safety mechanism, continual mechanism) targets
    "ppo": ("PPO", "NoSafety", "NoContinual"),
    "cpo": ("TRPO", "CPO", "NoContinual"),
    "ppo_lag": ("PPO", "Lagrangian", "NoContinual"),
    "cppo_pid": ("PPO", "PIDLagrangian", "NoContinual"),
    "ppo_ewc": ("PPO", "NoSafety", "EWC"),
    "exp_replay": ("PPO", "NoSafety", "ExperienceReplay"),
    "safe_ewc": ("PPO", "RewardShaping", "EWC"),
    "cf_ewc": ("PPO", "NoSafety", "CostFisherEWC"),
}


@pytest.mark.parametrize("preset", PRESETS)
def test_presets_pick_a_base_and_one_mechanism_of_each_group(compose_cfg, preset):
    cfg = compose_cfg([f"algo={preset}"])
    names = tuple(cfg[k]._target_.rsplit(".", 1)[1]
                  for k in ("algo", "safety_mechanism", "continual_mechanism"))
    assert names == MECHANISMS[preset]


@pytest.mark.parametrize("env,preset,expected", [
    ("halfcheetah", "ppo", {"algo.hidden_sizes": [32, 32], "algo.batch_size": 256, "algo.update_iters": 44}),
    ("halfcheetah", "cpo", {"algo.hidden_sizes": [128, 128], "algo.critic_lr": 1e-3,
                            "algo.target_kl": 0.01, "safety_mechanism.step_fraction": 0.653}),
    ("halfcheetah", "ppo_lag", {"algo.batch_size": 128, "safety_mechanism.multiplier_lr": 0.034}),
    ("halfcheetah", "safe_ewc", {"algo.update_iters": 36, "continual_mechanism.lam": 12.926,
                                 "safety_mechanism.beta": 5.0}),
    ("ant", "cppo_pid", {"algo.hidden_sizes": [128, 128], "algo.batch_size": 256}),
    ("ant", "cf_ewc", {"algo.hidden_sizes": [64, 64], "continual_mechanism.lam": 11.24,
                       "algo.update_iters": 35}),
    ("ant", "cpo", {"safety_mechanism.step_fraction": 0.718}),
])
def test_tuned_numbers_apply_to_their_env_and_algo(compose_cfg, env, preset, expected):
    cfg = compose_cfg([f"env={env}", f"algo={preset}"])
    for key, value in expected.items():
        got = OmegaConf.select(cfg, key)
        assert (list(got) if isinstance(value, list) else got) == value, key


def test_command_line_beats_tuned_numbers_and_other_mechanisms_still_compose(compose_cfg):
    cfg = compose_cfg(["algo=safe_ewc", "algo.batch_size=512", "continual_mechanism.lam=2.0"])
    assert cfg.algo.batch_size == 512 and cfg.continual_mechanism.lam == 2.0
    # the tuned EWC lambda and beta do not get in the way of other mechanism choices
    cfg = compose_cfg(["algo=safe_ewc", "safety_mechanism=lagrangian", "continual_mechanism=replay"])
    assert "beta" not in cfg.safety_mechanism and "lam" not in cfg.continual_mechanism


def test_an_unknown_key_is_refused_before_training_with_the_nearest_names(compose_cfg):
    from safecrl.config_check import ConfigError, check_config

    with pytest.raises(ConfigError, match=r"algo\.lr: not a key of PPO; did you mean actor_lr or critic_lr or lr_schedule or lr_schedule_steps\?"):
        check_config(compose_cfg(["+algo.lr=1"]))
    with pytest.raises(ConfigError, match=r"safety_mechanism\.multiplier_rate: .*did you mean multiplier_lr"):
        check_config(compose_cfg(["algo=ppo_lag", "+safety_mechanism.multiplier_rate=0.1"]))


@pytest.mark.parametrize("env", ["halfcheetah", "ant", "continual_world"])
def test_every_preset_and_convention_set_passes_the_key_check(compose_cfg, env):
    from safecrl.config_check import check_config

    for algo in ["ppo", "trpo", "cpo", "ppo_lag", "cppo_pid", "ppo_ewc", "exp_replay", "safe_ewc", "cf_ewc"]:
        for conventions in ("safecrl", "paper_code"):
            check_config(compose_cfg([f"env={env}", f"algo={algo}", f"conventions={conventions}"]))


def test_a_conventions_file_of_ones_own_must_start_from_safecrls(compose_cfg, tmp_path):
    from safecrl.config_check import ConfigError, check_config

    (tmp_path / "conventions").mkdir()
    (tmp_path / "conventions" / "mine.yaml").write_text("algo:\n  action_clip: false\n")
    (tmp_path / "conventions" / "good.yaml").write_text("defaults:\n  - safecrl\n  - _self_\nalgo:\n  action_clip: false\n")
    search = f"hydra.searchpath=[file://{tmp_path}]"
    with pytest.raises(ConfigError, match=r"conventions: lacks algo.lr_schedule, .*defaults: \[safecrl, _self_\]"):
        check_config(compose_cfg(["conventions=mine", search]))
    good = compose_cfg(["conventions=good", search])
    check_config(good)
    assert good.algo.action_clip is False and good.algo.obs_clip == 5.0
