"""Online EWC (Schwarz et al. 2018): one running Fisher and one anchor for all tasks.

At each task end: F <- gamma * F + F_new and theta* <- the current parameters, so memory
and cost stay constant however many tasks are visited.
"""

from __future__ import annotations

import torch

from safecrl.algos.hooks import TaskInfo
from safecrl.continual.ewc import EWC


class OnlineEWC(EWC):
    def __init__(self, lam: float = 10.0, gamma: float = 1.0, **ewc_options):
        super().__init__(lam, **ewc_options)
        self.gamma = float(gamma)

    def consolidate(self, task: TaskInfo, anchor: torch.Tensor, fisher: torch.Tensor) -> None:
        running = fisher if self.importance is None else self.gamma * self.importance + fisher
        self.memory = [(f"{task.index}:{task.name}", anchor, running)]
        self.set_penalty(running, anchor)
