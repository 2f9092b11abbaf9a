"""What a paper run costs, and where the time goes: ``python -m safecrl.bench protocol``.

    python -m safecrl.bench protocol env=ant algo=ppo conventions=paper_code num_envs=1 --steps 60000
    python -m safecrl.bench protocol --study study/ant_paper.yaml:P algo=cpo --steps 60000
    python -m safecrl.bench protocol --compare before/protocol.json after/protocol.json

Trains the first ``--steps`` env steps of a run exactly as ``python -m safecrl`` (or a study's
run) would, with the same config (conventions, evaluation cadence, logging, checkpoints), and
stops it the way a user does (SIGTERM: the epoch in progress ends, a checkpoint is written).
``--study FILE:SET`` takes the overrides a study's set gives its runs (its ``common`` and the
set's own); further overrides come after them. Every phase of the run is timed exclusively
(time inside a nested phase counts there only):

* simulator: MuJoCo's own steps (``_step_mujoco_simulation``, what Gymnasium's ``do_simulation``
  and the envs' own steps call: the control write, ``mj_step``, ``mj_rnePostConstraint``; on Ant
  the call into ``ant_step.c``, which does those and copies out the observation) of the
  training env copies;
* env code: the rest of an env step: Gymnasium's or Meta-World's step code, safecrl's env classes
  and wrappers, the vector env's bookkeeping;
* policy inference (with the compiled rollout step, its observation normalisation too: one call),
  observation normalisation (else), the rollout loop and its buffers;
* advantages and the batch, the update (optimisation), the mechanisms' hooks (penalties,
  multipliers, Fisher estimates), evaluation, logging, checkpoints, task switches.

Beside it, the floor: the simulator alone on the same machine, in the same process, the same env
and number of steps, with actions from a fixed random sequence (reset when an episode ends), timed
as MuJoCo's steps alone and as whole env steps. Prints a table and writes ``protocol.json``.
Measure on an otherwise idle machine, one run per core (``OMP_NUM_THREADS=1``).
"""

from __future__ import annotations

import argparse
import functools
import json
import signal
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

PHASES = ("simulator", "env code", "policy inference", "observation normalisation", "rollout loop and buffers",
          "advantages and batch", "update", "mechanisms", "evaluation", "logging", "checkpoints",
          "task switches", "other")
MECHANISM_HOOKS = ("on_task_start", "on_task_end", "before_update", "after_update", "shape_rewards",
                   "surrogate_advantage", "surrogate_samples", "actor_loss", "actor_penalty",
                   "actor_penalty_gradient", "log_values")


def defines(mechanism, hook: str) -> bool:
    """Whether the mechanism's own class defines ``hook`` (an older commit's mechanisms, in
    side-by-side runs, lack newer hooks). The hooks' base defaults do nothing a phase should
    show, and the base calls several a minibatch: timing each would add the clock's own
    microsecond a call (about 5 µs an env step on Ant's EWC family) to what a run costs."""
    for klass in type(mechanism).__mro__:
        if hook in vars(klass):
            return klass.__name__ != "Mechanism"
    return False


class PhaseClock:
    """Exclusive wall time per phase: entering a phase pauses the one it is nested in."""

    def __init__(self):
        self.seconds = {p: 0.0 for p in PHASES}
        self.calls: dict[str, int] = {}  # per wrapped attribute's name: how often it ran
        self._stack: list[tuple[str, float]] = []

    @contextmanager
    def phase(self, name: str):
        now = time.perf_counter()
        if self._stack:
            outer, since = self._stack[-1]
            self.seconds[outer] += now - since
        self._stack.append((name, now))
        try:
            yield
        finally:
            now = time.perf_counter()
            inner, since = self._stack.pop()
            self.seconds[inner] += now - since
            if self._stack:
                self._stack[-1] = (self._stack[-1][0], now)

    def wrap(self, owner, attribute: str, name: str) -> None:
        """Time ``owner.attribute`` (an instance's or a class's method) as phase ``name``."""
        original = getattr(owner, attribute)
        clock = self

        if isinstance(owner, type):  # a class's function: wrap it unbound
            @functools.wraps(original)
            def timed(*args, **kwargs):
                clock.calls[attribute] = clock.calls.get(attribute, 0) + 1
                with clock.phase(name):
                    return original(*args, **kwargs)
        else:
            @functools.wraps(original)
            def timed(*args, **kwargs):
                clock.calls[attribute] = clock.calls.get(attribute, 0) + 1
                with clock.phase(name):
                    return original(*args, **kwargs)
        setattr(owner, attribute, timed)


class TimedStepper:
    """The compiled rollout step (``FlatNetworks.rollout_stepper``) with its steps timed as policy
    inference: its normalisation is inside the same call, so that phase holds both."""

    def __init__(self, stepper, clock: PhaseClock):
        self._stepper, self._clock = stepper, clock

    @classmethod
    def around(cls, stepper, clock: PhaseClock):
        return None if stepper is None else cls(stepper, clock)

    def step(self, t: int, n: int) -> None:
        with self._clock.phase("policy inference"):
            self._stepper.step(t, n)

    @property
    def count(self) -> float:
        return self._stepper.count


def study_overrides(spec: str) -> list[str]:
    """``FILE:SET`` -> the overrides that study gives the set's runs (before the algo and seed)."""
    from omegaconf import OmegaConf

    path, _, set_name = spec.rpartition(":")
    if not path or not Path(path).exists():
        raise SystemExit(f"safecrl.bench protocol: --study {spec!r}: give FILE:SET, e.g. study/ant_paper.yaml:P")
    study = OmegaConf.to_container(OmegaConf.load(path), resolve=True)
    if set_name not in study.get("sets", {}):
        raise SystemExit(f"safecrl.bench protocol: --study {spec}: no set {set_name!r} "
                         f"(sets: {', '.join(study.get('sets', {}))})")
    return [*study.get("common", []), *study["sets"][set_name].get("overrides", [])]


def time_simulator(clock: PhaseClock, raw_env) -> None:
    """Time ``raw_env``'s MuJoCo steps as the simulator: Gymnasium's ``_step_mujoco_simulation``
    and, where the env steps in C (Ant: ``ant_step.c``), that call."""
    clock.wrap(raw_env, "_step_mujoco_simulation", "simulator")
    native = getattr(raw_env, "_native_ant_step", None)
    if native is not None:
        clock.wrap(native, "function", "simulator")


def simulator_floor(make_env, task: str, steps: int, seed: int) -> dict:
    """The env alone: ``steps`` steps with actions from a fixed random sequence; MuJoCo's time
    (``_step_mujoco_simulation``) and the whole steps' time."""
    import numpy as np

    env = make_env(task)
    raw = env.unwrapped
    low, high = env.action_space.low, env.action_space.high
    actions = np.random.default_rng(seed).uniform(low, high, size=(steps, len(low))).astype(np.float32)
    clock = PhaseClock()
    time_simulator(clock, raw)
    env.reset(seed=seed)
    start = time.perf_counter()
    with clock.phase("env code"):
        for action in actions:
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()
    whole = time.perf_counter() - start
    env.close()
    return {"steps": steps, "simulator_s": clock.seconds["simulator"], "env_step_s": whole,
            "simulator_steps_per_s": steps / clock.seconds["simulator"], "env_steps_per_s": steps / whole}


def measure(overrides: list[str], steps: int) -> dict:
    """Train the first ``steps`` steps of the run ``overrides`` describe; time every phase."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from safecrl.periodic_evaluation import Evaluator
    from safecrl.paths import CONFIG_DIR
    from safecrl.platform_info import describe
    from safecrl.run_log import RunLog
    from safecrl.runner import Runner, RunStopped

    with initialize_config_dir(config_dir=CONFIG_DIR):
        cfg = compose(config_name="config", overrides=overrides)
    clock = PhaseClock()
    with tempfile.TemporaryDirectory() as run_dir:
        runner = Runner(cfg, run_dir)
        learner, vec = runner.learner, runner.vec_env
        make_env = vec.make_env

        def instrumented(task):  # the training env copies: MuJoCo's steps apart from the rest
            env = make_env(task)
            time_simulator(clock, env.unwrapped)
            return env

        vec.make_env = instrumented
        clock.wrap(vec, "step", "env code")
        clock.wrap(vec, "set_task", "task switches")
        clock.wrap(learner, "collect", "rollout loop and buffers")
        clock.wrap(learner, "_policy_step", "policy inference")
        clock.wrap(learner, "_values", "policy inference")
        clock.wrap(learner, "normalize", "observation normalisation")
        if hasattr(learner.nets, "rollout_stepper"):  # an older commit (side-by-side runs) has none
            make_stepper = learner.nets.rollout_stepper
            learner.nets.rollout_stepper = lambda *args: TimedStepper.around(make_stepper(*args), clock)
        clock.wrap(learner, "update", "advantages and batch")
        clock.wrap(learner, "_optimize", "update")
        clock.wrap(learner, "on_task_start", "task switches")
        clock.wrap(learner, "on_task_end", "task switches")
        for mechanism in learner.mechanisms:
            for hook in MECHANISM_HOOKS:
                if defines(mechanism, hook):
                    clock.wrap(mechanism, hook, "mechanisms")
        clock.wrap(runner, "_save", "checkpoints")
        patched = [(RunLog, name, "logging") for name in ("episode", "update", "evaluation", "flush", "say")]
        patched += [(Evaluator, "evaluate", "evaluation")]
        originals = [(cls, name, vars(cls)[name]) for cls, name, _ in patched]
        for cls, name, phase in patched:
            clock.wrap(cls, name, phase)
        update = learner.update

        def update_then_stop(buf):  # the user's stop: SIGTERM, the epoch ends with a checkpoint
            info = update(buf)
            if learner.global_step >= steps:
                signal.raise_signal(signal.SIGTERM)
            return info

        learner.update = update_then_stop
        optimize, passes = learner._optimize, []

        def counted_optimize(batch):  # the passes each update made: a KL stop varies them
            info = optimize(batch)
            passes.append(int(info.get("update_iters_done", 0)))
            return info

        learner._optimize = counted_optimize
        start = time.perf_counter()
        try:
            with clock.phase("other"):
                runner.run()
        except RunStopped:
            pass
        finally:
            for cls, name, original in originals:
                setattr(cls, name, original)
        wall = time.perf_counter() - start
        done = learner.global_step
        # one evaluation and the run's cadences, to project a whole run
        evaluator = None
        eval_s = None
        if cfg.eval.enabled:
            evaluator = Evaluator(make_env, runner.sequence.distinct_tasks, cfg.eval.episodes, cfg.eval.every_steps,
                                  cfg.seed, Path(run_dir) / "eval_timed.csv")
            t0 = time.perf_counter()
            evaluator.evaluate(learner, done, runner.sequence.distinct_tasks[0])
            eval_s = time.perf_counter() - t0
            evaluator.close()
        checkpoint_s = clock.seconds["checkpoints"] / max(1, clock.calls.get("_save", 0))
        floor = simulator_floor(make_env, runner.sequence.distinct_tasks[0], done, cfg.seed)
        total = runner.sequence.total_steps
    # what a run pays per step, and what it pays per evaluation, checkpoint and task switch (the
    # first task's start builds the envs: a one-off, not a per-step cost)
    once = ("evaluation", "checkpoints", "task switches")
    per_step = sum(s for p, s in clock.seconds.items() if p not in once) / done
    switch_s = clock.seconds["task switches"] / max(1, clock.calls.get("set_task", 0))
    n_evals = (total // cfg.eval.every_steps + len(runner.sequence)) if cfg.eval.enabled else 0
    n_checkpoints = total // cfg.checkpoint.every_steps + len(runner.sequence)
    projected_s = (per_step * total + n_evals * (eval_s or 0.0) + n_checkpoints * checkpoint_s
                   + len(runner.sequence) * switch_s)
    return {
        "overrides": overrides, "steps": done, "wall_s": wall, "env_steps_per_s": done / wall,
        "phases_s": clock.seconds, "phases_share": {p: s / wall for p, s in clock.seconds.items()},
        "floor": floor, "wall_over_simulator_floor": (wall / done) / (floor["simulator_s"] / done),
        "wall_over_env_floor": (wall / done) / (floor["env_step_s"] / done),
        "simulator_in_run_us_per_step": 1e6 * clock.seconds["simulator"] / done,
        "wall_over_simulator_in_run": wall / clock.seconds["simulator"] if clock.seconds["simulator"] else None,
        "update_passes": passes,
        "update_ms_per_pass": 1e3 * clock.seconds["update"] / sum(passes) if sum(passes) else None,
        "one_evaluation_s": eval_s, "one_checkpoint_s": checkpoint_s, "one_task_switch_s": switch_s,
        "projection": {"total_steps": total, "evaluations": n_evals, "checkpoints": n_checkpoints,
                       "task_switches": len(runner.sequence),
                       "minutes": projected_s / 60,
                       "note": "first-steps cost per step x the run's steps, plus its evaluations, "
                               "checkpoints and task switches; later tasks' penalties and Fisher "
                               "estimates, and epochs whose KL stop comes later, are not seen here"},
        "platform": describe(), "config_algo": OmegaConf.select(cfg, "algo._target_"),
    }


def table(result: dict) -> str:
    wall, steps = result["wall_s"], result["steps"]
    lines = [f"{' '.join(result['overrides'])}",
             f"{steps:,} env steps in {wall:.1f} s: {result['env_steps_per_s']:,.0f} env-steps/s; floor: "
             f"simulator alone {result['floor']['simulator_steps_per_s']:,.0f}/s, whole env steps "
             f"{result['floor']['env_steps_per_s']:,.0f}/s; wall / simulator floor "
             f"{result['wall_over_simulator_floor']:.2f}, wall / env floor {result['wall_over_env_floor']:.2f}",
             f"wall / the simulator's own time in the run {in_run(result)} (timed over the same span as "
             "the wall: steadier than the floor where the machine's speed drifts)",
             "", "| phase | s | share | us per env step |", "|---|---|---|---|"]
    for phase, seconds in result["phases_s"].items():
        if seconds > 0:
            lines.append(f"| {phase} | {seconds:.2f} | {seconds / wall:.1%} | {1e6 * seconds / steps:.1f} |")
    if result.get("update_ms_per_pass"):
        lines += ["", f"update: {sum(result['update_passes'])} passes over {len(result['update_passes'])} "
                      f"updates ({', '.join(map(str, result['update_passes']))}), "
                      f"{result['update_ms_per_pass']:.1f} ms per pass"]
    p = result["projection"]
    lines.append("")
    lines.append(f"projected whole run: {p['minutes']:.0f} min for {p['total_steps']:,} steps "
                 f"({p['evaluations']} evaluations of {result['one_evaluation_s'] or 0:.1f} s, "
                 f"{p['checkpoints']} checkpoints)")
    return "\n".join(lines)


def in_run(result: dict) -> str:
    """Wall time over the simulator's time inside the same run, formatted (from its time per step
    for rows written before the ratio was; "-" without either). The floor is stepped after
    training, seconds later; on a shared VM whose speed drifts by a third within minutes this
    ratio moves less (docs/performance.md)."""
    ratio = result.get("wall_over_simulator_in_run")
    if ratio is None and result.get("simulator_in_run_us_per_step"):
        ratio = 1e6 / result["env_steps_per_s"] / result["simulator_in_run_us_per_step"]
    return "-" if ratio is None else f"{ratio:.2f}"


def run_key(result: dict) -> str:
    """What a protocol.json row ran, for matching rows across checkouts: its overrides."""
    return " ".join(result["overrides"])


def compare(before: list[dict], after: list[dict]) -> str:
    """Two protocol.json files (e.g. a start commit's and today's, measured side by side): per run
    both, the speed-up, wall over the simulator floor, the projected minutes of a whole run, and
    the update's passes and time per pass (where a KL stop ends the two sides' updates after
    different numbers of passes, the per-pass time compares like with like). A run measured more
    than once in a file counts by its last row."""
    old = {run_key(r): r for r in before}
    new = {run_key(r): r for r in after}
    lines = ["| run | env-steps/s before | after | x | wall / simulator floor before | after | "
             "wall / simulator in the run before | after | "
             "projected min before | after | update passes before | after | ms per pass before | after |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]

    def per_pass(row):
        return "-" if row.get("update_ms_per_pass") is None else f"{row['update_ms_per_pass']:.1f}"

    for key, b in new.items():
        a = old.get(key)
        if a is None:
            continue
        lines.append(f"| {key} | {a['env_steps_per_s']:,.0f} | {b['env_steps_per_s']:,.0f} | "
                     f"{b['env_steps_per_s'] / a['env_steps_per_s']:.2f} | {a['wall_over_simulator_floor']:.2f} | "
                     f"{b['wall_over_simulator_floor']:.2f} | {in_run(a)} | {in_run(b)} | {a['projection']['minutes']:.0f} | "
                     f"{b['projection']['minutes']:.0f} | {sum(a.get('update_passes', [])) or '-'} | "
                     f"{sum(b.get('update_passes', [])) or '-'} | {per_pass(a)} | {per_pass(b)} |")
    if len(lines) == 2:
        raise SystemExit("safecrl.bench protocol --compare: no run is in both files (rows match by their overrides)")
    return "\n".join(lines)


def main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(prog="python -m safecrl.bench protocol", description=__doc__.split("\n")[0])
    parser.add_argument("overrides", nargs="*", help="python -m safecrl overrides (after --study's)")
    parser.add_argument("--study", metavar="FILE:SET", help="the overrides a study's set gives its runs")
    parser.add_argument("--steps", type=int, default=60000, help="env steps to train (whole epochs)")
    parser.add_argument("--out", default="bench-results", help="folder for protocol.json (appended)")
    parser.add_argument("--compare", nargs=2, metavar=("BEFORE", "AFTER"),
                        help="print two protocol.json files' runs side by side (runs nothing)")
    args = parser.parse_args(argv)
    if args.compare:
        files = [Path(f) for f in args.compare]
        for f in files:
            if not f.is_file():
                raise SystemExit(f"safecrl.bench protocol --compare: {f}: no such file")
        print(compare(*(json.loads(f.read_text()) for f in files)))
        return
    if args.steps < 1:
        raise SystemExit(f"safecrl.bench protocol: --steps={args.steps}: must be a positive integer")
    overrides = [*(study_overrides(args.study) if args.study else []), *args.overrides]
    result = measure(overrides, args.steps)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "protocol.json"
    rows = json.loads(path.read_text()) if path.exists() else []
    rows.append({"date": time.strftime("%Y-%m-%dT%H:%M:%S"), **result})
    path.write_text(json.dumps(rows, indent=2) + "\n")
    print(table(result))
