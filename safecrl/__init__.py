"""safecrl: safe continual reinforcement learning."""

import os

if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    # headless machine: render offscreen with OSMesa (MuJoCo reads this when first imported)
    os.environ["MUJOCO_GL"] = "osmesa"
    os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

from safecrl import envs as _envs  # noqa: F401  (registers the Gymnasium ids)

__version__ = "0.1.0"
