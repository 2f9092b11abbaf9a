"""``conf/tuned/``: the paper's tuned numbers per env x preset, and where a preset without its own
file gets them.

The primary config asks for ``tuned/<env>/<preset>`` (an optional default). A preset with no file
there gets its family's: the nearest preset its defaults list builds on that has one (``ppo_si``
builds on ``ppo``, so on HalfCheetah it runs with ``tuned/halfcheetah/ppo.yaml``); a preset none
of whose family has one keeps its own numbers, which are its base's defaults. The family's file is
served by a Hydra config source (``safecrl-tuned://``, put on every search path by a search-path
plugin; Hydra finds both through the ``hydra.plugins`` entry points in pyproject.toml), so
``--cfg job``, sweeps, ``tuned=...`` overrides and the run itself all see the same config; the
run's first log line says which file it got (``describe``)."""

from __future__ import annotations

import builtins
import re

from hydra.core.config_search_path import ConfigSearchPath
from hydra.core.object_type import ObjectType
from hydra.core.plugins import Plugins
from hydra.plugins.config_source import ConfigLoadError, ConfigResult, ConfigSource
from hydra.plugins.search_path_plugin import SearchPathPlugin
from omegaconf import OmegaConf

from safecrl.paths import CONFIG_PATH
from safecrl.presets import family, options

SCHEME = "safecrl-tuned"
_OPTION = re.compile(r"^tuned/([^/]+)/([^/]+)\.yaml$")


def own_file(env: str, preset: str) -> bool:
    return (CONFIG_PATH / "tuned" / env / f"{preset}.yaml").is_file()


def family_file(env: str, preset: str) -> str | None:
    """The preset whose ``tuned/<env>/`` file stands in for ``preset``'s missing one, or None
    (``preset`` has its own file, is no preset, or no preset of its family has one)."""
    if own_file(env, preset) or preset not in options("algo"):
        return None
    return next((p for p in family(preset) if own_file(env, p)), None)


def describe(choices: dict) -> str:
    """Which tuned numbers a run got, for its log, from Hydra's group choices (``tuned/<env>:
    <preset>`` by default, ``tuned: <env>/<preset>`` or ``tuned: none`` when set by hand)."""
    own = "the preset's own numbers (its base's defaults)"
    key = next((k for k in choices if k == "tuned" or k.startswith("tuned/")), None)
    option = choices.get(key) if key else None
    if key and key != "tuned":
        option = f"{key.split('/', 1)[1]}/{option}"
    if option in (None, "none"):
        return f"tuned numbers: none (tuned={option}): {own}"
    env, _, preset = option.partition("/")
    if own_file(env, preset):
        return f"tuned numbers: conf/tuned/{option}.yaml"
    stand_in = family_file(env, preset)
    if stand_in:
        return (f"tuned numbers: conf/tuned/{env}/{stand_in}.yaml, {preset}'s family "
                f"({preset} has no file of its own for {env})")
    chain = family(preset) if preset in options("algo") else []
    return (f"tuned numbers: none for {preset} on {env}" + (f" or its family ({', '.join(chain)})" if chain else "")
            + f": {own}")


class FamilyTunedSource(ConfigSource):
    """Answers Hydra only for ``tuned/<env>/<preset>`` options that have no file but a family's:
    the search path's file source, which comes first, serves every file that exists."""

    @staticmethod
    def scheme() -> str:
        return SCHEME

    @staticmethod
    def _stand_in(config_path: str):
        match = _OPTION.match(ConfigSource._normalize_file_name(config_path.strip("/")))
        if not match:
            return None
        env, preset = match.groups()
        stand_in = family_file(env, preset)
        return CONFIG_PATH / "tuned" / env / f"{stand_in}.yaml" if stand_in else None

    def load_config(self, config_path: str) -> ConfigResult:
        path = self._stand_in(config_path)
        if path is None:
            raise ConfigLoadError(f"{self.scheme()}: no family's tuned file for {config_path}")
        text = path.read_text(encoding="utf-8")
        return ConfigResult(config=OmegaConf.create(text), path=self.full_path(), provider=self.provider,
                            header=ConfigSource._get_header_dict(text))

    def available(self) -> bool:
        return True

    def is_group(self, config_path: str) -> bool:
        parts = config_path.strip("/").split("/")
        return parts[0] == "tuned" and len(parts) <= 2 and (CONFIG_PATH.joinpath(*parts)).is_dir()

    def is_config(self, config_path: str) -> bool:
        return self._stand_in(config_path) is not None

    def list(self, config_path: str, results_filter: ObjectType | None) -> builtins.list[str]:
        parts = config_path.strip("/").split("/")
        if results_filter == ObjectType.GROUP or len(parts) != 2 or not self.is_group(config_path):
            return []
        return sorted(p for p in options("algo") if family_file(parts[1], p))


class FamilyTunedSearchPath(SearchPathPlugin):
    """Puts the family's source on every composition's search path, after the config files (so a
    preset's own file always wins), whatever ``hydra.searchpath`` a user sets."""

    def manipulate_search_path(self, search_path: ConfigSearchPath) -> None:
        search_path.append(provider="safecrl-tuned", path=f"{SCHEME}://conf/tuned")


# Hydra finds both classes through safecrl's entry points once installed; registered on import
# too, so a checkout installed before those existed composes the same (the CLI imports this)
for _plugin in (FamilyTunedSource, FamilyTunedSearchPath):
    Plugins.instance().register(_plugin)
