from __future__ import annotations
import os

os.environ.setdefault("MUJOCO_GL", "osmesa")  # offscreen rendering in tests; set before mujoco loads
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
if os.environ.get("PYTEST_XDIST_WORKER"):  # one xdist worker per core: torch must not take them all
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(1)

from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra

CONF_DIR = str(Path(__file__).resolve().parent.parent / "conf")

# tiny budgets that keep a whole 8-task run to a second or two
TINY = [
    "task_sequence.steps_per_task=200",
    "algo.steps_per_epoch=100",
    "algo.update_iters=2",
    "algo.hidden_sizes=[16,16]",
    "tensorboard=false",
    "progress=false",
    "eval.enabled=false",
]


@pytest.fixture
def compose_cfg():
    def _compose(overrides: list[str], hydra: bool = False):
        GlobalHydra.instance().clear()
        with initialize_config_dir(config_dir=CONF_DIR):
            return compose(config_name="config", overrides=overrides, return_hydra_config=hydra)

    yield _compose
    GlobalHydra.instance().clear()
