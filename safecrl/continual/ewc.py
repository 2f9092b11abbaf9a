"""EWC (Kirkpatrick et al. 2017) on the actor: remember each finished task visit.

At the end of every task visit it stores an anchor theta* (the actor's parameters) and a
diagonal empirical Fisher F (mean squared per-sample gradient of log pi(a|s) under the final
policy), both detached copies. Every actor step then adds

    (lam / 2) * sum_k sum_i F_k,i (theta_i - theta*_k,i)^2.

The sum over visits is kept in closed form: with A = sum_k F_k and m = sum_k F_k theta*_k / A,
the penalty is (lam / 2) * sum_i A_i (theta_i - m_i)^2 plus a constant, so its cost per step
does not grow with the number of stored visits.

Conventions (docs/conventions.md): ``penalty_gradient=False`` reproduces the paper's code,
whose anchors were saved without detaching them, so the penalty's gradient was exactly zero:
the value is computed and logged, its gradient is not applied. ``memory="per_task"`` keeps one
(anchor, Fisher) pair per task name, a revisit overwriting it (the paper's code), instead of one
per visit.

``penalize_log_std=False`` leaves the Gaussian policy's state-independent log-std out of the
penalty. Its Fisher is 2 for every log-std whatever the data (E[(z^2 - 1)^2], z ~ N(0, 1)), so
on it EWC is a plain L2 pull toward each anchor that grows by 2 lam with every stored visit and
can hold the policy's width where the first task left it (docs/reproduction.md).
"""

from __future__ import annotations

import torch
from torch.func import functional_call, grad, vmap

from safecrl.algos.hooks import Mechanism, TaskInfo


def flat_params(module: torch.nn.Module) -> torch.Tensor:
    return torch.cat([p.reshape(-1) for p in module.parameters()])


def per_sample_fisher(actor: torch.nn.Module, obs: torch.Tensor, act: torch.Tensor,
                      weights: torch.Tensor, chunk: int = 1024) -> torch.Tensor:
    """(1/N) sum_n w_n (d log pi(a_n|s_n) / d theta)^2, flat over the actor's parameters;
    per-sample gradients vectorised with torch.func. The reference for the closed form that
    EWC uses (``FlatNetworks.actor_fisher``), which works for any actor module."""
    params = {k: v.detach() for k, v in actor.named_parameters()}

    def log_prob(p, o, a):
        return functional_call(actor, p, (o.unsqueeze(0), a.unsqueeze(0))).squeeze(0)

    sample_grads = vmap(grad(log_prob), in_dims=(None, 0, 0))
    total = torch.zeros(sum(v.numel() for v in params.values()))
    for start in range(0, len(obs), chunk):
        grads = sample_grads(params, obs[start:start + chunk], act[start:start + chunk])
        squared = torch.cat([g.reshape(g.shape[0], -1) for g in grads.values()], dim=1).pow(2)
        total += weights[start:start + chunk] @ squared
    return total / len(obs)


def log_std_mask(actor: torch.nn.Module) -> torch.Tensor:
    """0 on the actor's ``log_std`` entries of ``flat_params(actor)``, 1 elsewhere."""
    return torch.cat([torch.full((p.numel(),), float(name != "log_std"))
                      for name, p in actor.named_parameters()])


MEMORIES = ("per_visit", "per_task")


class EWC(Mechanism):
    name = "continual"
    needs_samples = True  # False: the importance does not depend on the data (L2)

    def __init__(self, lam: float = 10.0, fisher_samples: int | None = None,
                 penalty_gradient: bool = True, memory: str = "per_visit", penalize_log_std: bool = True):
        """``fisher_samples``: None uses the last epoch's samples; N collects N fresh steps of
        the final policy on the finished task (not counted in the task's budget)."""
        if memory not in MEMORIES:
            raise ValueError(f"continual_mechanism.memory={memory!r}: allowed: {', '.join(MEMORIES)}")
        self.lam, self.fisher_samples = float(lam), fisher_samples
        self.penalty_gradient, self.memory_scope = bool(penalty_gradient), memory
        self.penalize_log_std = bool(penalize_log_std)
        self.memory: list[tuple[str, torch.Tensor, torch.Tensor]] = []  # (task, anchor, Fisher)
        self.importance: torch.Tensor | None = None  # A = sum of Fishers
        self.center: torch.Tensor | None = None  # m: Fisher-weighted mean of the anchors
        self.lam_importance: torch.Tensor | None = None  # lam * A, precomputed for the gradient
        self.last_fisher_mean = 0.0
        self.visits = 0  # finished task visits consolidated so far

    # --- what a variant may change ---------------------------------------------------------
    def sample_weights(self, costs: torch.Tensor) -> torch.Tensor:
        return torch.ones_like(costs)

    def consolidate(self, task: TaskInfo, anchor: torch.Tensor, fisher: torch.Tensor) -> None:
        """Add one visit's (anchor, Fisher) pair to the memory and refresh A and m."""
        if self.memory_scope == "per_task":  # a revisit replaces the task's pair
            self.memory = [entry for entry in self.memory if entry[0].split(":", 1)[1] != task.name]
        self.memory.append((f"{task.index}:{task.name}", anchor, fisher))
        importance = torch.stack([f for _, _, f in self.memory]).sum(0)
        weighted = torch.stack([f * a for _, a, f in self.memory]).sum(0)
        self.set_penalty(importance,
                         torch.where(importance > 0, weighted / importance.clamp_min(1e-30), anchor))

    def set_penalty(self, importance: torch.Tensor | None, center: torch.Tensor | None) -> None:
        """The penalty's A and m; lam * A is kept ready for the per-step gradient."""
        self.importance, self.center = importance, center
        self.lam_importance = None if importance is None else self.lam * importance

    # --- hooks -----------------------------------------------------------------------------
    def parameter_importance(self, samples: dict[str, torch.Tensor], weights: torch.Tensor) -> torch.Tensor:
        """Each actor parameter's importance for the finished visit (flat): EWC's diagonal
        Fisher, in closed form on the learner's flat networks (equal to per_sample_fisher, tested)."""
        return self.learner.nets.actor_fisher(samples["obs"], samples["act"], weights)

    def on_task_end(self, task: TaskInfo) -> None:
        samples = weights = None
        if self.needs_samples:
            samples = None if self.fisher_samples else self.learner.last_batch
            if samples is None:  # asked for fresh samples, or no update since a resume (all skipped)
                samples = self.learner.policy_samples(int(self.fisher_samples or self.learner.steps_per_epoch))
            weights = self.sample_weights(samples["cost"])
        fisher = self.parameter_importance(samples, weights)
        if not self.penalize_log_std:
            fisher = fisher * log_std_mask(self.learner.actor)
        self.last_fisher_mean = float(fisher.mean())
        self.consolidate(task, flat_params(self.learner.actor).detach().clone(), fisher)
        self.visits += 1

    def actor_penalty(self, theta):
        if self.importance is None:
            return None
        displacement = theta - self.center
        grad = self.lam_importance * displacement  # lam * A * (theta - m)
        if not self.penalty_gradient:  # the paper's code: the value, with an exactly-zero gradient
            return 0.5 * grad.dot(displacement), torch.zeros_like(grad)
        return 0.5 * grad.dot(displacement), grad

    def actor_penalty_gradient(self, theta):
        if self.importance is None or not self.penalty_gradient:
            return None  # no memory yet, or the paper's code: a gradient of exact zeros adds nothing
        return self.lam_importance * (theta - self.center)

    def penalty(self) -> float:
        """The exact penalty, summed visit by visit (for logging)."""
        theta = flat_params(self.learner.actor).detach()
        return sum(0.5 * self.lam * float((f * (theta - a).pow(2)).sum()) for _, a, f in self.memory)

    def log_values(self) -> dict[str, float]:
        if self.importance is None:
            return {"penalty": 0.0, "penalty_grad_norm": 0.0, "visits": 0.0, "fisher_mean": 0.0}
        theta = flat_params(self.learner.actor).detach()
        grad_norm = float((self.lam * self.importance * (theta - self.center)).norm())
        return {"penalty": self.penalty(), "penalty_grad_norm": grad_norm,
                "visits": float(self.visits), "fisher_mean": self.last_fisher_mean}

    def state_dict(self):
        return {"memory": self.memory, "importance": self.importance, "center": self.center,
                "visits": self.visits, "last_fisher_mean": self.last_fisher_mean}

    def load_state_dict(self, state):
        if state:
            self.memory, self.visits = state["memory"], state["visits"]
            self.last_fisher_mean = state.get("last_fisher_mean", 0.0)
            self.set_penalty(state["importance"], state["center"])
