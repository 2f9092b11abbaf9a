"""``python -m safecrl [overrides]``: train through a task sequence (Hydra app)."""

from __future__ import annotations

from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

CONFIG_DIR = str(Path(__file__).resolve().parent.parent / "conf")


@hydra.main(config_path=CONFIG_DIR, config_name="config")
def main(cfg: DictConfig) -> None:
    from safecrl.config_check import ConfigError
    from safecrl.runner import Runner

    try:
        runner = Runner(cfg, HydraConfig.get().runtime.output_dir)
    except ConfigError as err:
        raise SystemExit(f"safecrl: invalid config: {err}") from None
    runner.run()


if __name__ == "__main__":
    main()
