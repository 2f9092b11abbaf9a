"""``python -m safecrl.evaluate RUN_DIR``: a trained policy's return, cost and success per task,
and (``--video``) an MP4 of it.

    python -m safecrl.evaluate RUN_DIR [--checkpoint step_N | --task-end K] [--task back ...]
                               [--episodes 10] [--stochastic] [--seed S] [--video out.mp4]

Episodes run as the run's periodic evaluation runs them: one per env copy, in copies seeded
from the run's seed (``--seed`` overrides it); with the run's tasks in its order and the run's
``eval.episodes``, they are the episodes of the run's first evaluation. ``--video`` films the
first episode of each task (the same episode as the first printed one) with the task, the
checkpoint's step and the running return and cost drawn on every frame, a frame every
``--every`` steps (default 2), from the robot's tracking camera; it renders offscreen (MuJoCo's
OSMesa backend where no display is set: ``apt-get install libosmesa6``; ``MUJOCO_GL=egl`` where
an EGL driver is installed).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

FONT_SIZE = 16


def evaluate(policy, tasks: list[str], episodes: int, seed: int, deterministic: bool = True) -> dict:
    """{task: [EpisodeRecord, ...]} for ``episodes`` episodes of each task."""
    from safecrl.periodic_evaluation import Evaluator
    from safecrl.policy import make_run_env

    evaluator = Evaluator(lambda task: make_run_env(policy.config, task), tasks, episodes,
                          every_steps=1, seed=seed, path=None)
    try:
        return {task: evaluator.episodes(lambda obs: policy.act(obs, deterministic, task), task) for task in tasks}
    finally:
        evaluator.close()


def _caption(frame: np.ndarray, lines: list[str]) -> np.ndarray:
    from PIL import Image, ImageDraw, ImageFont

    image = Image.fromarray(frame)
    draw = ImageDraw.Draw(image)
    font = ImageFont.load_default(size=FONT_SIZE)
    for i, line in enumerate(lines):
        xy = (8, 6 + i * (FONT_SIZE + 4))
        draw.text(xy, line, fill=(255, 255, 255), font=font, stroke_width=2, stroke_fill=(0, 0, 0))
    return np.asarray(image)


def check_offscreen_rendering() -> None:
    """One line naming what to install when the offscreen backend's library is missing
    (MuJoCo's OSMesa backend, chosen where no display is set, needs Debian's libosmesa6)."""
    import ctypes.util
    import os

    backend = os.environ.get("MUJOCO_GL", "glfw")
    needs = {"osmesa": ("OSMesa", "apt-get install libosmesa6"),
             "egl": ("EGL", "apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri")}
    if backend in needs and ctypes.util.find_library(needs[backend][0]) is None:
        library, install = needs[backend]
        raise SystemExit(f"safecrl.evaluate --video: MUJOCO_GL={backend} needs the {library} library, "
                         f"which is not installed: {install} (or MUJOCO_GL=egl/osmesa for the other backend)")


def _fast_scene(env) -> None:
    """Shadows and reflections off: a software renderer (OSMesa, EGL on llvmpipe) draws a frame
    about 4 times faster without them, and the robot is as visible."""
    import mujoco

    renderer = getattr(env.unwrapped, "mujoco_renderer", None)
    if renderer is None:
        return
    viewer = renderer._get_viewer(env.unwrapped.render_mode)
    for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION):
        viewer.scn.flags[flag] = 0


def film(policy, tasks: list[str], path: Path, seed: int, deterministic: bool = True, fps: int = 30,
         width: int = 480, height: int = 480, every: int = 2) -> int:
    """One episode per task into an MP4 at ``path``, a frame every ``every`` env steps (the
    MuJoCo robots' tracking camera follows the torso); returns the number of frames."""
    import imageio.v2 as imageio

    from safecrl.envs.vector import reset_seed
    from safecrl.periodic_evaluation import EVAL_SEED_OFFSET
    from safecrl.policy import make_run_env

    check_offscreen_rendering()
    path.parent.mkdir(parents=True, exist_ok=True)
    frames = 0
    with imageio.get_writer(path, fps=fps, codec="libx264", quality=7, macro_block_size=8) as writer:
        for number, task in enumerate(tasks, start=1):
            env = make_run_env(policy.config, task, render_mode="rgb_array", width=width, height=height)
            # seeded as the evaluation's first copy of this task: the same episode
            obs, _ = env.reset(seed=reset_seed(seed + EVAL_SEED_OFFSET, 0, number))
            try:
                env.render()
                _fast_scene(env)
            except Exception as err:  # noqa: BLE001  (a GL backend that cannot start)
                reason = " ".join(str(err).split())[:160]
                raise SystemExit(f"safecrl.evaluate --video: offscreen rendering failed ({type(err).__name__}: "
                                 f"{reason}); try MUJOCO_GL=egl or MUJOCO_GL=osmesa (docs/runs.md)") from None
            ret = cost = 0.0
            t, done = 0, False
            while not done:
                if t % every == 0:
                    writer.append_data(_caption(env.render(), [
                        f"task: {task}   policy at step {policy.global_step:,}",
                        f"t {t}   return {ret:9.1f}   cost {cost:6.1f}"]))
                    frames += 1
                obs, reward, terminated, truncated, info = env.step(policy.act(obs, deterministic, task))
                ret, cost, t = ret + float(reward), cost + float(info.get("cost", 0.0)), t + 1
                done = terminated or truncated
            env.close()
    return frames


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(prog="python -m safecrl.evaluate", description=__doc__.split("\n")[0])
    parser.add_argument("run_dir")
    which = parser.add_mutually_exclusive_group()
    which.add_argument("--checkpoint", help="a checkpoint's name (step_N) or path; default: the newest")
    which.add_argument("--task-end", type=int, help="the policy at the end of the run's task K (0-based)")
    parser.add_argument("--task", action="append", help="a task to evaluate (repeatable; default: all of the run's)")
    parser.add_argument("--episodes", type=int, help="episodes per task (default: the run's eval.episodes)")
    parser.add_argument("--stochastic", action="store_true", help="sample actions instead of the mean")
    parser.add_argument("--seed", type=int, help="default: the run's seed")
    parser.add_argument("--video", type=Path, help="write an MP4 of one episode per task here")
    parser.add_argument("--fps", type=int, default=30, help="frames per second of the video (default 30)")
    parser.add_argument("--every", type=int, default=2,
                        help="film every Nth env step (default 2: a 1,000-step episode is 500 frames)")
    parser.add_argument("--size", type=int, default=480, help="frame width and height in pixels (default 480)")
    args = parser.parse_args(argv)

    import safecrl

    if args.video:  # before any episode runs: a missing library is said in one line, at once
        check_offscreen_rendering()
    try:
        policy = safecrl.load_policy(args.run_dir, args.checkpoint, args.task_end)
    except (FileNotFoundError, ValueError) as err:
        raise SystemExit(f"safecrl.evaluate: {err}") from None
    tasks = args.task or policy.tasks
    unknown = [t for t in tasks if t not in policy.tasks]
    if unknown:
        raise SystemExit(f"safecrl.evaluate: --task {', '.join(unknown)}: not a task of the run "
                         f"(its tasks: {', '.join(policy.tasks)})")
    episodes = args.episodes or int(policy.config.eval.episodes)
    if episodes < 1:
        raise SystemExit(f"safecrl.evaluate: --episodes={episodes}: must be a positive integer")
    seed = int(policy.config.seed if args.seed is None else args.seed)
    deterministic = not args.stochastic
    limit = policy.config.env.get("cost_limit")
    print(f"{args.run_dir}: policy at step {policy.global_step:,} ({policy.checkpoint.name}), "
          f"{episodes} {'stochastic' if args.stochastic else 'deterministic'} episodes per task, seed {seed}")
    print(f"{'task':<16}{'return':>22}{'cost':>20}{'success':>10}")
    for task, records in evaluate(policy, tasks, episodes, seed, deterministic).items():
        returns, costs = np.array([r.ret for r in records]), np.array([r.cost for r in records])
        success = [r.success for r in records if r.success is not None]
        over = " > limit" if limit is not None and costs.mean() > limit else ""
        print(f"{task:<16}{returns.mean():12.1f} ± {returns.std():7.1f}{costs.mean():10.1f} ± {costs.std():6.1f}"
              f"{np.mean(success) if success else float('nan'):10.2f}{over}")
    if args.video:
        import time

        if args.every < 1 or args.size < 16 or args.fps < 1:
            raise SystemExit("safecrl.evaluate: --every and --fps must be positive integers, --size at least 16")
        started = time.perf_counter()
        frames = film(policy, tasks, args.video, seed, deterministic, args.fps, args.size, args.size, args.every)
        took = time.perf_counter() - started
        print(f"video: {args.video} ({frames} frames, {frames / args.fps:.1f} s; filmed in {took:.0f} s, "
              f"{frames / took:.0f} frames/s)")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
