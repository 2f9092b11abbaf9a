"""A trained policy, loaded from a run directory: ``safecrl.load_policy(run_dir)``.

    policy = safecrl.load_policy("outputs/halfcheetah/ppo/2026-12-15_10-00-00_seed0")
    env = policy.make_env("back")                 # the run's own env settings, that damage
    obs, _ = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(policy.act(obs))    # or act(obs, task="back")

``checkpoint`` picks which policy: None for the newest, a name (``step_000001000000``), a path,
or ``task_end=K`` for the one at the end of the run's task K (0-based; kept by
``checkpoint.keep_task_ends``). ``act(obs, task=...)`` acts with task identity: a run whose
mechanism keeps a view of the actor per task (PackNet) uses that task's weights and normaliser.
Only the actor, the observation normaliser and those views are read (with
torch's weights-only loader); nothing is trained, and no Hydra machinery runs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from safecrl import checkpoint as checkpoints
from safecrl.algos.hooks import TaskView
from safecrl.algos.networks import GaussianActor, RunningNormalizer
from safecrl.envs.task_sequence import TaskSequence


def run_config(run_dir: Path) -> DictConfig:
    """A run's own config: run_config/ (what resume reads), else .hydra/, else an exported
    result's config.yaml."""
    for path in (run_dir / "run_config" / "config.yaml", run_dir / ".hydra" / "config.yaml",
                 run_dir / "config.yaml"):
        if path.exists():
            return OmegaConf.load(path)
    raise FileNotFoundError(f"{run_dir}: not a safecrl run directory (no run_config/config.yaml)")


def task_end_steps(cfg: DictConfig) -> list[int]:
    """The global step at the end of each task of a run's sequence."""
    sequence = TaskSequence(cfg.task_sequence.tasks, cfg.task_sequence.steps_per_task)
    return [task.start_step + task.steps for task in sequence]


def find_checkpoint(run_dir: Path, cfg: DictConfig, checkpoint: str | Path | None = None,
                    task_end: int | None = None) -> Path:
    """The checkpoint file meant by a name, a path, a task end, or None (the newest)."""
    kept = checkpoints.list_checkpoints(run_dir)
    if task_end is not None:
        ends = task_end_steps(cfg)
        if not 0 <= task_end < len(ends):
            raise ValueError(f"task_end={task_end}: the run has tasks 0 to {len(ends) - 1}")
        path = checkpoints.checkpoint_path(run_dir, ends[task_end])
        if not path.exists():
            raise FileNotFoundError(f"{path}: not kept (checkpoint.keep_task_ends was off, or the "
                                    f"run has not reached the end of task {task_end}); kept: "
                                    f"{', '.join(p.stem for p in kept) or 'none'}")
        return path
    if checkpoint is None:
        if not kept:
            raise FileNotFoundError(f"{run_dir}: no checkpoint in {checkpoints.CHECKPOINT_DIR}/")
        return kept[-1]
    path = Path(checkpoint)
    if not path.exists():
        path = run_dir / checkpoints.CHECKPOINT_DIR / (path.name if path.suffix == ".pt" else f"{path.name}.pt")
    if not path.exists():
        raise FileNotFoundError(f"checkpoint {checkpoint}: not found; kept: "
                                f"{', '.join(p.stem for p in kept) or 'none'}")
    return path


@dataclass
class Policy:
    """A trained actor with the normaliser and action handling it was trained with."""

    actor: GaussianActor
    normalizer: RunningNormalizer | None
    act_low: np.ndarray
    act_high: np.ndarray
    action_clip: bool
    config: DictConfig  # the run's whole config (env settings: config.env)
    checkpoint: Path
    global_step: int
    generator: torch.Generator = field(default_factory=lambda: torch.Generator().manual_seed(0))
    # task name -> how to act on it with task identity (a mechanism's view, e.g. PackNet's): the
    # actor's parameters kept and the normaliser to use (None: the policy's own)
    task_views: dict[str, TaskView] = field(default_factory=dict)

    @property
    def tasks(self) -> list[str]:
        return list(dict.fromkeys(self.config.task_sequence.tasks))

    @torch.no_grad()
    def act(self, obs: np.ndarray, deterministic: bool = True, task: str | None = None) -> np.ndarray:
        """Env-ready actions for raw observations, one or a batch: the mean action (or a
        sample, ``deterministic=False``), clipped as the run clipped them; ``task``: the task
        acted on, with task identity (the run's view of the actor for it, if it has one)."""
        batch = np.atleast_2d(obs)
        view = self.task_views.get(task)
        normalizer = self.normalizer if view is None or view.normalizer is None else view.normalizer
        normalized = batch if normalizer is None else normalizer(batch)
        obs_t = torch.as_tensor(normalized, dtype=torch.float32)
        mean = self.actor.mean(obs_t) if view is None else self.actor.masked_mean(obs_t, view.keep)
        act = mean if deterministic else mean + self.actor.log_std.exp() * torch.randn(
            mean.shape, generator=self.generator)
        act = act.numpy()
        if self.action_clip:
            act = np.clip(act, self.act_low, self.act_high)
        return act if np.ndim(obs) > 1 else act[0]

    def make_env(self, task: str | None = None, **kwargs) -> gym.Env:
        """A Gymnasium env of the run's benchmark with its settings (``task``: a task name of
        the run; default its first), wrapped as in training; ``kwargs`` go to gymnasium.make."""
        return make_run_env(self.config, task or self.tasks[0], **kwargs)


def make_run_env(cfg: DictConfig, task: str, **kwargs) -> gym.Env:
    """The run's env of ``task`` as training stepped it: its mechanisms' wrappers included
    (e.g. Saute's remaining budget in the observation)."""
    from safecrl.runner import build_mechanisms, env_factory

    return env_factory(cfg.env, [m.wrap_env for m in build_mechanisms(cfg)], **kwargs)(task)


def load_policy(run_dir: str | Path, checkpoint: str | Path | None = None,
                task_end: int | None = None, seed: int = 0) -> Policy:
    """The policy of a run directory at a checkpoint (see the module's docstring)."""
    run_dir = Path(run_dir)
    cfg = run_config(run_dir)
    path = find_checkpoint(run_dir, cfg, checkpoint, task_end)
    state = checkpoints.load(path)
    learner = state["learner"]
    algo = cfg.algo
    probe = make_run_env(cfg, str(cfg.task_sequence.tasks[0]))
    space = probe.action_space
    obs_dim = probe.observation_space.shape[0]
    probe.close()
    actor = GaussianActor(obs_dim, space.shape[0], list(algo.hidden_sizes), algo.get("activation", "tanh"))
    actor.load_state_dict(learner["actor"])
    actor.eval()
    normalizer = None
    if algo.get("obs_normalize", True) and learner.get("normalizer"):
        normalizer = RunningNormalizer(obs_dim, algo.get("obs_clip", 5.0))
        normalizer.load_state_dict(learner["normalizer"])
    views = {task: TaskView(torch.as_tensor(view["keep"], dtype=torch.float32),
                            None if normalizer is None or view["normalizer"] is None
                            else normalizer.snapshot(view["normalizer"]))
             for task, view in learner.get("task_views", {}).items()}
    return Policy(actor, normalizer, space.low, space.high, bool(algo.get("action_clip", True)), cfg, path,
                  int(state["global_step"]), torch.Generator().manual_seed(seed), views)
