"""Tuned numbers: a preset's own file, else its family's, else its base's defaults (safecrl/tuned.py)."""

from __future__ import annotations

import pytest
from omegaconf import OmegaConf

from safecrl.presets import family, options
from safecrl.tuned import describe, family_file


def _algo(compose_cfg, *overrides):
    cfg = compose_cfg(list(overrides))
    return (OmegaConf.to_container(cfg.algo, resolve=True),
            OmegaConf.to_container(cfg.tuned) if "tuned" in cfg else {})


def test_a_presets_family_is_the_chain_of_presets_it_builds_on():
    assert family("ppo_si") == ["ppo"]
    assert family("ppo") == []
    assert all(set(family(p)) <= set(options("algo")) for p in options("algo"))


@pytest.mark.parametrize("env", ["halfcheetah", "ant", "continual_world"])
def test_a_preset_without_its_own_file_gets_its_familys_numbers(compose_cfg, env):
    assert family_file(env, "ppo_si") == "ppo"
    si, _ = _algo(compose_cfg, "algo=ppo_si", f"env={env}")
    ppo, _ = _algo(compose_cfg, "algo=ppo", f"env={env}")
    untuned, _ = _algo(compose_cfg, "algo=ppo_si", f"env={env}", "tuned=none")
    assert si == ppo  # PPO+SI is PPO's base with PPO's tuned numbers; only the mechanism differs
    assert si != untuned  # and those numbers are not the base's defaults


def test_a_presets_own_file_wins_over_its_familys(compose_cfg):
    assert family_file("halfcheetah", "ppo_ewc") is None  # it has its own
    _, tuned = _algo(compose_cfg, "algo=ppo_ewc", "env=halfcheetah")
    own = OmegaConf.load("conf/tuned/halfcheetah/ppo_ewc.yaml")
    assert tuned["ewc_lam"] == own.tuned.ewc_lam


def test_a_preset_without_any_tuned_family_keeps_its_bases_defaults(compose_cfg):
    assert family("trpo") == [] and family_file("halfcheetah", "trpo") is None
    assert _algo(compose_cfg, "algo=trpo") == _algo(compose_cfg, "algo=trpo", "tuned=none")


def test_the_run_log_names_the_file_it_got():
    assert describe({"tuned/halfcheetah": "ppo"}) == "tuned numbers: conf/tuned/halfcheetah/ppo.yaml"
    assert describe({"tuned/ant": "ppo_si"}) == ("tuned numbers: conf/tuned/ant/ppo.yaml, ppo_si's family "
                                                 "(ppo_si has no file of its own for ant)")
    assert describe({"tuned/halfcheetah": "trpo"}).startswith("tuned numbers: none for trpo on halfcheetah:")
    assert describe({"tuned": "none"}).startswith("tuned numbers: none (tuned=none)")
    assert describe({"tuned": "ant/ppo_ewc"}) == "tuned numbers: conf/tuned/ant/ppo_ewc.yaml"


def test_a_run_logs_its_tuned_numbers(tmp_path):
    import subprocess
    import sys

    from tests.conftest import TINY

    out = subprocess.run([sys.executable, "-m", "safecrl", "algo=ppo_si", "env=halfcheetah", *TINY,
                          "task_sequence.tasks=[nominal]", f"hydra.run.dir={tmp_path / 'run'}"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    line = "tuned numbers: conf/tuned/halfcheetah/ppo.yaml, ppo_si's family"
    assert line in out.stdout + out.stderr
    assert (tmp_path / "run" / "run_config" / "tuned.txt").read_text().startswith(line)  # what a resume logs


def test_the_source_answers_only_for_a_missing_file_with_a_family():
    from hydra.core.object_type import ObjectType

    from safecrl.tuned import FamilyTunedSource

    source = FamilyTunedSource(provider="test", path="safecrl-tuned://conf/tuned")
    assert source.is_config("tuned/ant/ppo_si") and source.is_config("tuned/ant/ppo_si.yaml")
    assert not source.is_config("tuned/ant/ppo")  # its own file: the config files' source serves it
    assert not source.is_config("tuned/ant/trpo") and not source.is_config("algo/ppo_si")
    assert source.is_group("tuned/ant") and not source.is_group("tuned/mars")
    assert source.list("tuned/ant", ObjectType.CONFIG) == ["ppo_si"]
    loaded = source.load_config("tuned/ant/ppo_si")
    assert loaded.header["package"] == "_global_"
    assert OmegaConf.to_container(loaded.config) == OmegaConf.to_container(OmegaConf.load("conf/tuned/ant/ppo.yaml"))
