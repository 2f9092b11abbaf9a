"""CF-EWC (the paper's Cost-Fisher EWC): EWC whose Fisher counts safe samples more.

Each sample's squared gradient is weighted by 1 / (1 + c_n), c_n its step cost, so the
parameters that matter for the task's safe behaviour are the ones held in place.
``normalize_cost`` divides costs by their largest value first (for costs on other scales,
e.g. degrees of mug tilt).
"""

from __future__ import annotations

import torch

from safecrl.continual.ewc import EWC


class CostFisherEWC(EWC):
    def __init__(self, lam: float = 10.0, fisher_samples: int | None = None,
                 normalize_cost: bool = False):
        super().__init__(lam, fisher_samples)
        self.normalize_cost = normalize_cost

    def sample_weights(self, costs: torch.Tensor) -> torch.Tensor:
        if self.normalize_cost and costs.max() > 0:
            costs = costs / costs.max()
        return 1.0 / (1.0 + costs)
