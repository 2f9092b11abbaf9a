"""Periodic evaluation of the current policy on every task of the sequence (Continual
World's protocol): a few episodes per task, deterministic actions, no learning."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from safecrl.envs.vector import TaskVectorEnv
from safecrl.run_log import CsvFile

EVAL_COLUMNS = ["global_step", "current_task", "eval_task", "return", "cost", "success"]


class Evaluator:
    def __init__(self, make_env, tasks: list[str], episodes: int, every_steps: int, seed: int,
                 path: Path, deterministic: bool = True, resume_at: int | None = None):
        self.tasks, self.every_steps, self.deterministic = tasks, every_steps, deterministic
        # own env copies, one per episode, seeded apart from training's
        self.envs = TaskVectorEnv(make_env, episodes, seed + 10_000)
        self._csv = CsvFile(path, EVAL_COLUMNS, resume_at)
        self.next_step = every_steps

    def due(self, global_step: int) -> bool:
        return global_step >= self.next_step

    def evaluate(self, learner, global_step: int, current_task: str) -> dict[str, float]:
        """One episode per env copy on every task; returns mean return per task."""
        while self.next_step <= global_step:
            self.next_step += self.every_steps
        means = {}
        for task in self.tasks:
            self.envs.set_task(task)
            results: dict[int, tuple] = {}
            while len(results) < self.envs.num_envs:  # run until every copy ended one episode
                actions = learner.act(self.envs.obs, deterministic=self.deterministic)
                *_, finished = self.envs.step(actions)
                for rec in finished:
                    results.setdefault(rec.env_index, rec)
            for rec in results.values():
                success = "" if rec.success is None else int(rec.success)
                self._csv.write([global_step, current_task, task, f"{rec.ret:.6g}",
                                    f"{rec.cost:.6g}", success])
            means[task] = float(np.mean([r.ret for r in results.values()]))
        self._csv.flush()
        return means

    def state_dict(self) -> dict:
        return {"next_step": self.next_step, "offset": self._csv.offset,
                "envs": self.envs.state_dict() if self.envs.task else None}

    def load_state_dict(self, state: dict) -> None:
        self.next_step = state["next_step"]
        if state["envs"] is not None:
            self.envs.load_state_dict(state["envs"])

    def close(self) -> None:
        self._csv.close()
        self.envs.close()
