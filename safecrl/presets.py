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
