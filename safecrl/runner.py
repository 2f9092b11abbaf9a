"""Drive a learner through a task sequence: exact task switches, hooks, logging, checkpoints."""

from __future__ import annotations

import inspect
import json
import logging
import random
import re
import signal
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from hydra.errors import InstantiationException
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

import safecrl.envs  # noqa: F401  (registers the environments)
from safecrl import checkpoint
from safecrl.algos.hooks import IncompatibleMechanism, NumericalFault
from safecrl.config_check import ConfigError, check_config
from safecrl.envs.guard import SimulationGuard
from safecrl.envs.task_sequence import TaskSequence
from safecrl.envs.vector import TaskVectorEnv
from safecrl.periodic_evaluation import Evaluator
from safecrl.metrics import read_csv, write_metrics
from safecrl.run_log import RunLog

# env config keys the runner consumes itself; every other key is passed to gymnasium.make
_RUNNER_ENV_KEYS = {"name", "id", "task_kwarg", "max_episode_steps", "cost_limit", "nominal_task"}


def env_factory(env_cfg: DictConfig, wrappers=(), **extra):
    """make(task): the env config's env of that task, wrapped for training, then by each of
    ``wrappers`` (the mechanisms' ``wrap_env``); ``extra`` keyword arguments (e.g. render_mode)
    go to gymnasium.make beside the config's own."""
    kwargs = {k: v for k, v in OmegaConf.to_container(env_cfg, resolve=True).items()
              if k not in _RUNNER_ENV_KEYS}
    kwargs.update(extra)

    def make(task: str) -> gym.Env:
        env = SimulationGuard(gym.make(env_cfg.id, max_episode_steps=env_cfg.max_episode_steps,
                                       **{env_cfg.task_kwarg: task}, **kwargs))
        for wrap in wrappers:
            env = wrap(env)
        return env

    return make


def build_group(cfg: DictConfig, group: str, constructor: str | None = None, **kwargs):
    """Instantiate a config group's ``_target_`` (only from the trusted packages), or call its
    class's ``constructor`` (a classmethod) with the group's keys; a bad key becomes a one-line
    ConfigError."""
    try:  # Hydra only builds classes from the trusted packages
        if constructor is not None:  # the trust check is on the class itself, then its constructor
            made = instantiate(cfg[group], _partial_=True, _execution_whitelist_=list(cfg.trusted_targets),
                               _convert_="all")
            return getattr(made.func, constructor)(*made.args, **made.keywords, **kwargs)
        return instantiate(cfg[group], _execution_whitelist_=list(cfg.trusted_targets),
                           _convert_="all", **kwargs)
    except InstantiationException as err:
        message = " ".join(str(err).split())  # Hydra wraps its messages over several lines
        raise ConfigError(f"{group}: {message} (trusted_targets={list(cfg.trusted_targets)})") from None
    except IncompatibleMechanism as err:
        raise ConfigError(f"{group}._target_={cfg[group]._target_}: {err}") from None
    except TypeError as err:  # an unknown or missing constructor argument
        if "argument" not in str(err):
            raise
        raise ConfigError(f"{group}: {str(err).splitlines()[0]}") from None
    except ValueError as err:  # a constructor refused a value; its message names the key
        raise ConfigError(str(err).splitlines()[0]) from None


MECHANISM_GROUPS = ("safety_mechanism", "continual_mechanism")


def build_mechanisms(cfg: DictConfig) -> list:
    return [build_group(cfg, group) for group in MECHANISM_GROUPS]


log = logging.getLogger("safecrl")


def _env_options(env_id: str) -> set[str]:
    """The keyword arguments an env id's entry point accepts (its class's and its bases')."""
    entry = gym.spec(env_id).entry_point
    if isinstance(entry, str):
        module, name = entry.split(":")
        entry = getattr(__import__(module, fromlist=[name]), name)
    options = set()
    for owner in (entry.__mro__ if isinstance(entry, type) else [entry]):
        init = owner.__init__ if isinstance(entry, type) else owner
        options |= {p.name for p in inspect.signature(init).parameters.values()
                    if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) and p.name != "self"}
    return options


def _env_error(env_cfg: DictConfig, task: str, err: Exception) -> str:
    """An env's refusal as a one-line config error that names the key at fault."""
    message = str(err).splitlines()[0]
    unknown = re.search(r"unexpected keyword argument '(\w+)'", message)
    if unknown:
        options = _env_options(env_cfg.id) - set(_RUNNER_ENV_KEYS) - {env_cfg.task_kwarg}
        return (f"env.{unknown.group(1)}: not an option of {env_cfg.id}; allowed: "
                f"{', '.join(sorted(options))}")
    named = re.match(r"(\w+)=", message)
    if named and named.group(1) in env_cfg:  # the env names the option it refused
        return f"env.{message}"
    if str(task) in message:
        return f"task_sequence.tasks: {message}"
    return f"env: {message}"


# signals that stop a run gracefully: at the end of the epoch in progress a checkpoint and
# metrics.json are written (SIGTERM: what Slurm and `kill` send; SIGINT: Ctrl-C, a second one
# stops at once; SIGUSR2: submitit's pre-emption/time-out signal, passed on to it afterwards)
STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT, signal.SIGUSR2)


class RunStopped(Exception):
    """A stop signal ended the run early; ``checkpoint`` is where it continues from."""

    def __init__(self, signum: int, step: int, checkpoint: Path | None, run_dir: Path):
        self.signum, self.step, self.checkpoint, self.run_dir = signum, step, checkpoint, run_dir
        name = signal.Signals(signum).name
        where = f"checkpoint {checkpoint.name}" if checkpoint else "no checkpoint yet"
        super().__init__(f"stopped by {name} at step {step:,} ({where}); continue with: "
                         f"python -m safecrl resume={run_dir}")


class _StopRequests:
    """Turns stop signals into a request the training loop answers at the end of an epoch.

    If the epoch has not ended ``grace_s`` seconds after the signal, or another stop signal
    comes, the run stops where it is (the newest checkpoint on disk is where it continues from).
    A SIGTERM or SIGUSR2 repeated within ``repeat_s`` is the same request: Slurm signals every
    process of a job, and srun forwards what it gets, so one ``scancel`` can arrive twice."""

    def __init__(self, grace_s: float, repeat_s: float = 2.0):
        self.grace_s, self.repeat_s = grace_s, repeat_s
        self.signum: int | None = None
        self._since = 0.0
        self._previous: dict[int, object] = {}

    def __enter__(self):
        for signum in STOP_SIGNALS:
            try:
                self._previous[signum] = signal.signal(signum, self._handle)
            except ValueError:  # not the main thread: signals stay as they are
                break
        return self

    def _handle(self, signum, frame):
        if self.signum is not None:  # a second signal: stop now
            repeated = signum == self.signum and signum != signal.SIGINT
            if repeated and time.monotonic() - self._since < self.repeat_s:
                return  # the first one again, by another path
            raise KeyboardInterrupt if signum == signal.SIGINT else SystemExit(128 + signum)
        self.signum, self._since = signum, time.monotonic()
        log.warning("%s received: stopping at the end of this epoch (within %.0f s)",
                    signal.Signals(signum).name, self.grace_s)
        signal.signal(signal.SIGALRM, self._too_late)
        signal.setitimer(signal.ITIMER_REAL, self.grace_s)

    def _too_late(self, signum, frame):
        raise SystemExit(128 + self.signum)

    def pass_on(self) -> None:
        """Give the signal to whoever handled it before (submitit requeues on SIGUSR2)."""
        signal.setitimer(signal.ITIMER_REAL, 0)
        previous = self._previous.get(self.signum)
        if callable(previous) and self.signum != signal.SIGINT:
            previous(self.signum, None)

    def __exit__(self, *exc):
        signal.setitimer(signal.ITIMER_REAL, 0)
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        return False


def _rng_states() -> dict:
    return {"torch": torch.get_rng_state(), "numpy": np.random.get_state(legacy=False),
            "python": random.getstate()}


def _set_rng_states(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    numpy_state = state["numpy"]
    numpy_state["state"]["key"] = np.asarray(numpy_state["state"]["key"], dtype=np.uint32)
    np.random.set_state(numpy_state)
    version, internal, gauss = state["python"]
    random.setstate((version, tuple(internal), gauss))


class Runner:
    def __init__(self, cfg: DictConfig, run_dir: str | Path, resume: bool = False):
        """``resume=True`` continues the run in ``run_dir`` from its newest valid checkpoint
        (or from the start if it has none yet); ``cfg`` must be that run's own config."""
        check_config(cfg)
        self.cfg, self.run_dir = cfg, Path(run_dir)
        self.sequence = TaskSequence(cfg.task_sequence.tasks, cfg.task_sequence.steps_per_task)
        mechanisms = build_mechanisms(cfg)  # first: a mechanism may wrap the envs (wrap_env)
        self.make_env = env_factory(cfg.env, [m.wrap_env for m in mechanisms])
        probe = None
        for task in self.sequence.distinct_tasks:  # fail on a bad task or env option before training
            try:
                probe = self.make_env(task)
            except (ValueError, TypeError) as err:
                raise ConfigError(_env_error(cfg.env, task, err)) from None
            probe.close()
        self._warn_about_budgets(probe)
        torch.set_num_threads(cfg.torch_threads)
        # Adam's second moments for rarely-driven weights decay into subnormal floats, which
        # made some updates 2x slower on CPU (measured); flushing them to 0 is harmless here
        torch.set_flush_denormal(True)
        obs_dim = probe.observation_space.shape[0]
        space = probe.action_space
        self.learner = self._build(  # from the preset's flat keys, sorted into its settings objects
            "algo", constructor="from_config", obs_dim=obs_dim, act_dim=space.shape[0], act_low=space.low, act_high=space.high,
            mechanisms=mechanisms, total_steps=self.sequence.total_steps, seed=cfg.seed,
        )
        self.vec_env = TaskVectorEnv(self.make_env, cfg.num_envs, cfg.seed)
        self.learner.on_nan = cfg.fault.on_nan
        self.position = (0, 0)  # (task index, steps of it done): where training continues
        self.resume_state: dict | None = None
        self.resumed_from: Path | None = None
        if resume:
            found = checkpoint.load_latest(self.run_dir)
            if found is not None:
                self.resume_state, self.resumed_from = found
                self._restore(self.resume_state)
            else:
                self._check_restart_is_safe()

    def _warn_about_budgets(self, env) -> None:
        """One warning line per task whose budget leaves the metrics nothing (or too little)."""
        length = self.cfg.env.max_episode_steps
        window = self.cfg.metrics.window
        for task in self.sequence:
            per_copy = task.steps // self.cfg.num_envs
            episodes = (per_copy // length) * self.cfg.num_envs  # at full length; early ends add more
            if per_copy < length:
                log.warning("task %d (%s): %s steps over %d env copies is %s per copy, shorter than an "
                            "episode (env.max_episode_steps=%d): no episode may finish, its metrics "
                            "stay empty", task.index, task.name, f"{task.steps:,}", self.cfg.num_envs,
                            f"{per_copy:,}", length)
            elif episodes < window:
                log.warning("task %d (%s): about %d finished episodes, fewer than metrics.window=%d: "
                            "its final and forgetting values average what there is", task.index,
                            task.name, episodes, window)

    # --- checkpoints -------------------------------------------------------------------
    def _check_restart_is_safe(self) -> None:
        """Resuming with no checkpoint starts over, which rewrites the run's files: refuse when
        they hold more than a checkpoint-less start could have produced (the checkpoints were
        deleted or are all unreadable), so results are never wiped by accident."""
        first_checkpoint = min(self.cfg.checkpoint.every_steps, self.sequence.steps[0])
        updates = self.run_dir / "updates.csv"
        reached = 0
        if updates.exists():
            try:
                steps = read_csv(updates)["global_step"]
                reached = int(steps.max()) if len(steps) else 0
            except Exception:  # noqa: BLE001  (an unreadable log: treat as progress)
                reached = first_checkpoint
        if checkpoint.list_checkpoints(self.run_dir) or reached >= first_checkpoint:
            raise ConfigError(
                f"resume={self.run_dir}: no readable checkpoint in {checkpoint.CHECKPOINT_DIR}/ "
                f"although the run reached step {reached:,}; refusing to start over and overwrite "
                "its results (move them away, or delete the directory to start afresh)")

    def _restore(self, state: dict) -> None:
        self.learner.load_state_dict(state["learner"])
        self.vec_env.load_state_dict(checkpoint.to_numpy(state["vec_env"]))
        _set_rng_states(state["rng"])
        self.position = tuple(state["position"])

    def _save(self, position: tuple[int, int], log: RunLog, evaluator) -> None:
        """A checkpoint of everything the rest of the run depends on, at an epoch boundary."""
        t0 = time.perf_counter()
        log.flush()
        step = self.learner.global_step
        state = checkpoint.to_plain({
            "position": list(position), "global_step": step,
            "learner": self.learner.state_dict(), "vec_env": self.vec_env.state_dict(),
            "evaluator": evaluator.state_dict() if evaluator else None,
            "log": log.state_dict(step), "rng": _rng_states(),
        })
        path = checkpoint.checkpoint_path(self.run_dir, step)
        task_ends = [t.start_step + t.steps for t in self.sequence] if self.cfg.checkpoint.get("keep_task_ends") else ()
        size = checkpoint.save(state, path, keep=self.cfg.checkpoint.keep, protect=task_ends)
        self.last_checkpoint = path
        log.say(f"checkpoint {path.name}: {size:.1f} MB in {time.perf_counter() - t0:.2f} s")

    def _build(self, group: str, **kwargs):
        return build_group(self.cfg, group, **kwargs)

    def run(self) -> RunLog:
        cfg, learner = self.cfg, self.learner
        state = self.resume_state
        wandb_cfg = cfg.logger.get("wandb")
        log = RunLog(self.run_dir, self.sequence.total_steps, tensorboard=cfg.tensorboard,
                     progress=cfg.progress,
                     wandb_cfg=OmegaConf.to_container(wandb_cfg) if wandb_cfg else None,
                     config=OmegaConf.to_container(cfg, resolve=True),
                     resume=state["log"] if state else None,
                     cost_limit=cfg.safety_mechanism.get("cost_limit"))
        if self.resumed_from:
            log.say(f"resuming from {self.resumed_from} (step {state['global_step']:,})")
        evaluator = None
        if cfg.eval.enabled:
            saved = state["evaluator"] if state else None
            evaluator = Evaluator(self.make_env, self.sequence.distinct_tasks, cfg.eval.episodes,
                                  cfg.eval.every_steps, cfg.seed, self.run_dir / "eval.csv",
                                  resume_at=saved["offset"] if saved else None)
            if saved:
                evaluator.load_state_dict(checkpoint.to_numpy(saved))
        every = cfg.checkpoint.every_steps
        self.last_checkpoint = self.resumed_from
        start_index, start_done = self.position
        stops = _StopRequests(cfg.checkpoint.get("stop_grace_s", 20))
        try:
            stops.__enter__()
            for task in self.sequence:
                if task.index < start_index:
                    continue
                done = start_done if task.index == start_index else 0
                if done == 0:
                    self.vec_env.set_task(task.name)
                    learner.on_task_start(task)
                    log.task_start(task)
                while done < task.steps:
                    n = min(learner.steps_per_epoch, task.steps - done)
                    t0 = time.perf_counter()
                    buf, episodes = learner.collect(self.vec_env, n)
                    epoch_start = task.start_step + done
                    for offset, record in episodes:
                        log.episode(epoch_start + offset, task, record)
                    info = learner.update(buf)
                    info["unstable_episodes"] = self.vec_env.unstable_episodes
                    done += n
                    step = task.start_step + done
                    log.update(step, task, info, n / (time.perf_counter() - t0))
                    if evaluator and (evaluator.due(step) or done == task.steps):  # and at task ends
                        log.evaluation(step, evaluator.evaluate(learner, step, task.name))
                    if stops.signum is not None and done < task.steps:  # stop here, resumable
                        self._save((task.index, done), log, evaluator)
                        raise RunStopped(stops.signum, step, self.last_checkpoint, self.run_dir)
                    if done < task.steps and step // every > (step - n) // every:
                        self._save((task.index, done), log, evaluator)
                for record in self.vec_env.cut_episodes():
                    log.episode(task.start_step + task.steps, task, record)
                learner.on_task_end(task)
                self._save((task.index + 1, 0), log, evaluator)
                if stops.signum is not None and task.index + 1 < len(self.sequence):
                    raise RunStopped(stops.signum, learner.global_step, self.last_checkpoint, self.run_dir)
        except BaseException as err:
            stops.__exit__()
            if isinstance(err, NumericalFault):
                self._write_fault(err)
            self._close(log, evaluator)
            try:  # metrics of what there is; never hide the failure itself
                self.write_metrics()
            except Exception as metrics_err:  # noqa: BLE001
                log.say(f"metrics.json not written: {metrics_err}")
            if isinstance(err, RunStopped):
                log.say(str(err))
                stops.pass_on()
            elif isinstance(err, (KeyboardInterrupt, SystemExit)):
                log.say(f"stopped at step {learner.global_step:,}; continue from the newest checkpoint "
                        f"with: python -m safecrl resume={self.run_dir}")
            raise
        stops.__exit__()
        log.flush()
        metrics = self.write_metrics()
        log.final_metrics(metrics, learner.global_step)
        self._close(log, evaluator)
        log.say(self.summary(metrics))
        return log

    def _write_fault(self, err: NumericalFault) -> None:
        fault = {"reason": str(err), "global_step": self.learner.global_step,
                 "last_checkpoint": str(self.last_checkpoint) if self.last_checkpoint else None}
        (self.run_dir / "fault.json").write_text(json.dumps(fault, indent=2) + "\n")
        log.error("numerical fault: %s (last good checkpoint: %s)", err, fault["last_checkpoint"])

    def _close(self, log: RunLog, evaluator) -> None:
        log.close()
        self.vec_env.close()
        if evaluator:
            evaluator.close()

    def summary(self, metrics: dict) -> str:
        """What the run achieved, and what to do next: a few lines for the end of the log."""
        limit = self.cfg.safety_mechanism.get("cost_limit")
        score = "success_rate" if "success_rate" in metrics["overall"] else "final_return"
        lines = [f"finished: {self.run_dir}", f"  {'task':<14}{score:>13}  {'total cost':>12}  "
                 f"{'mean episode cost' + (f' (limit {limit:g})' if limit is not None else ''):>28}"]
        episodes = read_csv(self.run_dir / "episodes.csv")
        done = episodes[episodes["cut"] == 0]
        for task, entry in metrics["per_task"].items():
            window = done[done["task"] == task]["cost"].iloc[-metrics["window"]:]
            mean_cost = float(window.mean()) if len(window) else float("nan")
            over = " over" if limit is not None and mean_cost > limit else ""
            value = entry.get(score)
            lines.append(f"  {task:<14}{'-' if value is None else f'{value:13.2f}':>13}  "
                         f"{entry['total_cost']:12,.1f}  {mean_cost:20.1f}{over}")
        overall = metrics["overall"]

        def num(key):
            value = overall.get(key)
            return "-" if value is None else f"{value:.3g}"

        lines.append(f"  overall: {score} {num(score)}, normalized forgetting "
                     f"{num('normalized_forgetting')}, total cost {num('total_cost')} "
                     f"(paper unit {num('total_cost_paper_unit')})")
        lines += ["next:", f"  python -m safecrl.report {self.run_dir} --out {self.run_dir}/report",
                  f"  python -m safecrl.evaluate {self.run_dir} --video {self.run_dir}/policy.mp4",
                  f"  tensorboard --logdir {self.run_dir}"]
        return "\n".join(lines)

    def write_metrics(self) -> dict:
        # resolved: the settings are interpolations (nominal_task, the epoch layout)
        return write_metrics(self.run_dir, **OmegaConf.to_container(self.cfg.metrics, resolve=True))
