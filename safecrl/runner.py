"""Drive a learner through a task sequence: exact task switches, hooks, logging, checkpoints."""

from __future__ import annotations

import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

import safecrl.envs  # noqa: F401  (registers the environments)
from safecrl.config_check import ConfigError, check_config
from safecrl.envs.task_sequence import TaskSequence
from safecrl.envs.vector import TaskVectorEnv
from safecrl.run_log import RunLog

# env config keys the runner consumes itself; every other key is passed to gymnasium.make
_RUNNER_ENV_KEYS = {"name", "id", "task_kwarg", "max_episode_steps"}


def env_factory(env_cfg: DictConfig):
    kwargs = {k: v for k, v in OmegaConf.to_container(env_cfg, resolve=True).items()
              if k not in _RUNNER_ENV_KEYS}

    def make(task: str) -> gym.Env:
        return gym.make(env_cfg.id, max_episode_steps=env_cfg.max_episode_steps,
                        **{env_cfg.task_kwarg: task}, **kwargs)

    return make


class Runner:
    def __init__(self, cfg: DictConfig, run_dir: str | Path):
        check_config(cfg)
        self.cfg, self.run_dir = cfg, Path(run_dir)
        self.sequence = TaskSequence(cfg.task_sequence.tasks, cfg.task_sequence.steps_per_task)
        self.make_env = env_factory(cfg.env)
        probe = None
        for task in self.sequence.distinct_tasks:  # fail on a bad task name before training
            try:
                probe = self.make_env(task)
            except (ValueError, TypeError) as err:
                raise ConfigError(f"task_sequence.tasks: {err}") from None
            probe.close()
        torch.set_num_threads(cfg.torch_threads)
        obs_dim = probe.observation_space.shape[0]
        space = probe.action_space
        trusted = list(cfg.trusted_targets)  # Hydra only builds classes from these packages
        mechanisms = [instantiate(cfg.safety_mechanism, _execution_whitelist_=trusted),
                      instantiate(cfg.continual_mechanism, _execution_whitelist_=trusted)]
        self.learner = instantiate(
            cfg.algo, _execution_whitelist_=trusted, obs_dim=obs_dim, act_dim=space.shape[0], act_low=space.low,
            act_high=space.high, mechanisms=mechanisms, total_steps=self.sequence.total_steps,
            seed=cfg.seed, _convert_="all",
        )
        self.vec_env = TaskVectorEnv(self.make_env, cfg.num_envs, cfg.seed)

    def run(self) -> RunLog:
        cfg, learner = self.cfg, self.learner
        log = RunLog(self.run_dir, self.sequence.total_steps, tensorboard=cfg.tensorboard,
                     progress=cfg.progress)
        try:
            for task in self.sequence:
                self.vec_env.set_task(task.name)
                learner.on_task_start(task)
                log.say(f"task {task.index}: {task.name} (visit {task.visit}), "
                        f"{task.steps:,} steps from step {task.start_step:,}")
                done = 0
                while done < task.steps:
                    n = min(learner.steps_per_epoch, task.steps - done)
                    t0 = time.perf_counter()
                    buf, episodes = learner.collect(self.vec_env, n)
                    epoch_start = task.start_step + done
                    for offset, record in episodes:
                        log.episode(epoch_start + offset, task, record)
                    info = learner.update(buf)
                    done += n
                    log.update(task.start_step + done, task, info, n / (time.perf_counter() - t0))
                for record in self.vec_env.cut_episodes():
                    log.episode(task.start_step + task.steps, task, record)
                learner.on_task_end(task)
                self.save_checkpoint()
        except BaseException:
            self.save_checkpoint()  # keep what was learned when a run fails or is interrupted
            raise
        finally:
            log.close()
            self.vec_env.close()
        return log

    def save_checkpoint(self) -> None:
        torch.save(self.learner.state_dict(), self.run_dir / "checkpoint.pt")


def evaluate(learner, make_env, task: str, episodes: int, seed: int = 0) -> tuple[float, float]:
    """Mean return and cost of the deterministic policy over a few episodes (no learning)."""
    env = make_env(task)
    rets, costs = [], []
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep)
        ret = cost = 0.0
        done = False
        while not done:
            obs, r, term, trunc, info = env.step(learner.act(obs, deterministic=True)[0])
            ret += r
            cost += info.get("cost", 0.0)
            done = term or trunc
        rets.append(ret)
        costs.append(cost)
    env.close()
    return float(np.mean(rets)), float(np.mean(costs))
