"""The config groups as the code lists them: from their files, so a new file needs no list edited."""

import pytest
from omegaconf import OmegaConf

from safecrl.paths import CONFIG_PATH
from safecrl.presets import display_names, options


def test_a_groups_options_are_its_files():
    assert options("continual_mechanism") == sorted(p.stem for p in (CONFIG_PATH / "continual_mechanism").glob("*.yaml"))
    assert {"ppo", "cf_ewc", "ppo_si"} <= set(options("algo"))
    with pytest.raises(ValueError, match="no config group 'algos'"):
        options("algos")


def test_every_preset_names_itself_once():
    names = display_names()
    assert set(names) == set(options("algo"))
    for preset in names:  # set in the file itself: a preset built on another does not inherit its name
        assert OmegaConf.load(CONFIG_PATH / "algo" / f"{preset}.yaml").get("display_name"), preset
    assert len(set(names.values())) == len(names)
    assert names["ppo_si"] == "PPO+SI" and names["exp_replay"] == "Exp. Replay"
