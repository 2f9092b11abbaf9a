"""CF-EWC (the paper's Cost-Fisher EWC): EWC whose Fisher counts safe samples more.

Each sample's squared gradient is weighted by 1 / (1 + c_n / cost_scale), c_n its step cost, so
the parameters that matter for the task's safe behaviour are the ones held in place. With
``cost_scale=None`` the costs enter as they are (the paper: costs of 0 or 1 on the MuJoCo
tasks); a fixed scale puts costs of another unit on a comparable footing (Safe Continual World's
tilt in degrees: 90, a mug on its side, weighs like a cost of 1), the same in every batch.
"""

from __future__ import annotations

import torch

from safecrl.continual.ewc import EWC


class CostFisherEWC(EWC):
    def __init__(self, lam: float = 10.0, cost_scale: float | None = None, **ewc_options):
        super().__init__(lam, **ewc_options)
        if cost_scale is not None and not cost_scale > 0:
            raise ValueError(f"continual_mechanism.cost_scale={cost_scale!r}: must be > 0 (or null)")
        self.cost_scale = cost_scale

    def sample_weights(self, costs: torch.Tensor) -> torch.Tensor:
        if self.cost_scale is not None:
            costs = costs / self.cost_scale
        return 1.0 / (1.0 + costs)
