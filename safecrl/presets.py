"""What the config groups hold, read from their files: a group's options and each preset's display
name. Help, reports and tests list what the files say, so a new file is listed everywhere without
a hand-kept list to update."""

from __future__ import annotations

from functools import lru_cache

from safecrl.paths import CONFIG_PATH


def options(group: str) -> list[str]:
    """The options of a config group (``algo``, ``continual_mechanism``, ...): its files' names."""
    folder = CONFIG_PATH / group
    if not folder.is_dir():
        raise ValueError(f"no config group {group!r} (groups: "
                         f"{', '.join(sorted(p.name for p in CONFIG_PATH.iterdir() if p.is_dir()))})")
    return sorted(p.stem for p in folder.glob("*.yaml"))


@lru_cache(maxsize=None)
def display_names() -> dict[str, str]:
    """Each ``algo`` preset's name in tables and plots: its file's own ``display_name`` (its
    option's name where it has none)."""
    from omegaconf import OmegaConf

    names = {}
    for preset in options("algo"):
        own = OmegaConf.load(CONFIG_PATH / "algo" / f"{preset}.yaml")
        names[preset] = str(own.get("display_name") or preset)
    return names


def family(preset: str) -> list[str]:
    """The presets ``preset`` builds on (its defaults list's plain entries, then theirs), nearest
    first: ``ppo_si`` -> ``["ppo"]``. Tuned numbers fall back along it (``safecrl/tuned.py``)."""
    from omegaconf import OmegaConf

    chain: list[str] = []
    pending = [preset]
    while pending:
        own = OmegaConf.to_container(OmegaConf.load(CONFIG_PATH / "algo" / f"{pending.pop(0)}.yaml"))
        parents = [e for e in own.get("defaults", []) if isinstance(e, str) and e != "_self_"]
        chain += [p for p in parents if p not in chain]
        pending += parents
    return chain


def preset_parts(preset: str) -> dict[str, str]:
    """What a preset is made of, from its file and the presets it builds on (its defaults list):
    the base (``algo._target_``'s class), its safety and continual mechanisms (``none`` unless a
    file of the chain overrides them) and the mechanisms' and ``tuned.*`` keys the chain's files set."""
    from omegaconf import OmegaConf

    parts = {"base": "", "safety_mechanism": "none", "continual_mechanism": "none", "settings": []}

    def read(name: str) -> None:
        own = OmegaConf.to_container(OmegaConf.load(CONFIG_PATH / "algo" / f"{name}.yaml"))
        for entry in own.get("defaults", []):
            if isinstance(entry, str) and entry != "_self_":
                read(entry)  # the preset it builds on, first: this file's entries override it
            elif isinstance(entry, dict):
                for key, value in entry.items():
                    group = key.removeprefix("override ").strip("/ ")
                    if group in ("safety_mechanism", "continual_mechanism"):
                        parts[group] = value
        target = (own.get("algo") or {}).get("_target_")
        if target:
            parts["base"] = target.rsplit(".", 1)[1]
        for group in ("safety_mechanism", "continual_mechanism", "tuned"):  # tuned.*: read by the mechanisms
            parts["settings"] += [f"`{group}.{k}={v}`".replace("True", "true").replace("False", "false")
                                  for k, v in (own.get(group) or {}).items()]

    read(preset)
    return parts


def presets_table() -> str:
    """docs/configuration.md's table of presets (a test holds the page to it)."""
    lines = ["| `algo=` | name | base | `safety_mechanism` | `continual_mechanism` | the preset also sets |",
             "|---|---|---|---|---|---|"]
    names = display_names()
    for preset in options("algo"):
        p = preset_parts(preset)
        lines.append(f"| `{preset}` | {names[preset]} | {p['base']} | `{p['safety_mechanism']}` | "
                     f"`{p['continual_mechanism']}` | {', '.join(p['settings']) or '-'} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":  # python -m safecrl.presets: the table, for docs/configuration.md
    print(presets_table(), end="")
