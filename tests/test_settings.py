"""The base's settings objects (safecrl/algos/settings.py): a preset's flat keys sorted by concern."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from safecrl.algos.ppo import PPO
from safecrl.algos.settings import Networks, Schedule, split_keys
from safecrl.algos.trpo import TRPO


def test_flat_keys_go_to_their_settings_object_and_the_rest_to_the_subclass():
    settings, own = split_keys({"hidden_sizes": [8, 8], "batch_size": 32, "gamma": 0.9, "clip": 0.1})
    assert settings["networks"] == Networks(hidden_sizes=(8, 8))
    assert settings["schedule"] == Schedule(batch_size=32)
    assert settings["returns"].gamma == 0.9 and settings["optimization"].actor_lr == 3e-4
    assert own == {"clip": 0.1}


def test_a_learner_from_flat_keys_is_the_learner_from_settings_objects():
    flat = PPO.from_config(3, 2, -np.ones(2), np.ones(2), seed=4, hidden_sizes=[8, 8], batch_size=32, clip=0.1)
    built = PPO(3, 2, -np.ones(2), np.ones(2), seed=4, networks=Networks(hidden_sizes=(8, 8)),
                schedule=Schedule(batch_size=32), clip=0.1)
    assert torch.equal(flat.nets.params, built.nets.params)
    assert (flat.batch_size, flat.clip) == (built.batch_size, built.clip) == (32, 0.1)


def test_each_base_lists_the_keys_it_accepts():
    ppo, trpo = PPO.config_keys(), TRPO.config_keys()
    assert {"hidden_sizes", "batch_size", "episode_stats", "clip", "target_kl"} <= ppo
    assert {"cg_iters", "kl_action_dims"} <= trpo and "clip" not in trpo
    assert not {"obs_dim", "mechanisms", "networks", "schedule", "self"} & (ppo | trpo)


def test_a_bad_setting_names_its_key():
    with pytest.raises(ValueError, match=r"algo.episode_stats='mean': allowed: window, epoch_running_mean"):
        PPO.from_config(3, 2, -np.ones(2), np.ones(2), episode_stats="mean")
    with pytest.raises(TypeError, match="hidden_size"):
        PPO.from_config(3, 2, -np.ones(2), np.ones(2), hidden_size=[8])


class KnobPPO(PPO):
    """A user's own base: one argument of its own, the rest passed on."""

    def __init__(self, *args, knob: float = 1.0, **kwargs):
        super().__init__(*args, **kwargs)
        self.knob = knob


class ShadowingPPO(PPO):
    def __init__(self, *args, batch_size: int = 64, **kwargs):
        super().__init__(*args, **kwargs)


def test_a_users_own_base_gets_its_keys_and_the_bases_from_a_trusted_package(compose_cfg, tmp_path):
    from safecrl.config_check import ConfigError
    from safecrl.runner import Runner

    from tests.conftest import TINY

    assert {"knob", "hidden_sizes"} <= KnobPPO.config_keys()
    own = ["algo._target_=tests.test_settings.KnobPPO", "+algo.knob=2.5", "task_sequence.tasks=[nominal]"]
    runner = Runner(compose_cfg(TINY + own + ["trusted_targets=[safecrl.*,tests.*]"]), tmp_path / "a")
    assert type(runner.learner).__name__ == "KnobPPO" and runner.learner.knob == 2.5
    first = next(m for m in runner.learner.actor.modules() if isinstance(m, torch.nn.Linear))
    assert first.out_features == 16  # TINY's hidden_sizes reached the base
    with pytest.raises(ConfigError, match="not in the Hydra execution whitelist"):
        Runner(compose_cfg(TINY + own), tmp_path / "b")  # tests.* is not trusted by default


def test_a_subclass_argument_named_like_a_setting_is_refused():
    with pytest.raises(TypeError, match="ShadowingPPO.__init__ takes batch_size, a key of the base's settings"):
        ShadowingPPO.from_config(3, 2, -np.ones(2), np.ones(2), batch_size=256)
