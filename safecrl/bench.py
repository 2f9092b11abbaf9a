"""Throughput benchmark (not a test): safecrl presets side by side with Stable-Baselines3.

    python -m safecrl.bench [--envs halfcheetah,ant] [--presets ppo,ppo_lag,...]
                            [--steps 40000] [--no-sb3] [--out bench-results]
    python -m safecrl.bench protocol OVERRIDES [--study FILE:SET] [--steps 60000]   # a paper run's
        first steps, phase by phase, beside the simulator alone (safecrl/protocol_bench.py)
    python -m safecrl.bench profile RAW [--top 15]   # the top of a py-spy raw profile (profile_summary.py)

Every run trains for ``--steps`` env steps in its own process, at the same settings for
everyone: 20,000 steps per rollout, 40 passes, minibatch 64, 64x64 tanh networks, one env
copy per process for SB3 and ``num_envs`` (default 8) in-process copies for safecrl, one torch
thread, and no KL early stop for the PPO-based presets (SB3 has none by default: equal work). The steps are split over the env's first two tasks, so continual mechanisms pay for
their penalty on the second. Reported: end-to-end env-steps/s (wall clock over training:
rollouts, updates, mechanisms, logging), peak RSS, the ratio to SB3 on the same env, and a
breakdown of safecrl's time (env stepping, policy inference, update). Writes bench.json and
bench.md into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

from safecrl.presets import options, preset_parts

SETTINGS = {"steps_per_epoch": 20000, "update_iters": 40, "batch_size": 64, "hidden": 64}
ENV_IDS = {"halfcheetah": ("safecrl/DamagedHalfCheetahVelocity-v0", "damage", ["nominal", "back"]),
           "ant": ("safecrl/DamagedAntVelocity-v0", "damage", ["nominal", "back"]),
           "continual_world": ("safecrl/SafeContinualWorld-v0", "task", ["faucet-close", "button-press"])}


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def run_safecrl(env: str, preset: str, steps: int, num_envs: int, compile: str = "auto") -> dict:
    """One safecrl run in this process; times the phases of every epoch."""
    import tempfile

    from hydra import compose, initialize_config_dir

    from safecrl.paths import CONFIG_DIR
    from safecrl.runner import Runner

    tasks = ENV_IDS[env][2]
    overrides = [f"env={env}", f"algo={preset}", "tuned=none", f"num_envs={num_envs}",
                 f"algo.steps_per_epoch={SETTINGS['steps_per_epoch']}",
                 f"algo.update_iters={SETTINGS['update_iters']}", f"algo.batch_size={SETTINGS['batch_size']}",
                 f"algo.hidden_sizes=[{SETTINGS['hidden']},{SETTINGS['hidden']}]",
                 f"task_sequence.tasks=[{','.join(tasks)}]", f"task_sequence.steps_per_task={steps // 2}",
                 "eval.enabled=false", "progress=false", f"algo.compile={compile}"]
    if preset_parts(preset)["base"] != "TRPO":  # equal work: all 40 passes, as SB3 (no KL early stop by
        # default); on TRPO target_kl is the trust region's radius, not a stop
        overrides.append("algo.target_kl=1e9")
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base=None):
        cfg = compose(config_name="config", overrides=overrides)
    with tempfile.TemporaryDirectory() as run_dir:
        runner = Runner(cfg, run_dir)
        learner, vec = runner.learner, runner.vec_env
        phases = {"env_step": 0.0, "rollout": 0.0, "update": 0.0}

        def timed(name, fn):
            def wrapper(*args, **kwargs):
                t0 = time.perf_counter()
                try:
                    return fn(*args, **kwargs)
                finally:
                    phases[name] += time.perf_counter() - t0
            return wrapper

        vec.step = timed("env_step", vec.step)
        learner.collect = timed("rollout", learner.collect)
        learner.update = timed("update", learner.update)
        start = time.perf_counter()
        runner.run()
        wall = time.perf_counter() - start
    inference = phases["rollout"] - phases["env_step"]
    return {"env": env, "preset": preset, "steps": steps, "seconds": wall, "steps_per_s": steps / wall,
            "peak_rss_mb": _peak_rss_mb(),
            "share": {"env stepping": phases["env_step"] / wall, "policy inference + buffer": inference / wall,
                      "update (incl. mechanisms)": phases["update"] / wall,
                      "other (logging, task switches, Fisher)": 1 - phases["rollout"] / wall - phases["update"] / wall}}


def run_sb3(env: str, steps: int) -> dict:
    """Stable-Baselines3 PPO on the same env and settings (one env, 64x64 tanh)."""
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO

    import safecrl  # noqa: F401

    torch.set_num_threads(1)
    env_id, kwarg, tasks = ENV_IDS[env]
    model = PPO("MlpPolicy", gym.make(env_id, **{kwarg: tasks[0]}), n_steps=SETTINGS["steps_per_epoch"],
                batch_size=SETTINGS["batch_size"], n_epochs=SETTINGS["update_iters"], device="cpu",
                policy_kwargs={"net_arch": [SETTINGS["hidden"]] * 2, "activation_fn": torch.nn.Tanh},
                seed=0, verbose=0)
    start = time.perf_counter()
    model.learn(total_timesteps=steps)
    wall = time.perf_counter() - start
    return {"env": env, "preset": "sb3_ppo", "steps": steps, "seconds": wall, "steps_per_s": steps / wall,
            "peak_rss_mb": _peak_rss_mb()}


def _in_subprocess(kind: str, **kwargs) -> dict:
    proc = subprocess.run([sys.executable, "-m", "safecrl.bench", "--worker", json.dumps({"kind": kind, **kwargs})],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"{kind} {kwargs}: {proc.stderr.strip().splitlines()[-1:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def markdown(rows: list[dict]) -> str:
    sb3 = {r["env"]: r["steps_per_s"] for r in rows if r["preset"] == "sb3_ppo"}
    ppo = {r["env"]: r["steps_per_s"] for r in rows if r["preset"] == "ppo"}
    lines = ["| env | method | env-steps/s | x SB3 | vs safecrl PPO | peak RSS MB | env stepping | inference | update | other |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        ratio = f"{r['steps_per_s'] / sb3[r['env']]:.2f}" if r["env"] in sb3 else "-"
        vs_ppo = f"{r['steps_per_s'] / ppo[r['env']] - 1:+.0%}" if r["env"] in ppo and r["preset"] != "sb3_ppo" else "-"
        share = [f"{v:.0%}" for v in r["share"].values()] if "share" in r else ["-"] * 4
        lines.append(f"| {r['env']} | {r['preset']} | {r['steps_per_s']:,.0f} | {ratio} | {vs_ppo} | "
                     f"{r['peak_rss_mb']:,.0f} | " + " | ".join(share) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] == "protocol":  # a paper run's first steps, phase by phase (protocol_bench.py)
        from safecrl.protocol_bench import main as protocol_main

        return protocol_main(argv[1:])
    if argv and argv[0] == "profile":  # the top of a py-spy profile (profile_summary.py)
        from safecrl.profile_summary import main as profile_main

        return profile_main(argv[1:])
    parser = argparse.ArgumentParser(prog="python -m safecrl.bench", description=__doc__.split("\n")[0])
    parser.add_argument("--envs", default="halfcheetah,ant")
    parser.add_argument("--presets", help="comma-separated presets (default: every option of conf/algo/)")
    parser.add_argument("--steps", type=int, default=40000, help="env steps per run (2 epochs at default)")
    parser.add_argument("--num-envs", type=int, default=8)
    parser.add_argument("--no-sb3", action="store_true")
    parser.add_argument("--out", default="bench-results")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    presets = args.presets.split(",") if args.presets else options("algo")
    unknown = [p for p in presets if p not in options("algo")]
    if unknown:
        raise SystemExit(f"safecrl.bench: --presets: unknown {', '.join(unknown)}; allowed: {', '.join(options('algo'))}")
    if args.worker:  # one measurement, in a fresh process
        job = json.loads(args.worker)
        kind = job.pop("kind")
        print(json.dumps(run_sb3(**job) if kind == "sb3" else run_safecrl(**job)))
        return
    rows = []
    for env in args.envs.split(","):
        if env not in ENV_IDS:
            raise SystemExit(f"safecrl.bench: --envs: unknown {env!r}; allowed: {', '.join(ENV_IDS)}")
        if not args.no_sb3:
            rows.append(_in_subprocess("sb3", env=env, steps=args.steps))
            print(f"{env} sb3_ppo {rows[-1]['steps_per_s']:,.0f} env-steps/s", flush=True)
        for preset in presets:
            rows.append(_in_subprocess("safecrl", env=env, preset=preset, steps=args.steps,
                                       num_envs=args.num_envs))
            print(f"{env} {preset} {rows[-1]['steps_per_s']:,.0f} env-steps/s", flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    meta = {"date": time.strftime("%Y-%m-%d"), "machine": platform.platform(), "python": platform.python_version(),
            "settings": SETTINGS, "steps": args.steps, "num_envs": args.num_envs}
    (out / "bench.json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=2) + "\n")
    table = markdown(rows)
    (out / "bench.md").write_text(f"Settings: {SETTINGS}, {args.steps} env steps per run, "
                                  f"{args.num_envs} in-process envs for safecrl.\n\n" + table)
    print(table)


if __name__ == "__main__":
    main()
