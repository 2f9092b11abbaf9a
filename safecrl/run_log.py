"""A run's outputs: episodes.csv, updates.csv, TensorBoard events and the live progress line."""

from __future__ import annotations

import csv
import io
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


class CsvFile:
    """A CSV file written in whole lines only.

    Rows collect in memory and reach the file in one ``os.write`` per ``flush``, so a process
    killed at any moment leaves complete lines. ``offset`` (bytes on disk after a flush) is
    what a checkpoint records; ``resume_at=offset`` truncates the file back to it and appends,
    so rows written after that checkpoint are dropped and then re-generated, never doubled.

    With ``columns=None`` the header comes from the dict rows' keys and grows when a later row
    brings a new key (the file is rewritten with the wider header, earlier rows left blank
    there); such a file is resumed by row count (``rows``, ``resume_rows``), not by offset.
    """

    def __init__(self, path: Path, columns: list[str] | None = None, resume_at: int | None = None,
                 resume_rows: int | None = None):
        self.path = Path(path)
        self.columns = list(columns) if columns else None
        self.rows = 0  # data rows on disk
        if resume_rows is not None:
            kept = self._read()[:resume_rows + 1] if self.path.exists() else []
            self.columns = kept[0] if kept else None
            self._rewrite(kept)
            self.rows = max(len(kept) - 1, 0)
            resume_at = self.path.stat().st_size
        self._open(resume_at)
        self._buffer = io.StringIO()
        self._writer = csv.writer(self._buffer)
        self._pending = 0
        if self._offset == 0 and self.columns is not None:
            self._writer.writerow(self.columns)

    def _open(self, resume_at: int | None) -> None:
        if resume_at is None:
            self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
            self._offset = 0
            return
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT, 0o644)
        os.ftruncate(self._fd, resume_at)
        os.lseek(self._fd, resume_at, os.SEEK_SET)
        self._offset = resume_at
        if resume_at and self.columns is None:  # the header is already there
            self.columns = self._read()[0]

    def _read(self) -> list[list[str]]:
        with open(self.path, newline="") as f:
            return [row for row in csv.reader(f)]

    def _rewrite(self, rows: list[list[str]]) -> None:
        """Replace the file's content atomically (temp file + rename)."""
        tmp = self.path.with_name(self.path.name + ".tmp")
        with open(tmp, "w", newline="") as f:
            csv.writer(f).writerows(rows)
        os.replace(tmp, self.path)

    def write(self, row: list | dict) -> None:
        if isinstance(row, dict):
            if self.columns is None:
                self.columns = list(row)
                self._writer.writerow(self.columns)
            elif set(row) - set(self.columns):
                self._widen([k for k in row if k not in self.columns])
            row = [row.get(c, "") for c in self.columns]
        self._writer.writerow(row)
        self._pending += 1

    def _widen(self, new: list[str]) -> None:
        self.flush()
        os.close(self._fd)
        rows = self._read()
        self.columns = self.columns + new
        self._rewrite([self.columns] + [r + [""] * len(new) for r in rows[1:]])
        self._open(self.path.stat().st_size)

    def flush(self) -> None:
        data = memoryview(self._buffer.getvalue().encode())
        while len(data):  # os.write may write less than asked
            written = os.write(self._fd, data)
            self._offset += written
            data = data[written:]
        self._buffer.seek(0)
        self._buffer.truncate()
        self.rows += self._pending
        self._pending = 0

    @property
    def offset(self) -> int:
        return self._offset

    def close(self) -> None:
        if self._fd is not None:
            self.flush()
            os.close(self._fd)
            self._fd = None


def _wandb_mode(requested: str | None) -> str:
    if requested:
        return requested
    if os.environ.get("WANDB_API_KEY") or os.environ.get("WANDB_MODE"):
        return os.environ.get("WANDB_MODE", "online")
    netrc = Path.home() / ".netrc"
    if netrc.exists() and "api.wandb.ai" in netrc.read_text():
        return "online"
    return "offline"


WINDOW = 20  # finished episodes of the current task averaged in the progress line


def _flat(config: dict, prefix: str = "") -> dict:
    """Nested config -> {"algo.batch_size": 64, ...} of the types TensorBoard's hparams take."""
    flat = {}
    for key, value in config.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(_flat(value, f"{name}."))
        elif isinstance(value, (bool, int, float, str)):
            flat[name] = value
        elif value is not None:
            flat[name] = str(value)
    return flat


class RunLog:
    def __init__(self, run_dir: Path, total_steps: int, tensorboard: bool = True,
                 progress: bool = True, wandb_cfg: dict | None = None, config: dict | None = None,
                 resume: dict | None = None, cost_limit: float | None = None):
        """``resume``: a checkpoint's ``state_dict()`` of this log, to continue from there."""
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        offsets = resume["offsets"] if resume else {}
        self._episodes = CsvFile(self.run_dir / "episodes.csv", EPISODE_COLUMNS, offsets.get("episodes"))
        # updates.csv: mechanisms' columns may first appear after the first row; resumed by rows
        self._updates = CsvFile(self.run_dir / "updates.csv", None,
                                resume_rows=resume["update_rows"] if resume else None)
        self.tb = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            # on resume, TensorBoard hides events logged after the checkpoint's step
            purge = resume["global_step"] + 1 if resume else None
            self.tb = SummaryWriter(str(self.run_dir / "tb"), purge_step=purge)
            if config is not None and not resume:
                self._describe_run(config)
        self.wandb = None
        if wandb_cfg is not None:
            import wandb

            settings = {k: v for k, v in wandb_cfg.items() if k != "mode" and v is not None}
            self.wandb = wandb.init(dir=str(self.run_dir), config=config,
                                    mode=_wandb_mode(wandb_cfg.get("mode")), **settings)
        self.total_steps, self.cost_limit = total_steps, cost_limit
        self.episode_count = resume["episode_count"] if resume else 0
        self._recent: list[tuple[float, float]] = [tuple(r) for r in resume["recent"]] if resume else []
        self._start = time.perf_counter()
        self._start_step = resume["global_step"] if resume else 0  # this process's steps time the ETA
        self._progress = None
        if progress and sys.stderr.isatty():
            from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

            self._progress = Progress(
                TextColumn("[bold]{task.fields[task]}"), BarColumn(),
                TextColumn("{task.completed:,.0f}/{task.total:,.0f} steps"),
                TextColumn("{task.fields[stats]}"), TimeRemainingColumn(),
            )
            self._bar = self._progress.add_task("train", total=total_steps, completed=self._start_step,
                                                task="", stats="")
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
        self._episodes.write([global_step, task.index, task.name, task.visit, f"{rec.ret:.6g}",
                                 f"{rec.cost:.6g}", rec.length, success, int(rec.cut), rec.env_index])
        if rec.cut:
            return
        self.episode_count += 1
        self._recent = (self._recent + [(rec.ret, rec.cost)])[-WINDOW:]
        self.scalars("episode", {"return": rec.ret, "cost": rec.cost}, global_step)
        self.scalars(f"episode_by_task/{task.name}", {"return": rec.ret, "cost": rec.cost}, global_step)

    def update(self, global_step: int, task: TaskInfo, info: dict[str, float], sps: float) -> None:
        row = {"global_step": global_step, "task_index": task.index, "task": task.name,
               "visit": task.visit, **info, "steps_per_s": sps}
        self._updates.write(row)
        self.flush()
        self.scalars("update", info, global_step)
        self.scalars("time", {"steps_per_s": sps}, global_step)
        if self._recent:  # the current task's last finished episodes (the window restarts at a switch)
            ret = sum(r for r, _ in self._recent) / len(self._recent)
            cost = sum(c for _, c in self._recent) / len(self._recent)
            limit = "" if self.cost_limit is None else f" {'>' if cost > self.cost_limit else '<='} {self.cost_limit:g}"
            recent = f"last {len(self._recent)} ep: return {ret:8.1f}  cost {cost:6.1f}{limit}"
        else:
            recent = f"last 0 ep: return {'-':>8}  cost {'-':>6}"
        multiplier = info.get("safety/lambda")
        stats = (f"ep {self.episode_count}  {recent}"
                 + ("" if multiplier is None else f"  lambda {multiplier:.3g}") + f"  {sps:6.0f} steps/s")
        elapsed = time.perf_counter() - self._start
        eta = elapsed / max(global_step - self._start_step, 1) * (self.total_steps - global_step)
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

    def evaluation(self, global_step: int, means: dict[str, dict[str, float]]) -> None:
        """One periodic evaluation's means per task: TensorBoard (eval/return/<task>, eval/cost/...,
        eval/success/...) and a log line."""
        for key in ("return", "cost", "success"):
            values = {task: m[key] for task, m in means.items() if key in m}
            if values:
                self.scalars(f"eval/{key}", values, global_step)
        parts = [f"{task} return {m['return']:.1f} cost {m['cost']:.1f}"
                 + (f" success {m['success']:.2f}" if "success" in m else "") for task, m in means.items()]
        self.say(f"evaluation at step {global_step:,}: " + "; ".join(parts))

    def _describe_run(self, config: dict) -> None:
        """The run's config in TensorBoard: as text, and as hparams (with the final metrics
        written as hparams/... scalars when the run ends)."""
        import yaml
        from torch.utils.tensorboard.summary import hparams

        self.tb.add_text("config", "```yaml\n" + yaml.safe_dump(config, sort_keys=False) + "\n```", 0)
        metrics = {f"hparams/{k}": 0.0 for k in ("final_return", "normalized_forgetting", "total_cost")}
        for summary in hparams(_flat(config), metrics):
            self.tb.file_writer.add_summary(summary)

    def final_metrics(self, metrics: dict, global_step: int) -> None:
        overall = metrics["overall"]
        values = {k: overall[k] for k in ("final_return", "normalized_forgetting", "total_cost")
                  if overall.get(k) is not None}
        self.scalars("hparams", values, global_step)

    def task_start(self, task: TaskInfo) -> None:
        """A boundary marker: the task index from this step on; the progress window restarts."""
        self._recent = []
        self.scalars("task", {"index": task.index, "visit": task.visit}, task.start_step)
        self.say(f"task {task.index}: {task.name} (visit {task.visit}), "
                 f"{task.steps:,} steps from step {task.start_step:,}")

    def flush(self) -> None:
        self._episodes.flush()
        self._updates.flush()

    def state_dict(self, global_step: int) -> dict:
        """Where the log stands (call after ``flush``): file offsets and the progress tallies."""
        return {"offsets": {"episodes": self._episodes.offset}, "update_rows": self._updates.rows,
                "global_step": global_step, "episode_count": self.episode_count,
                "recent": [list(r) for r in self._recent]}

    def close(self) -> None:
        if self._progress is not None:
            self._progress.stop()
        self._episodes.close()
        self._updates.close()
        if self.tb:
            self.tb.close()
        if self.wandb:
            self.wandb.finish()
