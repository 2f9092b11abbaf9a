"""TRPO: one natural-gradient actor step per epoch (conjugate gradient + line search).

Shares rollout, critics, normalisation and logging with PPO through the base. A mechanism
may replace the actor's step through the ``trust_region_step`` hook (CPO does).
"""

from __future__ import annotations

import torch
from torch.nn.utils import parameters_to_vector

from safecrl.algos.base import OnPolicyBase
from safecrl.algos.buffer import shuffled_minibatches
from safecrl.algos.gaussian import GaussianFisher
from safecrl.algos.hooks import TrustRegion


@torch.no_grad()
def assign_parameters(vector: torch.Tensor, params: list[torch.Tensor]) -> None:
    """Copy a flat vector into the parameters in place (they are views of the flat buffer)."""
    start = 0
    for p in params:
        p.copy_(vector[start:start + p.numel()].view_as(p))
        start += p.numel()


def conjugate_gradient(hvp, b: torch.Tensor, iters: int, tol: float = 1e-10) -> torch.Tensor:
    """Solve H x = b for symmetric positive-definite H given only products H v."""
    x = torch.zeros_like(b)
    r, p = b.clone(), b.clone()
    rr = r @ r
    for _ in range(iters):
        hp = hvp(p)
        alpha = rr / (p @ hp + 1e-12)
        x += alpha * p
        r -= alpha * hp
        rr_new = r @ r
        if rr_new < tol:
            break
        p = r + (rr_new / rr) * p
        rr = rr_new
    return x


# how the KL of the diagonal Gaussian is reduced over action dimensions: sum (the true KL, as
# PPO's early stop uses) or mean (the paper's code and OmniSafe: an act_dim times wider region)
KL_ACTION_DIMS = ("sum", "mean")
# how the conjugate gradient's Fisher-vector products are computed: analytic (GaussianFisher: the
# Fisher in closed form, about half the cost) or autograd (double backward through the KL, the
# rounding of every run before 2026-12-24); the same mathematics
FISHER_PRODUCTS = ("analytic", "autograd")


class TRPO(OnPolicyBase):
    optional_hooks_called = ("trust_region_step",)

    def __init__(self, *args, target_kl: float = 0.01, cg_iters: int = 15, cg_damping: float = 0.1,
                 line_search_steps: int = 15, line_search_decay: float = 0.8,
                 kl_action_dims: str = "sum", fisher_product: str = "analytic", **kwargs):
        if kl_action_dims not in KL_ACTION_DIMS:
            raise ValueError(f"algo.kl_action_dims={kl_action_dims!r}: allowed: {', '.join(KL_ACTION_DIMS)}")
        if fisher_product not in FISHER_PRODUCTS:
            raise ValueError(f"algo.fisher_product={fisher_product!r}: allowed: {', '.join(FISHER_PRODUCTS)}")
        super().__init__(*args, **kwargs)
        self.target_kl, self.cg_iters, self.cg_damping = target_kl, cg_iters, cg_damping
        self.line_search_steps, self.line_search_decay = line_search_steps, line_search_decay
        self.kl_action_dims, self.fisher_product = kl_action_dims, fisher_product

    def _optimize(self, batch: dict[str, torch.Tensor]) -> dict[str, float]:
        info, extra = self._actor_step(batch)
        data = {k: batch[k] for k in ("obs", "ret_r", "ret_c")}
        if extra is not None and "ret_r" in extra:  # replayed targets join the critics' regression
            data = {k: torch.cat([v, extra[k]]) for k, v in data.items()}
        n = len(data["obs"])
        totals, steps = torch.zeros(2), 0
        for _ in range(self.update_iters):  # critics: minibatch regression, as in PPO
            perm = torch.from_numpy(self.rng.permutation(n))
            for mb in shuffled_minibatches(data, perm, self.batch_size):
                losses, ok = self.nets.critic_step(mb)  # critic_losses' gradient and Adam (fused.py)
                if ok:
                    totals += losses
                    steps += 1
                else:
                    self.fault("non-finite loss or gradient")  # raises, or the step is dropped
        loss_v, loss_c = (totals / max(steps, 1)).tolist()
        info.update(loss_v=loss_v, loss_c=loss_c,
                    entropy=self.actor.entropy().item(), update_iters_done=self.update_iters)
        return info

    def _surrogates(self, batch, extra=None) -> tuple[torch.Tensor, torch.Tensor]:
        """(reward objective, cost surrogate): means of ratio * advantage (the objective also
        over the mechanisms' extra samples, each counting like one of the batch's); the
        objective subtracts the mechanisms' actor-loss terms. Closed-form penalties are left
        to ``_penalty`` (their gradient does not come from autograd)."""
        log_prob = self.actor.log_prob(batch["obs"], batch["act"])
        ratio = torch.exp(log_prob - batch["logp"])
        objective = (ratio * batch["adv"]).mean()
        if extra is not None:
            ratio_extra = torch.exp(self.actor.log_prob(extra["obs"], extra["act"]) - extra["logp"])
            objective = objective + (ratio_extra * extra["adv"]).sum() / len(batch["obs"])
        extra = self.extra_actor_loss(batch)
        if extra is not None:
            objective = objective - extra
        return objective, (ratio * batch["adv_c"]).mean()

    def _penalty(self) -> tuple[float, torch.Tensor | None]:
        """The mechanisms' closed-form actor penalty at the current parameters: (value, gradient)."""
        penalty = self.actor_penalty(self.nets.actor_params)
        return (0.0, None) if penalty is None else (float(penalty[0]), penalty[1])

    def _actor_step(self, batch) -> tuple[dict[str, float], dict[str, torch.Tensor] | None]:
        """The actor's step; returns its logged values and the mechanisms' extra samples."""
        params = list(self.actor.parameters())
        old = parameters_to_vector(params).detach()
        extra = self.surrogate_samples(batch)  # drawn once: every line-search step sees the same
        objective, cost_sur = self._surrogates(batch, extra)
        g = parameters_to_vector(torch.autograd.grad(objective, params, retain_graph=True))
        loss_gradient = -g  # the actor's loss without the closed-form penalties (after_actor_step)
        b = parameters_to_vector(torch.autograd.grad(cost_sur, params))
        penalty_old, penalty_grad = self._penalty()
        if penalty_grad is not None:
            g = g - penalty_grad
        mask = self.nets.actor_grad_mask  # frozen entries (a mechanism's): solve in the others' subspace
        if mask is not None:
            g, b = g * mask, b * mask
        objective_old, cost_old = objective.item() - penalty_old, cost_sur.item()
        if not bool(torch.isfinite(g).all() and torch.isfinite(b).all()):
            self.fault("non-finite actor gradient")  # raises, or skips the actor's step
            return {"loss_pi": -objective_old, "kl": 0.0, "step_norm": 0.0}, extra

        kl_gradient = {"versions": None, "flat": None}
        # the Fisher at the current (old) parameters, where the KL and its gradient are 0: every
        # product of this step is taken there (evaluate() puts the parameters back)
        fisher = GaussianFisher(self.actor, batch["obs"], self.kl_action_dims) \
            if self.fisher_product == "analytic" else None

        def kl_grad() -> torch.Tensor:
            """The KL's gradient with its graph, built once per parameter state and reused by every
            product: the same graph each time, so the same numbers, for a third of the work. The
            parameters' version counters tell when a write (a trial step) makes it stale."""
            versions = tuple(p._version for p in params)
            if kl_gradient["versions"] != versions:
                kl_gradient["flat"] = parameters_to_vector(
                    torch.autograd.grad(self._kl(batch), params, create_graph=True))
                kl_gradient["versions"] = versions
            return kl_gradient["flat"]

        def hvp(v: torch.Tensor) -> torch.Tensor:
            if mask is not None:  # M H M v: conjugate gradient from a masked vector stays masked
                v = v * mask
            if fisher is not None:
                product = fisher(v)
            else:
                product = parameters_to_vector(torch.autograd.grad(kl_grad() @ v, params, retain_graph=True))
            product = product + self.cg_damping * v
            return product if mask is None else product * mask

        def evaluate(step: torch.Tensor) -> tuple[float, float, float]:
            assign_parameters(old + step, params)
            try:
                with torch.no_grad():
                    objective, cost = self._surrogates(batch, extra)
                    kl = self._kl(batch)
                penalty, _ = self._penalty()
            finally:  # the trial step never outlives its evaluation
                assign_parameters(old, params)
            return objective.item() - penalty - objective_old, cost.item() - cost_old, kl.item()

        region = TrustRegion(g, b, lambda v: conjugate_gradient(hvp, v, self.cg_iters), hvp,
                             self.target_kl, evaluate)
        step = None
        for mechanism in self.mechanisms:  # at most one mechanism sets this hook (checked)
            step = step if step is not None else mechanism.trust_region_step(region)
        if step is None:
            step = self._trpo_step(region)
        if mask is not None:  # whatever chose the step, frozen entries stay put
            step = step * mask
        if not bool(torch.isfinite(step).all()):
            self.fault("non-finite actor step")
            return {"loss_pi": -objective_old, "kl": 0.0, "step_norm": 0.0}, extra
        gain, _, _ = evaluate(step)
        assign_parameters(old + step, params)
        if self.actor_step_watchers:  # TRPO keeps ``old`` anyway: no snapshot needed
            self.report_actor_step(loss_gradient if mask is None else loss_gradient * mask, old)
        return {"loss_pi": -(objective_old + gain), "kl": self.kl_from_old(batch),
                "step_norm": step.norm().item()}, extra

    def _kl(self, batch) -> torch.Tensor:
        """The trust region's KL(old || new): over action dims summed or averaged
        (``kl_action_dims``), averaged over states; used by the Fisher-vector product and the
        line search alike."""
        mean = self.actor.mean(batch["obs"])
        old = torch.distributions.Normal(batch["act_mean"], batch["log_std"].exp(), validate_args=False)
        new = torch.distributions.Normal(mean, self.actor.log_std.exp(), validate_args=False)
        kl = torch.distributions.kl_divergence(old, new)
        return (kl.sum(-1) if self.kl_action_dims == "sum" else kl.mean(-1)).mean()

    def _trpo_step(self, region: TrustRegion) -> torch.Tensor:
        """Largest step along H^-1 g inside the KL ball that improves the objective."""
        x = region.solve(region.reward_grad)
        step = torch.sqrt(2 * region.max_kl / (x @ region.hvp(x) + 1e-8)) * x
        for _ in range(self.line_search_steps):
            gain, _, kl = region.evaluate(step)
            if gain > 0 and kl <= region.max_kl:
                return step
            step = step * self.line_search_decay
        return torch.zeros_like(step)
