"""SI, Synaptic Intelligence (Zenke, Poole and Ganguli 2017): importance from the path the
actor's parameters took while they learned a task.

During a task visit every actor step adds to a running path integral

    omega_k -= g_k * delta_k

(``after_actor_step``: g, the loss gradient at the step's start without the penalties; delta,
the parameter's change), the share of the loss's decrease owed to parameter k. At the visit's end
each parameter's importance is omega_k / (Delta_k^2 + xi), Delta_k its displacement over the
visit, clamped at 0 (a parameter whose steps raised the loss is not pulled back); omega starts
again. As in Zenke et al. (and Continual World's SI) the importances add up over visits and the
anchor is the actor's parameters at the latest visit's end; the penalty is EWC's quadratic one,
(lam / 2) sum_k Omega_k (theta_k - theta*_k)^2, so lam / 2 is the paper's c.
"""

from __future__ import annotations

import torch

from safecrl.algos.hooks import TaskInfo
from safecrl.continual.ewc import flat_params
from safecrl.continual.online_ewc import OnlineEWC


class SI(OnlineEWC):
    needs_samples = False  # the importance comes from the steps taken, not from data

    def __init__(self, lam: float = 1.0, xi: float = 0.1, penalty_gradient: bool = True,
                 penalize_log_std: bool = True):
        if xi <= 0:
            raise ValueError(f"continual_mechanism.xi={xi}: must be > 0 (it keeps omega / (Delta^2 + xi) finite)")
        super().__init__(lam, gamma=1.0, penalty_gradient=penalty_gradient, penalize_log_std=penalize_log_std)
        self.xi = float(xi)
        self.omega: torch.Tensor | None = None  # this visit's path integral, per parameter
        self.visit_start: torch.Tensor | None = None  # the actor's parameters when the visit began

    def on_task_start(self, task: TaskInfo) -> None:
        self.visit_start = flat_params(self.learner.actor).detach().clone()
        self.omega = torch.zeros_like(self.visit_start)

    def after_actor_step(self, gradient: torch.Tensor, change: torch.Tensor) -> None:
        self.omega.sub_(gradient * change)

    def parameter_importance(self, samples, weights) -> torch.Tensor:
        displacement = flat_params(self.learner.actor).detach() - self.visit_start
        return (self.omega / (displacement.pow(2) + self.xi)).clamp_min(0.0)

    def log_values(self) -> dict[str, float]:
        return {**super().log_values(), "path_integral": 0.0 if self.omega is None else float(self.omega.sum())}

    def state_dict(self):
        return {**super().state_dict(), "omega": self.omega, "visit_start": self.visit_start}

    def load_state_dict(self, state):
        super().load_state_dict(state)
        if state:
            self.omega, self.visit_start = state["omega"], state["visit_start"]
