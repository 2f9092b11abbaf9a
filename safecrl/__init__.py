"""safecrl: safe continual reinforcement learning."""

import logging
import os

if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    # headless machine: render offscreen with OSMesa (MuJoCo reads this when first imported)
    os.environ["MUJOCO_GL"] = "osmesa"
    os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

# PyOpenGL (pulled in by MuJoCo's renderers) logs INFO lines about its accelerators on import
logging.getLogger("OpenGL").setLevel(logging.WARNING)

from safecrl import envs as _envs  # noqa: F401  (registers the Gymnasium ids)

__version__ = "0.1.0"


def load_policy(run_dir, checkpoint=None, task_end=None, seed=0):
    """A trained policy from a run directory (``safecrl.policy.load_policy``)."""
    from safecrl.policy import load_policy as load

    return load(run_dir, checkpoint, task_end, seed)
