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


def test_a_presets_parts_come_from_its_file_and_the_presets_it_builds_on():
    from safecrl.presets import preset_parts

    assert preset_parts("cpo") == {"base": "TRPO", "safety_mechanism": "cpo", "continual_mechanism": "none",
                                   "settings": []}
    clear = preset_parts("clear")  # built on exp_replay: its continual mechanism, its own cloning keys
    assert clear["continual_mechanism"] == "replay" and clear["base"] == "PPO"
    assert clear["settings"] == ["`continual_mechanism.policy_cloning=0.01`", "`continual_mechanism.value_cloning=true`"]


def test_the_docs_table_of_presets_is_the_config_groups():
    from safecrl.presets import presets_table

    page = (CONFIG_PATH.parent / "docs" / "configuration.md").read_text()
    assert presets_table() in page, ("docs/configuration.md's table of presets drifts from conf/algo/: "
                                     "replace it with the output of python -m safecrl.presets")
