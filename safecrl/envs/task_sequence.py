"""A task sequence: task names, each with a step budget, visited in order."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator, Sequence


@dataclass(frozen=True)
class TaskInfo:
    """One entry of the task sequence."""

    name: str  # task name, e.g. "back"
    index: int  # position in the sequence, from 0
    visit: int  # how many times this task name was visited before, from 0
    steps: int  # env-step budget of this entry
    start_step: int  # global env step at which it begins
    sequence_length: int = 1  # entries in the whole sequence


class TaskSequence:
    def __init__(self, tasks: Sequence[str], steps_per_task: int | Sequence[int]):
        self.tasks = [str(t) for t in tasks]
        if isinstance(steps_per_task, int):
            steps_per_task = [steps_per_task] * len(self.tasks)
        self.steps = [int(s) for s in steps_per_task]
        if len(self.steps) != len(self.tasks):
            raise ValueError("task_sequence.steps_per_task: need one budget per task or a single int")

    @property
    def total_steps(self) -> int:
        return sum(self.steps)

    @property
    def distinct_tasks(self) -> list[str]:
        return list(dict.fromkeys(self.tasks))

    def __len__(self) -> int:
        return len(self.tasks)

    def __iter__(self) -> Iterator[TaskInfo]:
        visits: dict[str, int] = {}
        start = 0
        for index, (name, steps) in enumerate(zip(self.tasks, self.steps)):
            yield TaskInfo(name, index, visits.get(name, 0), steps, start, len(self.tasks))
            visits[name] = visits.get(name, 0) + 1
            start += steps
