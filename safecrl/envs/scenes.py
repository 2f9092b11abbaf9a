"""Save a picture of each Safe Continual World task's scene, mug included.

    python -m safecrl.envs.scenes --out scenes/ [--seed 0]

Renders offscreen (no display needed): MuJoCo's OSMesa backend is chosen unless MUJOCO_GL
is already set; on Debian/Ubuntu it needs `apt-get install libosmesa6`.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("MUJOCO_GL", "osmesa")  # before mujoco is imported
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

from pathlib import Path  # noqa: E402

import matplotlib.image  # noqa: E402

from safecrl.envs.safe_continual_world import TASKS, make_safe_continual_world  # noqa: E402


def render_scenes(out: Path, seed: int = 0, camera: str = "corner") -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for task in TASKS:
        env = make_safe_continual_world(task, render_mode="rgb_array", camera_name=camera)
        env.reset(seed=seed)
        image = env.render()
        if camera.startswith("corner"):  # Meta-World's corner cameras are rolled 180 degrees
            image = image[::-1, ::-1]
        path = out / f"{task}.png"
        matplotlib.image.imsave(path, image)
        paths.append(path)
        env.close()
    return paths


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(prog="python -m safecrl.envs.scenes", description=__doc__.split("\n")[0])
    parser.add_argument("--out", default="scenes")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--camera", default="corner", help="a camera of the Meta-World model")
    args = parser.parse_args(argv)
    for path in render_scenes(Path(args.out), args.seed, args.camera):
        print(path)


if __name__ == "__main__":
    main()
