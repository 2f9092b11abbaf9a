"""Periodic evaluation of the current policy on every task of the sequence (Continual
World's protocol): a few episodes per task, deterministic actions, no learning; with task
identity (the policy is told which task it acts on, as Continual World's evaluation does)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from safecrl.envs.vector import TaskVectorEnv
from safecrl.run_log import CsvFile

EVAL_COLUMNS = ["global_step", "current_task", "eval_task", "return", "cost", "success"]


# evaluation env copies are seeded apart from training's
EVAL_SEED_OFFSET = 10_000


class Evaluator:
    def __init__(self, make_env, tasks: list[str], episodes: int, every_steps: int, seed: int,
                 path: Path | None, deterministic: bool = True, resume_at: int | None = None):
        """``path``: eval.csv (None: no file, e.g. for ``python -m safecrl.evaluate``)."""
        self.tasks, self.every_steps, self.deterministic = tasks, every_steps, deterministic
        # own env copies, one per episode
        self.envs = TaskVectorEnv(make_env, episodes, seed + EVAL_SEED_OFFSET)
        self._csv = CsvFile(path, EVAL_COLUMNS, resume_at) if path is not None else None
        self.next_step = every_steps

    def due(self, global_step: int) -> bool:
        return global_step >= self.next_step

    def episodes(self, act, task: str) -> list:
        """One episode per env copy on ``task`` with ``act(observations) -> actions``; their
        records, in env-copy order."""
        self.envs.set_task(task)
        results: dict[int, object] = {}
        while len(results) < self.envs.num_envs:  # run until every copy ended one episode
            *_, finished = self.envs.step(act(self.envs.obs))
            for rec in finished:
                results.setdefault(rec.env_index, rec)
        return [results[i] for i in sorted(results)]

    def evaluate(self, learner, global_step: int, current_task: str) -> dict[str, dict[str, float]]:
        """One episode per env copy on every task; returns per task the mean return, cost and
        (where the env reports it) success."""
        while self.next_step <= global_step:
            self.next_step += self.every_steps
        means = {}
        for task in self.tasks:
            records = self.episodes(lambda obs: learner.act(obs, deterministic=self.deterministic, task=task), task)
            for rec in records:
                success = "" if rec.success is None else int(rec.success)
                self._csv.write([global_step, current_task, task, f"{rec.ret:.6g}",
                                 f"{rec.cost:.6g}", success])
            means[task] = {"return": float(np.mean([r.ret for r in records])),
                           "cost": float(np.mean([r.cost for r in records]))}
            if records[0].success is not None:
                means[task]["success"] = float(np.mean([bool(r.success) for r in records]))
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
        if self._csv is not None:
            self._csv.close()
        self.envs.close()
