"""A run's outputs: episodes.csv, updates.csv, TensorBoard events and the live progress line."""

from __future__ import annotations

import csv
import logging
import os
import sys
import time
from pathlib import Path

from safecrl.envs.task_sequence import TaskInfo
from safecrl.envs.vector import EpisodeRecord

log = logging.getLogger("safecrl")

EPISODE_COLUMNS = ["global_step", "task_index", "task", "visit", "return", "cost", "length",
                   "success", "cut", "env_index"]


def _wandb_mode(requested: str | None) -> str:
    if requested:
        return requested
    if os.environ.get("WANDB_API_KEY") or os.environ.get("WANDB_MODE"):
        return os.environ.get("WANDB_MODE", "online")
    netrc = Path.home() / ".netrc"
    if netrc.exists() and "api.wandb.ai" in netrc.read_text():
        return "online"
    return "offline"


class RunLog:
    def __init__(self, run_dir: Path, total_steps: int, tensorboard: bool = True,
                 progress: bool = True, wandb_cfg: dict | None = None, config: dict | None = None):
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self._episodes_file = open(self.run_dir / "episodes.csv", "w", newline="")
        self._episodes = csv.writer(self._episodes_file)
        self._episodes.writerow(EPISODE_COLUMNS)
        self._updates_file = open(self.run_dir / "updates.csv", "w", newline="")
        self._updates: csv.DictWriter | None = None
        self.tb = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self.tb = SummaryWriter(str(self.run_dir / "tb"))
        self.wandb = None
        if wandb_cfg is not None:
            import wandb

            settings = {k: v for k, v in wandb_cfg.items() if k != "mode" and v is not None}
            self.wandb = wandb.init(dir=str(self.run_dir), config=config,
                                    mode=_wandb_mode(wandb_cfg.get("mode")), **settings)
        self.total_steps = total_steps
        self.episode_count = 0
        self._recent: list[tuple[float, float]] = []
        self._start = time.perf_counter()
        self._progress = None
        if progress and sys.stderr.isatty():
            from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

            self._progress = Progress(
                TextColumn("[bold]{task.fields[task]}"), BarColumn(),
                TextColumn("{task.completed:,.0f}/{task.total:,.0f} steps"),
                TextColumn("{task.fields[stats]}"), TimeRemainingColumn(),
            )
            self._bar = self._progress.add_task("train", total=total_steps, task="", stats="")
            self._progress.start()

    def say(self, message: str) -> None:
        """A log line that does not tear the live progress display."""
        if self._progress is not None:
            self._progress.console.print(message)
            for handler in logging.getLogger().handlers:  # still write Hydra's log file
                if isinstance(handler, logging.FileHandler):
                    handler.emit(log.makeRecord("safecrl", logging.INFO, "", 0, message, None, None))
        else:
            log.info(message)

    def episode(self, global_step: int, task: TaskInfo, rec: EpisodeRecord) -> None:
        success = "" if rec.success is None else int(rec.success)
        self._episodes.writerow([global_step, task.index, task.name, task.visit, f"{rec.ret:.6g}",
                                 f"{rec.cost:.6g}", rec.length, success, int(rec.cut), rec.env_index])
        if rec.cut:
            return
        self.episode_count += 1
        self._recent = (self._recent + [(rec.ret, rec.cost)])[-20:]
        self.scalars("episode", {"return": rec.ret, "cost": rec.cost}, global_step)

    def update(self, global_step: int, task: TaskInfo, info: dict[str, float], sps: float) -> None:
        row = {"global_step": global_step, "task_index": task.index, "task": task.name,
               "visit": task.visit, **info, "steps_per_s": sps}
        if self._updates is None:
            self._updates = csv.DictWriter(self._updates_file, fieldnames=list(row))
            self._updates.writeheader()
        self._updates.writerow(row)
        self._updates_file.flush()
        self._episodes_file.flush()
        self.scalars("update", info, global_step)
        self.scalars("time", {"steps_per_s": sps}, global_step)
        if self._recent:  # the last 20 finished episodes
            ret = sum(r for r, _ in self._recent) / len(self._recent)
            cost = sum(c for _, c in self._recent) / len(self._recent)
            recent = f"return {ret:8.1f}  cost {cost:6.1f}"
        else:
            recent = f"return {'-':>8}  cost {'-':>6}"
        stats = f"ep {self.episode_count}  {recent}  {sps:6.0f} steps/s"
        elapsed = time.perf_counter() - self._start
        eta = elapsed / max(global_step, 1) * (self.total_steps - global_step)
        line = (f"task {task.index} {task.name:<10} step {global_step:>10,}/{self.total_steps:,}  "
                f"{stats}  eta {eta / 60:5.1f} min")
        if self._progress is not None:
            self._progress.update(self._bar, completed=global_step,
                                  task=f"{task.index}:{task.name}", stats=stats)
        self.say(line)

    def scalars(self, prefix: str, values: dict[str, float], global_step: int) -> None:
        """The same scalars to TensorBoard and (where configured) Weights & Biases."""
        if self.tb:
            for key, value in values.items():
                self.tb.add_scalar(f"{prefix}/{key}", value, global_step)
        if self.wandb:
            self.wandb.log({f"{prefix}/{k}": v for k, v in values.items()}, step=global_step)

    def task_start(self, task: TaskInfo) -> None:
        """A boundary marker: the task index from this step on."""
        self.scalars("task", {"index": task.index, "visit": task.visit}, task.start_step)
        self.say(f"task {task.index}: {task.name} (visit {task.visit}), "
                 f"{task.steps:,} steps from step {task.start_step:,}")

    def close(self) -> None:
        if self._progress is not None:
            self._progress.stop()
        for f in (self._episodes_file, self._updates_file):
            f.flush()
            f.close()
        if self.tb:
            self.tb.close()
        if self.wandb:
            self.wandb.finish()
